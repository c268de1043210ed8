"""``engine: onnx``: ONNX Runtime answers what the torch networks answer, and says clearly when it cannot."""

import numpy as np
import pytest

from vo_core.errors import InputError
from vo_app.frontends.learned import LearnedFrontEnd
from vo_app.frontends.network_runner import NetworkRunner
from vo_app.frontends.onnx_engine import cache_dir, onnx_available
from vo_core.sources.base import SourceOptions
from vo_core.sources.images import ImageFolderSource

pytestmark = [pytest.mark.usefixtures("one_torch_thread"),
              pytest.mark.skipif(not onnx_available(), reason="onnxruntime is not installed")]


@pytest.fixture(scope="module")
def kitti_frames(shared_data):
    source = ImageFolderSource(shared_data / "kitti00_f000-150_gray", options=SourceOptions(max_frames=12))
    return list(source)


@pytest.fixture(scope="module")
def runners(tmp_path_factory):
    """The shipped weights in both engines; the ONNX graphs cached in a fresh folder."""
    mp = pytest.MonkeyPatch()
    mp.setenv("MONOVO_CACHE_DIR", str(tmp_path_factory.mktemp("cache")))
    yield NetworkRunner.from_checkpoint(engine="torch"), NetworkRunner.from_checkpoint(engine="onnx")
    mp.undo()


def test_onnx_outputs_equal_torch_on_real_frames(kitti_frames, runners):
    torch_runner, onnx_runner = runners
    for a, b, c in zip(kitti_frames[:3], kitti_frames[3:6], kitti_frames[6:9]):
        d_t, d_o = torch_runner.depth(b), onnx_runner.depth(b)
        assert d_o.shape == d_t.shape
        assert np.max(np.abs(d_o - d_t) / d_t) < 1e-3
        T_t, T_o = torch_runner.pose_pair(a, b), onnx_runner.pose_pair(a, b)
        assert np.abs(T_o - T_t).max() < 1e-3 * max(np.linalg.norm(T_t[:3, 3]), 1e-3)
        for M_t, M_o in zip(torch_runner.pose_triplet(a, b, c), onnx_runner.pose_triplet(a, b, c)):
            assert np.abs(M_o - M_t).max() < 1e-3 * max(np.linalg.norm(M_t[:3, 3]), 1e-3)
    # Distinct pairs give distinct motions: the exported graph reads both of its inputs.
    assert not np.allclose(onnx_runner.pose_pair(kitti_frames[0], kitti_frames[1]),
                           onnx_runner.pose_pair(kitti_frames[0], kitti_frames[6]), atol=1e-4)
    assert onnx_runner.describe()["engine"] == "onnx"


def test_onnx_graphs_are_cached_and_reused(runners):
    graphs = sorted(cache_dir().glob("*.onnx"))
    assert {p.name.split("-")[2] for p in graphs} == {"depth", "pose2", "pose3"}
    mtimes = [p.stat().st_mtime_ns for p in graphs]
    NetworkRunner.from_checkpoint(engine="onnx")
    assert [p.stat().st_mtime_ns for p in graphs] == mtimes  # loaded, not exported again


def test_learned_trajectory_is_the_same_in_both_engines(kitti_frames, runners):
    torch_runner, onnx_runner = runners
    P_t = LearnedFrontEnd(provider=torch_runner).run(kitti_frames).poses
    P_o = LearnedFrontEnd(provider=onnx_runner).run(kitti_frames).poses
    assert np.abs(P_o[:, :3, 3] - P_t[:, :3, 3]).max() < 1e-3 * np.linalg.norm(P_t[-1, :3, 3])


def test_onnx_engine_refuses_what_it_cannot_run():
    with pytest.raises(InputError, match="unknown engine"):
        LearnedFrontEnd(engine="tensorrt")
    with pytest.raises(InputError, match="CPU in fp32"):
        NetworkRunner.from_checkpoint(engine="onnx", precision="bf16")


def test_auto_engine_is_torch_where_onnx_cannot_serve(runners):
    import jointgeo

    # On a CPU in fp32 auto is ONNX Runtime, with DepthNet in int8 where the weights ship its ranges (v1 does).
    assert NetworkRunner.from_checkpoint().engine == "onnx-int8"
    assert NetworkRunner.from_checkpoint(precision="bf16").engine == "torch"
    nets = jointgeo.build_networks("lite")  # in memory: no checkpoint file to key an ONNX cache
    assert NetworkRunner(nets["depth"], nets["pose"], nets["flow"], input_size=(208, 64), engine="auto").engine == "torch"
