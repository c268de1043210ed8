"""Typed parameters of the GTSAM pose-graph back end, mirroring ``configs/backend/gtsam.yaml``.

``load_backend_config(config)`` takes None (the defaults below), a :class:`GtsamBackendConfig`, a
mapping of option names or the path of a YAML preset laid out like ``configs/backend/gtsam.yaml``
(``backend: gtsam`` and an ``options:`` mapping; a partial mapping overrides only what it names).
Unknown names and values of the wrong type raise :class:`~vo_core.errors.InputError`: a typo must not
silently fall back to a default.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from vo_core.configs import config_path
from vo_core.presets import at_least, load_preset_config, non_negative, one_of, positive

__all__ = ["GtsamBackendConfig", "KERNELS", "DEFAULT_BACKEND_YAML", "load_backend_config", "load_backend_preset"]

DEFAULT_BACKEND_YAML = config_path("backend", "gtsam.yaml")

#: Robust kernels applied to the whitened residual norm of every relative-pose factor.
KERNELS = ("cauchy", "huber", "none")


@dataclass(frozen=True)
class GtsamBackendConfig:
    """Parameters of :class:`~vo_app.backend.GtsamBackend` (see the YAML preset for the why)."""

    #: Frames kept in the ISAM2 fixed-lag smoother; older poses are marginalised and then fixed.
    window: int = 20
    #: False keeps only each frame's measurement from its most recent reference frame (a plain
    #: odometry chain); True also uses the front end's measurements over skips (t→t+2, ...).
    use_skip_measurements: bool = True
    #: Measurements spanning more than this many graph frames are dropped (0: no limit).
    max_gap: int = 0
    #: Robust kernel and its threshold in whitened units (standard deviations of the residual norm).
    kernel: str = "cauchy"
    kernel_param: float = 3.0
    #: Lower bounds of the front end's sigmas (rad, m): an over-confident measurement must not
    #: freeze the graph (nor a zero sigma make it singular).
    sigma_floor_rot: float = 0.001
    sigma_floor_trans: float = 0.01
    #: Prior that fixes the gauge at the first frame (rad, m; and log-scale in the Sim(3) graph).
    prior_sigma: float = 1.0e-6
    #: Weak factor from the front end's own pose that bridges a frame no measurement reaches.
    bridge_sigma_rot: float = 0.5
    bridge_sigma_trans: float = 10.0
    #: Sim(3) graph: every pose also gets a scale, so monocular scale drift can be corrected where
    #: measurements over skips disagree with the chained consecutive ones.
    sim3: bool = False
    #: Std. dev. of log relative scale of a measurement whose scale is not known, per frame of gap.
    sim3_scale_sigma: float = 0.05
    #: Std. dev. of log relative scale of a measurement whose scale is known (``scale_known``).
    sim3_known_scale_sigma: float = 0.001
    #: ISAM2 relinearisation threshold (tangent-space step size) and extra iterations per frame
    #: (ISAM2 takes one Gauss-Newton step per update; robust kernels converge better with two).
    relinearize_threshold: float = 0.001
    extra_iterations: int = 1

    def __post_init__(self):
        one_of(self, "kernel", choices=KERNELS, what="robust kernel")
        at_least(self, 2, "window", fix="set options.window in the --backend-config YAML")
        non_negative(self, "max_gap", "extra_iterations")
        positive(self, "kernel_param", "sigma_floor_rot", "sigma_floor_trans", "prior_sigma", "bridge_sigma_rot",
                 "bridge_sigma_trans", "sim3_scale_sigma", "sim3_known_scale_sigma", "relinearize_threshold")


def load_backend_config(config: Any = None, **overrides) -> GtsamBackendConfig:
    """Defaults, then a preset (path, mapping or instance), then keyword overrides."""
    return load_backend_preset(GtsamBackendConfig, "gtsam", config, **overrides)


def load_backend_preset(cls: type, kind: str, config: Any = None, **overrides):
    """The config ``cls`` of back end ``kind`` (:func:`vo_core.presets.load_preset_config`): defaults,
    then a preset passed with ``--backend-config`` (path, mapping or instance) whose ``backend:`` key
    is ``kind`` when present, then keyword overrides. Every back end's loader is this one."""
    return load_preset_config(cls, config, kind_key="backend", kind=kind, flag="--backend-config", **overrides)
