"""Suite YAMLs (``configs/eval/*.yaml``): sequences from any source ``vo-run`` reads, methods, protocol.

Schema (see ``configs/eval/clips.yaml``)::

    name: clips
    data_root: ../../../shared/data     # relative to the YAML; --data-root overrides
    methods: [orb, klt]
    backends: [none]                    # and/or gtsam
    metrics: metrics.yaml               # optional metrics YAML, relative to the suite YAML
    align: 7dof                         # optional, overrides the metrics YAML
    options: {orb: {config: ...}}       # optional keyword options per front end
    sequences:
      - name: kitti00_f000-150
        images: kitti00_f000-150_gray   # open_source keywords; relative paths against data_root
        calib: kitti00_f000-150_gray/calib_P0P1.txt
        gt: kitti00_f000-150_gray/poses.txt
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

from vo_core.errors import InputError
from vo_core.presets import build_config, read_yaml

from .config import MetricsConfig, load_metrics_config
from .suite import MethodSpec, SuiteSequence, parse_methods

__all__ = ["SuiteConfig", "load_suite_config", "SOURCE_KEYS", "PATH_KEYS"]

#: Keywords of ``vo_core.sources.factory.open_source`` a sequence may give.
SOURCE_KEYS = {"video", "images", "kitti", "kitti_raw", "euroc", "tum", "seq", "times", "gt", "calib", "cam",
               "fov", "stride", "max_frames", "resize", "synthetic"}
PATH_KEYS = {"video", "images", "kitti", "kitti_raw", "euroc", "tum", "times", "gt", "calib"}


@dataclass(frozen=True)
class SuiteFile:
    """The top level of a suite YAML, checked by the one config loader; each sequence's keys below."""

    name: str | None = None
    data_root: str = "."
    methods: list[str] | str | None = None
    backends: list[str] | str | None = None
    metrics: str | None = None
    align: str | None = None
    options: dict[str, Any] | None = None
    sequences: list[Any] | None = None


@dataclass
class SuiteConfig:
    name: str
    sequences: list[SuiteSequence]
    methods: list[MethodSpec]
    metrics: MetricsConfig = field(default_factory=MetricsConfig)


def _open(spec: dict):
    from vo_core.sources.factory import open_source

    spec = dict(spec)
    if "synthetic" in spec:  # scene parameters of the synthetic drive (SyntheticConfig fields), e.g. a held-out seed
        from vo_core.synthetic import SyntheticConfig

        spec["synthetic_config"] = SyntheticConfig.from_dict(spec.pop("synthetic") or {})
    return open_source(**spec)


def load_suite_config(path, data_root: Path | None = None) -> SuiteConfig:
    path = Path(path)
    top = build_config(SuiteFile, read_yaml(path, "suite config",
                                             missing_fix="pass a YAML such as configs/eval/clips.yaml"), file=path)
    base = path.resolve().parent
    root = Path(data_root) if data_root is not None else (base / top.data_root).resolve()
    metrics = load_metrics_config(base / top.metrics if top.metrics else None)
    metrics = metrics.with_align(top.align)
    if not top.sequences:
        raise InputError(f"{path} lists no sequences", "add a 'sequences:' list")
    sequences = []
    for k, s in enumerate(top.sequences):
        if not isinstance(s, dict) or "name" not in s:
            raise InputError(f"sequence {k} of {path} needs a 'name'", "give each sequence a name")
        bad = sorted(set(s) - SOURCE_KEYS - {"name"})
        if bad:
            raise InputError(f"sequence {s['name']!r} of {path} has unknown key(s) {bad}",
                             f"valid keys: name, {', '.join(sorted(SOURCE_KEYS))}")
        spec = {key: (str(root / val) if key in PATH_KEYS and not Path(str(val)).is_absolute() else val)
                for key, val in s.items() if key != "name"}
        sequences.append(SuiteSequence(str(s["name"]), partial(_open, spec)))
    methods = parse_methods(top.methods or [], top.backends or ["none"], top.options)
    return SuiteConfig(top.name if top.name is not None else path.stem, sequences, methods, metrics)
