"""Back ends that refine an online front end's odometry (``vo-run --backend gtsam | gtsam-ba``).

* :class:`GtsamBackend` — online ISAM2 fixed-lag pose graph: ``add(step) -> T_world_cam`` per frame,
  ``finish() -> BackendResult`` (:mod:`vo_app.backend.smoother`);
* :func:`optimize_batch` — the batch Levenberg-Marquardt solve of the same graph
  (:mod:`vo_app.backend.gtsam_graph`);
* :class:`GtsamBABackend` — sliding-window bundle adjustment over the front end's keyframe feature
  tracks (:mod:`vo_app.backend.bundle_adjustment`, landmarks in :mod:`vo_app.backend.landmarks`),
  the same ``add``/``finish`` interface; :func:`refine_run_ba` refines a finished run;
* :class:`GtsamBackendConfig` / :class:`GtsamBAConfig` — parameters, mirroring
  ``configs/backend/gtsam.yaml`` / ``configs/backend/gtsam_ba.yaml``.
"""

from __future__ import annotations

from pathlib import Path

from vo_core.errors import InputError
from .ba_config import BA_KERNELS, DEFAULT_BA_YAML, GtsamBAConfig, load_ba_config
from .bundle_adjustment import GtsamBABackend, refine_run_ba
from .config import DEFAULT_BACKEND_YAML, KERNELS, GtsamBackendConfig, load_backend_config
from .gtsam_graph import BatchResult, optimize_batch
from .smoother import BackendResult, GtsamBackend, refine_run

__all__ = ["GtsamBackend", "BackendResult", "GtsamBackendConfig", "load_backend_config", "KERNELS",
           "DEFAULT_BACKEND_YAML", "optimize_batch", "BatchResult", "refine_run", "build_backend",
           "GtsamBABackend", "GtsamBAConfig", "load_ba_config", "BA_KERNELS", "DEFAULT_BA_YAML", "refine_run_ba",
           "BACKEND_NAMES"]

#: ``--backend`` names of the back ends (``none`` is no back end).
BACKEND_NAMES = ("gtsam", "gtsam-ba")


def build_backend(config: Path | str | None = None, kind: str = "gtsam", frontend: str = "the front end",
                  **overrides):
    """A back end from a YAML preset (default ``configs/backend/gtsam.yaml`` for ``kind="gtsam"``,
    ``configs/backend/gtsam_ba.yaml`` for ``"gtsam-ba"``); ``frontend`` names the front end in messages."""
    if kind == "gtsam":
        if config is None and DEFAULT_BACKEND_YAML.is_file():
            config = DEFAULT_BACKEND_YAML
        return GtsamBackend(config, **overrides)
    if kind == "gtsam-ba":
        if config is None and DEFAULT_BA_YAML.is_file():
            config = DEFAULT_BA_YAML
        return GtsamBABackend(config, frontend=frontend, **overrides)
    raise InputError(f"unknown back end {kind!r}", f"choose one of: {', '.join(BACKEND_NAMES)}")
