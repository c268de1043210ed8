"""YAML presets → typed dataclass configs, one loader for every method of monovo.

A preset file (``configs/run/orb.yaml``, ``configs/backend/gtsam.yaml``, ...) is a mapping with one
*kind* key naming what it configures (``frontend: orb``, ``backend: gtsam``) and an ``options:``
mapping of dataclass field names. :func:`load_preset_config` layers the dataclass defaults, then a
preset (path, mapping or instance), then keyword overrides; a partial mapping overrides only what
it names. Unknown names, values of the wrong type and a preset written for something else raise
:class:`~vo_core.errors.InputError` — a typo in a YAML must never be silently ignored.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, fields
from pathlib import Path
from typing import Any

import numpy as np

from .errors import InputError

__all__ = ["load_preset_config", "checked_options", "read_preset"]

#: How a preset's kind key reads in a message, and the flag that chooses it.
_KIND_WORDS = {"frontend": ("front end", "--frontend"), "backend": ("back end", "--backend")}


def load_preset_config(cls: type, config: Any = None, *, kind_key: str = "frontend", kind: str | None = None,
                       flag: str = "--config", **overrides):
    """An instance of dataclass ``cls`` from defaults, ``config`` and ``overrides``.

    Args:
        cls: the config dataclass.
        config: None, an instance of ``cls``, a mapping of option names, or a YAML preset path.
        kind_key / kind: the preset's top-level key and the value it must have when present
            (``frontend: orb``); None accepts any value.
        flag: the command-line flag that passes such a file, named in error messages.
    """
    values = asdict(cls())
    if isinstance(config, cls):
        values = asdict(config)
    elif isinstance(config, (str, Path)):
        values.update(read_preset(Path(config), cls, kind_key=kind_key, kind=kind, flag=flag))
    elif isinstance(config, Mapping):
        values.update(checked_options(dict(config), cls, "option"))
    elif config is not None:
        raise InputError(f"{kind_key} config must be a YAML path, a mapping or {cls.__name__}, "
                         f"got {type(config).__name__}", f"pass {flag} FILE.yaml")
    values.update(checked_options(overrides, cls, "option"))
    return cls(**values)


def read_preset(path: Path, cls: type, *, kind_key: str, kind: str | None, flag: str = "--config") -> dict:
    """The checked ``options:`` of a preset file."""
    import yaml

    if not path.is_file():
        raise InputError(f"{kind_key} config not found: {path}", f"check the {flag} path")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as err:
        raise InputError(f"{path} is not valid YAML ({str(err).splitlines()[0]})", "fix the file") from None
    if not isinstance(data, dict) or not isinstance(data.get("options") or {}, dict):
        raise InputError(f"{path} must be a mapping with an 'options:' mapping",
                         f"see configs/ for the layout ({kind_key}: NAME, options: ...)")
    unknown_top = set(data) - {kind_key, "options"}
    if unknown_top:
        raise InputError(f"{path}: unknown top-level keys {sorted(unknown_top)}",
                         f"put parameters under 'options:' (and name the {kind_key} with '{kind_key}:')")
    if kind is not None and data.get(kind_key, kind) != kind:
        words, choose = _KIND_WORDS.get(kind_key, (kind_key, f"--{kind_key}"))
        raise InputError(f"{path} is a preset for {words} {data[kind_key]!r}, not {kind!r}",
                         f"pass a {kind} preset (e.g. configs/run/{kind}.yaml) or {choose} {data[kind_key]}")
    return checked_options(data.get("options") or {}, cls, f"{path.name} option")


def checked_options(values: dict, cls: type, what: str) -> dict:
    """``values`` with names checked against ``cls``'s fields and types against its defaults."""
    defaults = asdict(cls())
    out = {}
    for key, val in values.items():
        if key not in defaults:
            names = ", ".join(f.name for f in fields(cls))
            raise InputError(f"unknown {what} {key!r} for {cls.__name__}", f"valid names: {names}")
        ref = defaults[key]
        if isinstance(ref, bool):
            ok = isinstance(val, (bool, np.bool_))
            val = bool(val) if ok else val
        elif isinstance(ref, str):
            ok = isinstance(val, str)
        elif isinstance(ref, int):
            ok = isinstance(val, (int, np.integer)) and not isinstance(val, bool)
            val = int(val) if ok else val
        elif isinstance(ref, float):
            ok = isinstance(val, (int, float, np.integer, np.floating)) and not isinstance(val, bool)
            val = float(val) if ok else val
        else:  # lists, tuples, None defaults: accept what YAML gives, the dataclass validates
            ok = True
        if not ok:
            raise InputError(f"{what} {key}={val!r} has the wrong type for {cls.__name__} "
                             f"(expected {type(ref).__name__})", "fix the value in the YAML")
        out[key] = val
    return out
