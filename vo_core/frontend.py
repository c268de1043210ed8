"""The front-end interface every odometry method of monovo shares.

A front end consumes :class:`~vo_core.frame.Frame` objects one at a time (``step``) and reports the
current ``T_world_cam`` (see :mod:`vo_core.pose`), the relative-pose measurements it made (also over
skips, for the back end) and per-frame diagnostics. ``run(source)`` drives a whole source and
returns a :class:`RunResult`, from which the trajectory is taken. Offline methods (COLMAP) override
``run`` and report only the frames they could pose.

A front end whose work starts with something that depends on one frame alone (ORB's keypoints)
implements ``prepare``: ``run`` calls it in the read-ahead thread, a frame or two ahead, so it
overlaps the previous frame's ``step`` on a second core; ``step`` takes the result with
``_prepared_for(frame)`` and computes it itself when there is none (a caller that steps frames by hand).
"""

from __future__ import annotations

import re
import time
from abc import ABC, abstractmethod
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any, Callable, ClassVar, Iterable, Iterator

import numpy as np

from .frame import Frame
from .pose import relative_pose
from .prefetch import prefetched


@dataclass
class RelativePoseMeasurement:
    """A measured ``T_i_j`` (camera j in camera i) between source frame indices i and j.

    ``sigmas`` are standard deviations in GTSAM's Pose3 tangent order
    ``(rx, ry, rz [rad], tx, ty, tz [m])``; the front end derives them from its own diagnostics
    (inlier count, reprojection error). ``scale_known`` is False when the translation's scale is
    only consistent up to the monocular drift (all monocular methods); the back end can then
    treat scale as a free variable (Sim(3) graph).
    """

    i: int
    j: int
    T_i_j: np.ndarray
    sigmas: np.ndarray = field(default_factory=lambda: np.array([0.01, 0.01, 0.01, 0.1, 0.1, 0.1]))
    scale_known: bool = False


@dataclass
class TrackObservations:
    """What a keyframe saw of the scene, for a bundle-adjustment back end (``--backend gtsam-ba``).

    The front end stays ignorant of GTSAM: it only names its tracked points and where it saw them.

    Attributes:
        track_ids: (N,) int64, one id per scene point for the whole run; a point observed in several
            keyframes keeps its id, so equal ids across keyframes are one landmark.
        pixels_uv: N×2 float64 pixel coordinates (u right, v down) in this frame's image, whose
            intrinsics are ``K`` (the frame's :class:`~vo_core.camera.Camera`, undistorted).
        K: 3×3 intrinsics of those pixels.
        depths: (N,) float64 depth along z in this camera, in the trajectory's unit, NaN where the
            front end does not know it; None when it knows none (a back end may initialise
            landmarks from it).
    """

    track_ids: np.ndarray
    pixels_uv: np.ndarray
    K: np.ndarray
    depths: np.ndarray | None = None

    def __post_init__(self):
        self.track_ids = np.asarray(self.track_ids, dtype=np.int64).reshape(-1)
        self.pixels_uv = np.asarray(self.pixels_uv, dtype=np.float64).reshape(-1, 2)
        self.K = np.asarray(self.K, dtype=np.float64).reshape(3, 3)
        if len(self.track_ids) != len(self.pixels_uv):
            raise ValueError(f"{len(self.track_ids)} track ids for {len(self.pixels_uv)} pixels")
        if self.depths is not None:
            self.depths = np.asarray(self.depths, dtype=np.float64).reshape(-1)
            if len(self.depths) != len(self.track_ids):
                raise ValueError(f"{len(self.depths)} depths for {len(self.track_ids)} tracks")


@dataclass
class StepResult:
    """What a front end knows after seeing frame ``index``."""

    index: int
    timestamp: float
    T_world_cam: np.ndarray
    measurements: list[RelativePoseMeasurement] = field(default_factory=list)
    #: True when this frame's motion could not be measured and was extrapolated
    #: (constant velocity); counted in the summary.
    tracking_lost: bool = False
    diagnostics: dict = field(default_factory=dict)
    #: True when the front end made this frame a keyframe (it then may carry ``observations``).
    keyframe: bool = False
    #: The keyframe's tracked points (None on other frames and for front ends without tracks).
    observations: TrackObservations | None = None


@dataclass
class RunResult:
    frontend: str
    steps: list[StepResult]
    seconds: float
    #: Frame indices the source yielded (all of them, also those the front end could not pose).
    frame_indices: list[int] = field(default_factory=list)
    notes: dict = field(default_factory=dict)

    @property
    def poses(self) -> np.ndarray:
        """N×4×4 ``T_world_cam`` of the posed frames, in frame order."""
        return np.stack([s.T_world_cam for s in self.steps]) if self.steps else np.zeros((0, 4, 4))

    @property
    def posed_indices(self) -> list[int]:
        return [s.index for s in self.steps]

    @property
    def timestamps(self) -> np.ndarray:
        return np.array([s.timestamp for s in self.steps], dtype=np.float64)

    @property
    def tracking_lost_frames(self) -> list[int]:
        return [s.index for s in self.steps if s.tracking_lost]

    @property
    def missing_frames(self) -> list[int]:
        posed = set(self.posed_indices)
        return [i for i in self.frame_indices if i not in posed]

    @property
    def lost_by_reason(self) -> dict[str, int]:
        """Tracking-lost frames counted by reason (:func:`loss_reason_counts`)."""
        return loss_reason_counts(self.steps)

    @property
    def measurements(self) -> list[RelativePoseMeasurement]:
        return [m for s in self.steps for m in s.measurements]

    @property
    def fps(self) -> float:
        n = len(self.frame_indices) or len(self.steps)
        return n / self.seconds if self.seconds > 0 else float("inf")


def loss_reason_counts(steps) -> dict[str, int]:
    """How many frames were lost for each reason: ``{reason: count}`` over :class:`StepResult` s.

    A front end names the reason in ``diagnostics["reason"]`` (``orb-map``: a short code such as
    ``few_matches``; the frame-to-frame front ends a sentence, counted by its text before the first
    ``(`` or ``:`` with numbers as ``#``, so "too few matches to keyframe 3 (20 < 60)" and "... keyframe
    9 (2 < 60)" are one reason); a lost frame without one counts as ``unknown``.
    """
    counts: dict[str, int] = {}
    for s in steps:
        if not s.tracking_lost:
            continue
        reason = str((s.diagnostics or {}).get("reason") or "unknown")
        key = re.sub(r"\d+(\.\d+)?", "#", reason.split("(")[0].split(":")[0]).strip() or "unknown"
        counts[key] = counts.get(key, 0) + 1
    return dict(sorted(counts.items(), key=lambda kv: (-kv[1], kv[0])))


ProgressFn = Callable[[StepResult], None]


class FrontEnd(ABC):
    """Base class: subclasses implement :meth:`reset` and :meth:`step`."""

    #: Registry name (``--frontend NAME``).
    name: str = "frontend"
    #: Online front ends produce one pose per frame as it arrives.
    online: bool = True
    #: Frames :meth:`run` reads ahead in a background thread (decode overlaps the work; 0: none).
    prefetch: int = 2
    #: Whether keyframe observations carry track ids that persist across keyframes (what bundle
    #: adjustment needs); None: the front end does not say, and a back end finds out when it runs.
    persistent_track_ids: ClassVar[bool | None] = None
    #: The keyword options, besides ``config``, this front end takes from the command line
    #: (``vo-run`` passes these and refuses a flag that is not among them): ``gt_scale``, ``device``,
    #: ``weights``, ``camera_height_m``, ``work_dir``, ``clean``, ``verbose``.
    cli_options: ClassVar[frozenset[str]] = frozenset()

    #: Whether the steps carry the measurements beyond each frame's own (e.g. keyframe-to-keyframe
    #: skips for a pose graph); see :meth:`set_extra_measurements`.
    extra_measurements: bool = True

    def set_extra_measurements(self, enabled: bool) -> None:
        """Say whether anything reads the extra relative-pose measurements (the pipeline turns them
        off when no back end does): a front end may then skip computing them. Poses must not change."""
        self.extra_measurements = bool(enabled)

    @abstractmethod
    def reset(self) -> None:
        """Forget all state; the next frame becomes the world origin."""

    @abstractmethod
    def step(self, frame: Frame) -> StepResult:
        """Process one frame and return its pose estimate (T_world_cam)."""

    #: Whether :meth:`prepare` does work (run then calls it in the read-ahead thread).
    prepares: ClassVar[bool] = False
    #: Frames prepared at once (> 1: a pool of threads beside the read-ahead thread, for a prepare that
    #: takes longer than a step, e.g. a network per frame; prepare must then not depend on the order
    #: of its calls).
    prepare_workers: ClassVar[int] = 1

    def prepare(self, frame: Frame) -> Any:
        """Work on ``frame`` alone that :meth:`step` needs first (e.g. keypoints and descriptors).

        :meth:`run` calls it in the read-ahead thread while an earlier frame is stepped, so it must not
        read or write anything :meth:`step` changes; the result must be what ``step`` would compute.
        """
        return None

    def _prepared_for(self, frame: Frame) -> Any:
        """What :meth:`prepare` made of this very frame object in :meth:`run`, else None."""
        held = getattr(self, "_prepared", None)
        return held[1] if held is not None and held[0] is frame else None

    def _prepared_frames(self, frames: Iterable[Frame]) -> Iterator[tuple[Frame, Any]]:
        """``(frame, prepare(frame))`` in order; with ``prepare_workers`` > 1 that many frames at once."""
        workers = max(1, int(self.prepare_workers))
        if workers == 1:
            for frame in frames:
                yield frame, self.prepare(frame)
            return
        with ThreadPoolExecutor(workers, thread_name_prefix="monovo-prepare") as pool:
            pending: deque = deque()
            for frame in frames:
                pending.append((frame, pool.submit(self.prepare, frame)))
                if len(pending) >= workers:
                    done, job = pending.popleft()
                    yield done, job.result()
            while pending:
                done, job = pending.popleft()
                yield done, job.result()

    def run(self, frames: Iterable[Frame], progress: ProgressFn | None = None) -> RunResult:
        self.reset()
        steps: list[StepResult] = []
        indices: list[int] = []
        t0 = time.perf_counter()
        items = self._prepared_frames(frames) if self.prepares else ((f, None) for f in frames)
        try:
            for frame, prepared in prefetched(items, self.prefetch):
                indices.append(frame.index)
                self._prepared = (frame, prepared)
                res = self.step(frame)
                steps.append(res)
                if progress is not None:
                    progress(res)
        finally:
            self._prepared = None
        return RunResult(self.name, steps, time.perf_counter() - t0, indices)


def constant_velocity(prev_T_world: np.ndarray, prev_prev_T_world: np.ndarray | None) -> np.ndarray:
    """Extrapolate the next ``T_world_cam`` assuming the last relative motion repeats."""
    if prev_prev_T_world is None:
        return prev_T_world.copy()
    return prev_T_world @ relative_pose(prev_prev_T_world, prev_T_world)
