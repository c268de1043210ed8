"""Where monovo's YAML presets live: one root for every package (run, backend, model, train, eval).

In a checkout (and an editable install) they are the repository's ``configs/``; a regular install
ships the same files as data under ``<prefix>/share/monovo/configs`` (``pyproject.toml``
``data-files``), so ``vo-train --video clip.mp4 --init default`` finds its preset there too.
"""

from __future__ import annotations

import sys
from pathlib import Path

__all__ = ["config_root", "config_path"]

_CHECKOUT = Path(__file__).resolve().parents[1] / "configs"
_INSTALLED = Path(sys.prefix) / "share" / "monovo" / "configs"


def config_root() -> Path:
    """The folder holding ``run/``, ``backend/``, ``model/``, ``train/``, ``eval/``, ``sources/``."""
    return _CHECKOUT if _CHECKOUT.is_dir() else _INSTALLED


def config_path(*parts: str) -> Path:
    """A preset path below :func:`config_root`, e.g. ``config_path("train", "finetune.yaml")``."""
    return config_root().joinpath(*parts)
