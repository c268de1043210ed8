"""Test set-up shared by every test module.

evo writes ``~/.evo`` on import and restyles matplotlib, so HOME points at a temp dir and the
backend is Agg before anything imports evo. Real data lives in ``../shared/data`` beside the
checkout (CI lays it there too); it is read in place, never copied into the project.
"""

import os
import tempfile
from pathlib import Path

os.environ["HOME"] = tempfile.mkdtemp(prefix="monovo-test-home-")
os.environ["MPLBACKEND"] = "Agg"

import pytest  # noqa: E402

REPO_ROOT = Path(__file__).resolve().parents[1]
SHARED_DATA = Path(os.environ.get("MONOVO_SHARED_DATA", REPO_ROOT.parent / "shared" / "data"))


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """Folder of the real data sets (``../shared/data``)."""
    if not (SHARED_DATA / "README.md").is_file():
        pytest.fail(f"real test data not found at {SHARED_DATA}; lay ../shared/data beside the "
                    "checkout or set MONOVO_SHARED_DATA")
    return SHARED_DATA


@pytest.fixture(scope="session")
def repo_root() -> Path:
    return REPO_ROOT


@pytest.fixture(scope="module")
def one_torch_thread():
    """One torch thread for a module (``pytestmark = pytest.mark.usefixtures("one_torch_thread")``):
    on the shared 2-core test machine waiting OpenMP threads make inference ~10x slower."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture
def keep_threads():
    """torch's and OpenCV's thread counts restored after a test that sets them (configure_threads)."""
    import cv2
    import torch

    before = torch.get_num_threads(), cv2.getNumThreads()
    yield
    torch.set_num_threads(before[0])
    cv2.setNumThreads(before[1])
