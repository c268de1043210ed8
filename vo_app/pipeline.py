"""The one pipeline: a frame source through a front end and an optional back end to trajectories.

``vo-run``, the ``vo-eval`` suites and library users all drive a method through :func:`run`::

    from vo_app.pipeline import build_backend, run
    from vo_app.registry import build_frontend
    from vo_core.sources.factory import open_source

    frontend = build_frontend("klt")
    outcome = run(open_source(video="drive.mp4", fov=60), frontend, build_backend("gtsam-ba", frontend))
    outcome.final          # the refined trajectory (evo PoseTrajectory3D, source frame indices in meta)

The path of a frame is one way: the source decodes it (read ahead in a thread, :mod:`vo_core.prefetch`),
the front end poses it (``step``), the back end, when there is one, takes the step as it comes
(``add``) and refines at the end (``finish``); nothing flows back. Refined poses are paired with the
steps the back end received, in its order, so a front end that drops a step from its result after the
fact cannot shift them.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable

import numpy as np
from evo.core.trajectory import PoseTrajectory3D

from vo_core import trajectory as tr
from vo_core.errors import InputError
from vo_core.frontend import FrontEnd, RunResult, StepResult

from . import backend as backends
from .registry import available_frontends

__all__ = ["RunOutcome", "BACKEND_CHOICES", "build_backend", "backend_unavailable_reason", "run"]

#: ``--backend`` values: ``none`` is no back end.
BACKEND_CHOICES = ("none", *backends.BACKEND_NAMES)


@dataclass
class RunOutcome:
    """What one run of a method on one source produced."""

    result: RunResult
    #: the front end's own poses (``T_world_cam``), named after the front end
    raw: PoseTrajectory3D
    #: the back end's poses of the same frames, named ``<front end>+<back end>``; None without one
    refined: PoseTrajectory3D | None
    backend: str
    backend_diagnostics: dict | None
    #: wall time of front end plus back end over every frame the source yielded
    seconds: float

    @property
    def final(self) -> PoseTrajectory3D:
        return self.refined if self.refined is not None else self.raw

    @property
    def fps(self) -> float | None:
        return len(self.result.frame_indices) / self.seconds if self.seconds > 0 else None


def backend_unavailable_reason(kind: str, frontend: type[FrontEnd] | FrontEnd) -> str | None:
    """Why back end ``kind`` cannot refine this front end (known before running), else None."""
    if kind == "none":
        return None
    name = getattr(frontend, "base_name", None) or getattr(frontend, "name", "the front end")
    if not frontend.online:
        return f"{name} is offline (whole-sequence SfM); an online back end does not apply"
    if kind == "gtsam-ba" and getattr(frontend, "persistent_track_ids", None) is False:
        # Known before running (orb's keypoint ids are per frame); a front end that does not say is
        # run, and the back end's InputError names what is missing.
        return f"{name} reports no feature tracks; bundle adjustment does not apply"
    return None


def _fitting_frontends(kind: str) -> str:
    fits = [name for name, cls in available_frontends().items() if backend_unavailable_reason(kind, cls) is None]
    return ", ".join(fits) or "none in this build"


def build_backend(kind: str, frontend: FrontEnd, config=None, source=None):
    """The back end ``kind`` (``none``, ``gtsam``, ``gtsam-ba``) for ``frontend``, from ``config`` (a YAML
    path; default its preset in ``configs/backend/``); None for ``none``. One InputError line when it
    does not apply to this front end, naming the ones it does apply to. Given the ``source`` and no
    ``config``, ``gtsam-ba`` on a camera that is not on a road vehicle (``source.vehicle_camera``
    False: EuRoC, TUM) gets its preset without the road prior (:func:`road_prior_dropped`)."""
    if kind not in BACKEND_CHOICES:
        raise InputError(f"unknown back end {kind!r}", f"choose one of: {', '.join(BACKEND_CHOICES)}")
    if kind == "none":
        return None
    reason = backend_unavailable_reason(kind, frontend)
    if reason is not None:
        raise InputError(f"--backend {kind} does not apply: {reason}",
                         f"drop the back end, or choose a front end it applies to ({_fitting_frontends(kind)})")
    if road_prior_dropped(kind, config, source):
        config = {"ground_sigma_rel": 0.0}
    return backends.build_backend(config, kind=kind, frontend=frontend.name)


def road_prior_dropped(kind: str, config, source) -> bool:
    """Whether :func:`build_backend` leaves ``gtsam-ba``'s road prior out: no ``config`` was named and
    the source's camera is not on a road vehicle (a MAV's or a hand's floor does not stay at one height)."""
    return kind == "gtsam-ba" and config is None and source is not None and not getattr(source, "vehicle_camera", True)


def run(source, frontend: FrontEnd, backend=None, *,
        progress: Callable[[StepResult], None] | None = None, keep_observations: bool = False) -> RunOutcome:
    """Drive every frame of ``source`` through ``frontend`` (and ``backend``, from :func:`build_backend`).

    ``progress(step)`` is called once per posed frame, after the back end has taken it. A keyframe's
    tracks (``StepResult.observations``) are dropped once the back end has taken the step, unless
    ``keep_observations`` (to replay the run through a back end later): kept, they and the heap they pin
    grow a long run's memory (``benchmarks/bench_memory.py``, 2000 frames: hybrid 2.4 against 1.5 MB per
    1000 frames here; stepped by hand with every step kept, 26 against 1.8). Raises InputError when the
    front end posed no frame (nothing that looks like a trajectory is returned).
    """
    fed: list[StepResult] = []  # the steps the back end saw, in its order (its poses come back in this order)
    # Only a back end reads the measurements beyond each frame's own (the pose graph's skips).
    frontend.set_extra_measurements(backend is not None and getattr(backend, "reads_extra_measurements", True))

    def on_step(step: StepResult) -> None:
        if backend is not None:
            backend.add(step)
            fed.append(step)
        if not keep_observations:
            step.observations = None  # the back end copied what it reads (gtsam-ba's window)
        if progress is not None:
            progress(step)

    t0 = time.perf_counter()
    result = frontend.run(source, progress=on_step)
    refined_result = backend.finish() if backend is not None else None
    seconds = time.perf_counter() - t0
    if not result.steps:
        raise InputError(f"{frontend.name} posed no frame of {getattr(source, 'name', 'the source')}",
                         "check the input (texture, motion) or try another front end")
    raw = tr.from_poses(result.poses, result.timestamps, result.posed_indices, frontend.name)
    refined, kind = None, "none"
    if refined_result is not None:
        kind = backend.name
        posed = set(result.posed_indices)
        keep = [k for k, st in enumerate(fed) if st.index in posed]
        refined = tr.from_poses(np.asarray(refined_result.poses)[keep], [fed[k].timestamp for k in keep],
                                [fed[k].index for k in keep], f"{frontend.name}+{kind}")
    return RunOutcome(result, raw, refined, kind,
                      getattr(refined_result, "diagnostics", None) if refined_result is not None else None, seconds)
