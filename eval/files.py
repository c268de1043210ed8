"""File access of ``vo-eval``: reads that fail as one line, outputs checked before any work, atomic writes.

Why up front: an evaluation can take minutes (a suite runs every method), and a ``--json`` or
``--out`` that cannot be written must not be found only after the numbers were printed. Writability
is probed by creating (and removing) a file in the nearest existing folder, because permission bits
say nothing for root and nothing about read-only mounts.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from vo_core.atomic import atomic_save, atomic_write_text
from vo_core.errors import InputError

__all__ = ["read_text", "check_output_file", "check_output_dir", "write_text_atomic", "save_figure_atomic"]


def read_text(path, what: str) -> str:
    """The text of ``path``; a missing or unreadable file is an :class:`InputError` naming it."""
    path = Path(path)
    if not path.exists():
        raise InputError(f"{what} file not found: {path}; nothing was computed", "check the path")
    if path.is_dir():
        raise InputError(f"{what} {path} is a folder, not a file; nothing was computed", "pass the file inside it")
    try:
        return path.read_text(errors="replace")
    except OSError as err:  # PermissionError, EIO, ...
        raise InputError(f"cannot read the {what} {path} ({err.strerror or err}); nothing was computed",
                         "check the file's permissions") from None


def _nearest_existing(path: Path) -> Path:
    p = path.absolute()
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def _probe(folder: Path, flag: str, target: Path) -> None:
    if not folder.is_dir():
        raise InputError(f"{flag} {target} cannot be created: {folder} is a file, not a folder; nothing was computed",
                         f"pass another {flag} path")
    try:
        fd, name = tempfile.mkstemp(dir=folder, prefix=".vo-eval-probe-")
        os.close(fd)
        os.unlink(name)
    except OSError as err:
        raise InputError(f"{flag} {target} is not writable ({err.strerror or err} in {folder}); nothing was computed",
                         f"pass a writable {flag} path") from None


def check_output_file(path, flag: str) -> Path:
    """Refuse, before any work, an output file that is a folder or cannot be written."""
    path = Path(path)
    if path.is_dir():
        raise InputError(f"{flag} {path} is a folder; nothing was computed", f"pass a file name, e.g. {path / 'x'}")
    _probe(_nearest_existing(path.parent), flag, path)
    return path


def check_output_dir(path, flag: str) -> Path:
    """Refuse, before any work, an output folder that is an existing file or cannot be written."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise InputError(f"{flag} {path} is an existing file, not a folder; nothing was computed",
                         f"pass a folder for {flag}")
    _probe(_nearest_existing(path), flag, path)
    return path


def write_text_atomic(path, text: str, flag: str = "output") -> None:
    """:func:`vo_core.atomic.atomic_write_text`, its failure an :class:`InputError` naming ``flag``."""
    path = Path(path)
    try:
        atomic_write_text(path, text)
    except OSError as err:
        raise InputError(f"cannot write {flag} {path} ({err.strerror or err})", f"pass a writable {flag} path") from None


def save_figure_atomic(fig, path, flag: str = "plot") -> None:
    """``fig.savefig`` through :func:`vo_core.atomic.atomic_save` (format from ``path``'s suffix)."""
    path = Path(path)
    try:
        atomic_save(path, lambda tmp: fig.savefig(tmp, format=path.suffix.lstrip(".") or "png"))
    except (OSError, ValueError) as err:  # ValueError: a suffix matplotlib cannot write
        raise InputError(f"cannot write {flag} {path} ({getattr(err, 'strerror', None) or err})",
                         f"pass a writable {flag} path ending in .png, .pdf or .svg") from None
