"""YAML → typed dataclass configs: the one loader of monovo, and the checks every config shares.

Every config of monovo is a dataclass whose annotations are the schema. :func:`build_config` turns
a mapping (a YAML file's, a CLI's overrides) into it: unknown keys are rejected naming the valid
ones, and each value is checked against its field's annotation — ``int`` (not ``bool``), ``float``
(an ``int`` is accepted), ``bool`` (not ``int``), ``str``, ``Path``, ``X | None``, ``Literal``,
``tuple[X, ...]`` / ``tuple[X, Y]`` (the length checked) / ``list[X]``, ``dict`` / ``Mapping`` and
nested dataclasses, recursively. A field whose default is None is still checked: ``None`` is simply
one more allowed value. :func:`read_yaml` reads a file as a mapping, resolving ``base:`` inheritance
where a format allows it (the training configs). Every problem is an
:class:`~vo_core.errors.InputError` of one line naming the file, the key, what is wrong and the fix:
a typo in a YAML must never fall back to a default silently.

The helpers :func:`positive`, :func:`non_negative`, :func:`above`, :func:`at_least`, :func:`in_range`,
:func:`one_of` and :func:`require` are the checks of the dataclasses' ``__post_init__``, so that a
config states its constraints in a few declarative lines and every message names the field.

A *preset* (``configs/run/orb.yaml``, ``configs/backend/gtsam.yaml``, ...) is a mapping with one
*kind* key naming what it configures (``frontend: orb``) and an ``options:`` mapping of the fields;
:func:`load_preset_config` layers the defaults, a preset (path, mapping or instance) and keyword
overrides.
"""

from __future__ import annotations

import collections.abc
import copy
import dataclasses
import os
import types
import typing
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any, Literal, TypeVar, Union

import numpy as np

from .errors import InputError

__all__ = ["build_config", "read_yaml", "deep_merge", "load_preset_config", "read_preset",
           "positive", "non_negative", "above", "at_least", "in_range", "one_of", "require"]

T = TypeVar("T")

#: How a preset's kind key reads in a message, and the flag that chooses it.
_KIND_WORDS = {"frontend": ("front end", "--frontend"), "backend": ("back end", "--backend")}

_FIX_VALUE = "fix the value in the config YAML"


# --- reading files ------------------------------------------------------------------------------

def read_yaml(path: str | Path, what: str, *, missing_fix: str = "check the path",
              bases: bool = False, prepare: Callable[[dict, Path], dict] | None = None) -> dict:
    """The mapping in YAML file ``path`` (an empty file is ``{}``); ``what`` names it in messages.

    ``bases``: a top-level ``base: OTHER.yaml`` (relative to the file) inherits that file, deep-merged
    (:func:`deep_merge`), recursively. ``prepare(data, folder)`` is applied to each file's own mapping
    before the merge (e.g. to resolve its relative paths against its own folder).
    """
    return _read_with_bases(Path(path), what, missing_fix, bases, prepare, seen=())


def _read_with_bases(path: Path, what: str, missing_fix: str, bases: bool, prepare, seen: tuple) -> dict:
    import yaml  # lazy: only file loading needs it

    if path.is_dir():
        raise InputError(f"{what} {path} is a folder, not a file", "pass the YAML file inside it")
    if not path.is_file():
        raise InputError(f"{what} not found: {path}", missing_fix)
    if path.resolve() in seen:
        raise InputError(f"{what} {path} inherits itself through 'base:'", "break the cycle")
    try:
        data = yaml.safe_load(path.read_text(errors="replace"))
    except OSError as err:  # PermissionError, EIO, ...
        raise InputError(f"cannot read the {what} {path} ({err.strerror or err})",
                         "check the file's permissions") from None
    except yaml.YAMLError as err:
        raise InputError(f"{path} is not valid YAML ({str(err).splitlines()[0]})", "fix the file") from None
    data = {} if data is None else data
    if not isinstance(data, dict):
        raise InputError(f"{what} {path} must be a mapping of keys, not a {type(data).__name__}",
                         "write 'key: value' lines (see configs/)")
    if not bases:
        return data
    base = data.pop("base", None)
    if prepare is not None:
        data = prepare(data, path.resolve().parent)
    if base is None:
        return data
    if not isinstance(base, str):
        raise InputError(f"{path}: base = {base!r} is not a file name", "write base: OTHER.yaml")
    parent = _read_with_bases(path.parent / base, what, missing_fix, bases, prepare, seen + (path.resolve(),))
    return deep_merge(parent, data)


def deep_merge(base: Mapping[str, Any], override: Mapping[str, Any]) -> dict:
    """``base`` with ``override`` merged in: nested mappings merge, everything else is replaced."""
    out = copy.deepcopy(dict(base))
    for k, v in override.items():
        if isinstance(v, Mapping) and isinstance(out.get(k), Mapping):
            out[k] = deep_merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


# --- mapping → dataclass ------------------------------------------------------------------------

def build_config(cls: type[T], values: Any, *, file: str | Path | None = None, where: str = "",
                 noun: str = "key") -> T:
    """An instance of dataclass ``cls`` from mapping ``values``, every key and type checked.

    Args:
        file: the YAML the values come from; every message then starts with it.
        where: the key path of ``values`` in that file (``"loss"``), prefixed to the keys named.
        noun: what a key is called in messages (``"option"`` for a preset's ``options:``).
    """
    if not (isinstance(cls, type) and dataclasses.is_dataclass(cls)):
        raise TypeError(f"build_config needs a dataclass type, got {cls!r}")
    try:
        return _build(cls, values, where, noun)
    except InputError as err:
        if file is None:
            raise
        raise InputError(f"{file}: {err}") from None


def _build(cls: type, values: Any, where: str, noun: str):
    if isinstance(values, cls):
        return values
    order = getattr(cls, "sequence_form", None)
    names = [f.name for f in dataclasses.fields(cls) if f.init]
    if order is not None and isinstance(values, (list, tuple)):  # e.g. the loss weights as their vector
        if len(values) != len(names):
            raise InputError(f"{where or cls.__name__} has {len(values)} entries, {cls.__name__} has {len(names)}",
                             f"write {order}")
        values = dict(zip(names, values))
    if not isinstance(values, Mapping):
        raise InputError(f"{where or cls.__name__} must be a mapping, got {_show(values)}",
                         f"write a YAML mapping of {cls.__name__}'s {noun}s")
    for key in values:
        if key not in names:
            place = f" in {where}" if where else ""
            raise InputError(f"unknown {noun} {key!r} for {cls.__name__}{place}", f"valid {noun}s: {', '.join(names)}")
    missing = [f.name for f in dataclasses.fields(cls) if f.init and f.name not in values
               and f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING]
    if missing:
        raise InputError(f"{where or cls.__name__} needs {', '.join(missing)}", f"give {', '.join(missing)}")
    hints = _hints(cls)
    return cls(**{key: _check(hints[key], val, _join(where, key), noun) for key, val in values.items()})


def _hints(cls: type) -> dict:
    # Resolves the string annotations of ``from __future__ import annotations`` once per class.
    return typing.get_type_hints(cls)


def _join(where: str, key: str) -> str:
    return f"{where}.{key}" if where else key


def _show(value: Any) -> str:
    return "null" if value is None else f"{value!r} ({type(value).__name__})"


def _wrong(where: str, value: Any, expected: str) -> InputError:
    return InputError(f"{where} = {value!r} has the wrong type (expected {expected})", f"write {expected}")


def _describe(hint: Any) -> str:
    """How an annotation reads in a message ("an integer", "a list of 2 numbers", ...)."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (Union, types.UnionType):
        return " or ".join("null" if a is type(None) else _describe(a) for a in args)
    if origin is Literal:
        return "one of " + ", ".join(repr(a) for a in args)
    if origin is tuple and args and args[-1] is not Ellipsis:
        return f"a list of {len(args)}"
    simple = {bool: "true or false", int: "an integer", float: "a number", str: "a string", Path: "a path"}
    if hint in simple:
        return simple[hint]
    if dataclasses.is_dataclass(hint):
        return f"a mapping of {hint.__name__}'s keys"
    if hint in (tuple, list) or origin in (tuple, list, collections.abc.Sequence):
        return "a list"
    if hint in (dict, Mapping) or origin in (dict, collections.abc.Mapping):
        return "a mapping"
    return getattr(hint, "__name__", str(hint))


def _check(hint: Any, value: Any, where: str, noun: str) -> Any:
    """``value`` checked against annotation ``hint`` (and converted: int → float, list → tuple)."""
    if hint is Any:
        return value
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (Union, types.UnionType):
        if value is None:
            if type(None) in args:
                return None
            raise _wrong(where, value, _describe(hint))
        for arg in (a for a in args if a is not type(None)):
            try:
                return _check(arg, value, where, noun)
            except InputError:
                continue
        raise _wrong(where, value, _describe(hint))
    if origin is Literal:
        if any(type(value) is type(a) and value == a for a in args):  # True is not 1
            return value
        raise InputError(f"{where} = {value!r} is not allowed", f"choose one of: {', '.join(map(repr, args))}")
    if dataclasses.is_dataclass(hint):
        return _build(hint, value, where, noun)
    if hint is bool:
        if not isinstance(value, (bool, np.bool_)):
            raise _wrong(where, value, "true or false")
        return bool(value)
    if hint is int:
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
            raise _wrong(where, value, "an integer")
        return int(value)
    if hint is float:
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
            raise _wrong(where, value, "a number")
        return float(value)
    if hint is str:
        if not isinstance(value, str):
            raise _wrong(where, value, "a string")
        return value
    if hint is Path:
        if not isinstance(value, (str, os.PathLike)):
            raise _wrong(where, value, "a path")
        return Path(value)
    if hint in (tuple, list) or origin in (tuple, list, collections.abc.Sequence):
        if not isinstance(value, (list, tuple)):
            raise _wrong(where, value, _describe(hint))
        if origin is tuple and args and args[-1] is not Ellipsis:  # a fixed-length tuple
            if len(value) != len(args):
                raise InputError(f"{where} = {value!r} has {len(value)} entries, not {len(args)}",
                                 f"write {_describe(hint)}")
            items = [_check(a, v, f"{where}[{i}]", noun) for i, (a, v) in enumerate(zip(args, value))]
        elif args:
            items = [_check(args[0], v, f"{where}[{i}]", noun) for i, v in enumerate(value)]
        else:
            items = list(value)
        return list(items) if (hint is list or origin is list) else tuple(items)
    if hint in (dict, Mapping) or origin in (dict, collections.abc.Mapping):
        if not isinstance(value, Mapping):
            raise _wrong(where, value, "a mapping")
        if len(args) == 2:
            return {_check(args[0], k, where, noun): _check(args[1], v, _join(where, str(k)), noun)
                    for k, v in value.items()}
        return dict(value)
    if isinstance(hint, type):
        if not isinstance(value, hint):
            raise _wrong(where, value, _describe(hint))
        return value
    raise TypeError(f"build_config cannot check the annotation {hint!r} of {where}")


# --- presets: a kind key and options ------------------------------------------------------------

def load_preset_config(cls: type[T], config: Any = None, *, kind_key: str = "frontend", kind: str | None = None,
                       flag: str = "--config", **overrides) -> T:
    """An instance of dataclass ``cls`` from defaults, ``config`` and ``overrides``.

    Args:
        cls: the config dataclass.
        config: None, an instance of ``cls``, a mapping of option names, or a YAML preset path.
        kind_key / kind: the preset's top-level key and the value it must have when present
            (``frontend: orb``); None accepts any value.
        flag: the command-line flag that passes such a file, named in error messages.
    """
    if config is None:
        base = cls()
    elif isinstance(config, cls):
        base = config
    elif isinstance(config, (str, Path)):
        base = build_config(cls, read_preset(Path(config), kind_key=kind_key, kind=kind, flag=flag),
                            file=config, where="options", noun="option")
    elif isinstance(config, Mapping):
        base = build_config(cls, dict(config), noun="option")
    else:
        raise InputError(f"{kind_key} config must be a YAML path, a mapping or {cls.__name__}, "
                         f"got {type(config).__name__}", f"pass {flag} FILE.yaml")
    if not overrides:
        return base
    return dataclasses.replace(base, **_checked_fields(cls, overrides))


def _checked_fields(cls: type, values: Mapping[str, Any]) -> dict:
    """``values`` checked as options of ``cls`` (names and types), not yet built."""
    names = [f.name for f in dataclasses.fields(cls) if f.init]
    hints = _hints(cls)
    out = {}
    for key, val in values.items():
        if key not in names:
            raise InputError(f"unknown option {key!r} for {cls.__name__}", f"valid options: {', '.join(names)}")
        out[key] = _check(hints[key], val, key, "option")
    return out


def read_preset(path: Path, *, kind_key: str, kind: str | None, flag: str = "--config") -> dict:
    """The ``options:`` mapping of a preset file, its layout and kind checked."""
    data = read_yaml(path, f"{kind_key} config", missing_fix=f"check the {flag} path")
    options = data.get("options")
    if options is not None and not isinstance(options, dict):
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
    return options or {}


# --- the checks of __post_init__ ----------------------------------------------------------------

def require(ok: bool, problem: str, fix: str = _FIX_VALUE) -> None:
    """Raise ``InputError(problem, fix)`` unless ``ok``: a constraint between fields."""
    if not ok:
        raise InputError(problem, fix)


def _values(cfg: Any, names: Iterable[str]):
    for name in names:
        yield name, getattr(cfg, name)


def positive(cfg: Any, *names: str, fix: str = _FIX_VALUE) -> None:
    """Each named field of ``cfg`` is > 0 (NaN is not)."""
    above(cfg, 0, *names, fix=fix)


def above(cfg: Any, lo: float, *names: str, fix: str = _FIX_VALUE) -> None:
    """Each named field of ``cfg`` is > ``lo`` (NaN is not)."""
    for name, v in _values(cfg, names):
        require(v > lo, f"{name} must be > {lo}, got {v!r}", fix)


def non_negative(cfg: Any, *names: str, fix: str = _FIX_VALUE) -> None:
    """Each named field of ``cfg`` is >= 0 (NaN is not)."""
    at_least(cfg, 0, *names, fix=fix)


def at_least(cfg: Any, lo: float, *names: str, fix: str = _FIX_VALUE) -> None:
    """Each named field of ``cfg`` is >= ``lo`` (NaN is not)."""
    for name, v in _values(cfg, names):
        require(v >= lo, f"{name} must be >= {lo}, got {v!r}", fix)


def in_range(cfg: Any, lo: float, hi: float, *names: str, bounds: str = "[]", fix: str = _FIX_VALUE) -> None:
    """Each named field of ``cfg`` lies in the interval ``lo, hi``; ``bounds`` is one of ``"[]"``,
    ``"(]"``, ``"[)"``, ``"()"`` (closed or open at each end)."""
    if bounds not in ("[]", "(]", "[)", "()"):
        raise ValueError(f"bounds must be '[]', '(]', '[)' or '()', got {bounds!r}")
    for name, v in _values(cfg, names):
        above = v > lo if bounds[0] == "(" else v >= lo
        below = v < hi if bounds[1] == ")" else v <= hi
        require(above and below, f"{name} must be in {bounds[0]}{lo}, {hi}{bounds[1]}, got {v!r}", fix)


def one_of(cfg: Any, *names: str, choices: Iterable[Any] | None = None, what: str | None = None) -> None:
    """Each named field of ``cfg`` is one of ``choices`` (default: its ``Literal[...]`` annotation);
    ``what`` names the field in the message (``"robust kernel"``)."""
    for name, v in _values(cfg, names):
        allowed = tuple(choices) if choices is not None else typing.get_args(_hints(type(cfg))[name])
        if not allowed:
            raise TypeError(f"one_of: {type(cfg).__name__}.{name} is no Literal; pass choices=")
        require(v in allowed, f"unknown {what or name} {v!r}", f"choose one of: {', '.join(map(str, allowed))}")
