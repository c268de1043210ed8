"""Typed defaults of the metric protocol, mirroring ``configs/eval/metrics.yaml``.

``load_metrics_config(path)`` reads a YAML with any subset of the keys through the one config loader
(:func:`vo_core.presets.build_config`): unknown keys and ill-typed values are an
:class:`~vo_core.errors.InputError` (a typo must not silently fall back to a default).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

from vo_core.configs import config_path
from vo_core.errors import InputError
from vo_core.presets import build_config, one_of, read_yaml, require

from .alignment import ALIGN_MODES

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
        one_of(self, "align", choices=ALIGN_MODES, what="alignment")
        # Code may pass lists or ints; the protocol holds tuples of its types.
        object.__setattr__(self, "segment_lengths_m", tuple(float(x) for x in self.segment_lengths_m))
        object.__setattr__(self, "snippet_sizes", tuple(int(x) for x in self.snippet_sizes))
        require(bool(self.segment_lengths_m) and min(self.segment_lengths_m) > 0 and self.segment_step_frames >= 1,
                "segment lengths must be positive and the segment step at least 1 frame",
                "fix trajectory.segment_lengths_m / segment_step_frames")
        require(all(n >= 2 for n in self.snippet_sizes), "snippet sizes must be at least 2 frames",
                "fix trajectory.snippet_sizes")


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


def metrics_config_from_dict(data: dict | None, file: str | Path | None = None) -> MetricsConfig:
    """A :class:`MetricsConfig` of a mapping of sections; an empty (null) section keeps its defaults."""
    if data is not None and not isinstance(data, dict):
        raise InputError(f"{file or 'metrics config'} must be a mapping", "see configs/eval/metrics.yaml")
    sections = {key: val for key, val in (data or {}).items() if val is not None}
    return build_config(MetricsConfig, sections, file=file)


def load_metrics_config(path: Path | str | None = None) -> MetricsConfig:
    """Read a metrics YAML (default ``configs/eval/metrics.yaml``; dataclass defaults if that is absent)."""
    if path is None:
        if not DEFAULT_METRICS_YAML.is_file():  # installed without the configs folder
            return MetricsConfig()
        path = DEFAULT_METRICS_YAML
    data = read_yaml(path, "metrics config", missing_fix="pass an existing YAML (see configs/eval/metrics.yaml)")
    return metrics_config_from_dict(data, path)
