"""Typed defaults of the metric protocol, mirroring ``configs/eval/metrics.yaml``.

``load_metrics_config(path)`` reads a YAML with any subset of the keys; unknown keys are an
:class:`~vo_core.errors.InputError` (a typo must not silently fall back to a default).
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
from pathlib import Path

import yaml

from vo_core.errors import InputError
from vo_core.configs import config_path

from .alignment import ALIGN_MODES
from .files import read_text

__all__ = ["TrajectoryMetricsConfig", "FlowMetricsConfig", "DepthMetricsConfig", "MetricsConfig",
           "DEFAULT_METRICS_YAML", "load_metrics_config"]

DEFAULT_METRICS_YAML = config_path("eval", "metrics.yaml")


@dataclass(frozen=True)
class TrajectoryMetricsConfig:
    align: str = "7dof"
    segment_lengths_m: tuple[float, ...] = (100.0, 200.0, 300.0, 400.0, 500.0, 600.0, 700.0, 800.0)
    segment_step_frames: int = 10
    snippet_sizes: tuple[int, ...] = (5, 3)
    tum_max_time_diff_s: float = 0.01

    def __post_init__(self):
        if self.align not in ALIGN_MODES:
            raise InputError(f"unknown alignment {self.align!r}", f"choose one of: {', '.join(ALIGN_MODES)}")
        object.__setattr__(self, "segment_lengths_m", tuple(float(x) for x in self.segment_lengths_m))
        object.__setattr__(self, "snippet_sizes", tuple(int(x) for x in self.snippet_sizes))
        if not self.segment_lengths_m or min(self.segment_lengths_m) <= 0 or self.segment_step_frames < 1:
            raise InputError("segment lengths must be positive and the segment step at least 1 frame",
                             "fix trajectory.segment_lengths_m / segment_step_frames")
        if any(n < 2 for n in self.snippet_sizes):
            raise InputError("snippet sizes must be at least 2 frames", "fix trajectory.snippet_sizes")


@dataclass(frozen=True)
class FlowMetricsConfig:
    outlier_px: float = 3.0
    outlier_rel: float = 0.05


@dataclass(frozen=True)
class DepthMetricsConfig:
    min_depth_m: float = 1e-3
    max_depth_m: float = 80.0
    median_scaling: bool = True
    garg_crop: bool = False


@dataclass(frozen=True)
class MetricsConfig:
    trajectory: TrajectoryMetricsConfig = field(default_factory=TrajectoryMetricsConfig)
    flow: FlowMetricsConfig = field(default_factory=FlowMetricsConfig)
    depth: DepthMetricsConfig = field(default_factory=DepthMetricsConfig)

    def with_align(self, align: str | None) -> "MetricsConfig":
        return self if align is None else replace(self, trajectory=replace(self.trajectory, align=align))


def _section(cls, data, where: str):
    if data is None:
        return cls()
    if not isinstance(data, dict):
        raise InputError(f"{where} must be a mapping", "see configs/eval/metrics.yaml")
    names = {f.name for f in fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise InputError(f"unknown key(s) {unknown} in {where}", f"valid keys: {', '.join(sorted(names))}")
    return cls(**data)


def metrics_config_from_dict(data: dict | None, where: str = "metrics config") -> MetricsConfig:
    data = data or {}
    if not isinstance(data, dict):
        raise InputError(f"{where} must be a mapping", "see configs/eval/metrics.yaml")
    unknown = sorted(set(data) - {"trajectory", "flow", "depth"})
    if unknown:
        raise InputError(f"unknown section(s) {unknown} in {where}", "valid sections: trajectory, flow, depth")
    return MetricsConfig(
        trajectory=_section(TrajectoryMetricsConfig, data.get("trajectory"), f"{where}: trajectory"),
        flow=_section(FlowMetricsConfig, data.get("flow"), f"{where}: flow"),
        depth=_section(DepthMetricsConfig, data.get("depth"), f"{where}: depth"))


def load_metrics_config(path: Path | str | None = None) -> MetricsConfig:
    """Read a metrics YAML (default ``configs/eval/metrics.yaml``; dataclass defaults if that is absent)."""
    if path is None:
        if not DEFAULT_METRICS_YAML.is_file():  # installed without the configs folder
            return MetricsConfig()
        path = DEFAULT_METRICS_YAML
    path = Path(path)
    if not path.is_file():
        raise InputError(f"metrics config not found: {path}", "pass an existing YAML (see configs/eval/metrics.yaml)")
    try:
        data = yaml.safe_load(read_text(path, "metrics config"))
    except yaml.YAMLError as err:
        raise InputError(f"{path} is not valid YAML ({str(err).splitlines()[0]})", "fix the file") from None
    return metrics_config_from_dict(data, str(path))
