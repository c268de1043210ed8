"""The one device parser: a ``--device`` string → a usable ``torch.device``, or one InputError line.

``vo-run``, ``vo-eval``, ``vo-train``, the networks' runner and the trainer all take the user's
``--device`` through :func:`resolve_device`, so ``gpu0``, a CUDA device on a machine without one,
or ``cuda:3`` on a one-GPU machine read the same everywhere.
"""

from __future__ import annotations

import torch

from vo_core.errors import InputError

__all__ = ["resolve_device"]


def resolve_device(device: str | torch.device = "auto") -> torch.device:
    """``"cpu"``, ``"cuda"``, ``"cuda:1"`` or ``"auto"`` (CUDA when visible, else CPU) → ``torch.device``."""
    if device == "auto":
        device = "cuda" if torch.cuda.is_available() else "cpu"
    try:
        dev = torch.device(device)
    except (RuntimeError, TypeError):
        raise InputError(f"--device {device!r} is not a torch device", "use cpu, cuda or cuda:N") from None
    if dev.type == "cuda":
        if not torch.cuda.is_available():
            raise InputError(f"--device {device} was asked for but no CUDA GPU is visible", "use --device cpu")
        if dev.index is not None and dev.index >= torch.cuda.device_count():
            raise InputError(f"--device {device}: only {torch.cuda.device_count()} CUDA device(s) are visible",
                             "use --device cuda:0")
    elif dev.type != "cpu":
        raise InputError(f"--device {device!r} is not supported", "use cpu, cuda or cuda:N")
    return dev
