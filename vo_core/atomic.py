"""The one atomic file writer: a file is either its old self or complete, never half written.

Everything monovo writes (trajectories, ``summary.json``, tables, plots, checkpoints, ONNX graphs)
goes through :func:`atomic_output`: the bytes go to a unique temporary file beside the target (same
folder, so the final ``os.replace`` is a rename on one file system, atomic on POSIX), are flushed to
disk, get the permissions a plain ``open`` would have given (``mkstemp`` makes them 0600), and only
then replace the target. On any exception, Ctrl-C included, the temporary file is removed and the
target is untouched. A unique name (not ``path + ".tmp"``) lets two processes write the same target
(two runs exporting the same ONNX graph) without one renaming the other's half-written file.

Failures are ``OSError`` (this is a library); the callers that face a user turn them into their
one-line error naming the flag.
"""

from __future__ import annotations

import os
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Callable, Iterator

__all__ = ["atomic_output", "atomic_write_text", "atomic_write_bytes", "atomic_save"]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _publish(tmp: str, path: Path) -> None:
    os.chmod(tmp, 0o666 & ~_umask())
    os.replace(tmp, path)


@contextmanager
def atomic_output(path, mode: str = "w", newline: str | None = None) -> Iterator[IO]:
    """``with atomic_output(p) as f: f.write(...)``; ``mode`` is ``"w"`` (text) or ``"wb"``."""
    if mode not in ("w", "wb"):
        raise ValueError(f"atomic_output writes whole files: mode 'w' or 'wb', not {mode!r}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, mode, **({"newline": newline} if mode == "w" else {})) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        _publish(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_write_text(path, text: str) -> None:
    with atomic_output(path, "w") as fh:
        fh.write(text)


def atomic_write_bytes(path, data: bytes) -> None:
    with atomic_output(path, "wb") as fh:
        fh.write(data)


def atomic_save(path, save: Callable[[str], object]) -> None:
    """For writers that want a file name rather than a file object (``fig.savefig(name, format=...)``):
    ``save`` writes the temporary file it is given, which then replaces ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        save(tmp)
        _publish(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
