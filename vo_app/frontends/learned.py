"""``learned``: PoseNet odometry with the scale kept by DepthNet (``vo-run --frontend learned``).

Per new frame t+1 (online; the triplet centred on t needs t+1, one frame of latency for the
measurements, none for the pose):

* ``mode: triplet`` — PoseNet on ``(I_{t−1}, I_t, I_{t+1})`` gives ``T_t_{t−1}`` and ``T_t_{t+1}``
  (its attention sees both motions, the way it was trained); ``mode: pairwise`` — PoseNet on
  ``(I_t, I_{t+1})`` gives ``T_t_{t+1}`` (also the first step of a triplet run, when no t−1 exists);
* the translations are in the units of frame t's network depth; times ``k_t`` they are in trajectory
  units, and ``T_world_{t+1} = T_world_t @ T_t_{t+1}``;
* DepthNet's depth of frame t+1 (computed once per frame) is compared with the depth that the step
  implies for it, which sets ``k_{t+1}`` (:mod:`vo_app.frontends.base`, :mod:`.depth_scale`).

Measurements for the back end, all ``scale_known=False``: the step ``(t, t+1)`` always; in triplet
mode with ``skip_measurements`` the skip ``(t−1, t+1) = T_t_{t−1}⁻¹ @ T_t_{t+1}``, which carries the
triplet's second motion, otherwise ``(t, t−1)`` itself. Not both: the skip is the composition of the
two, and offering all three would count the same PoseNet output twice.
"""

from __future__ import annotations

import time
from concurrent.futures import ThreadPoolExecutor, wait
from dataclasses import dataclass

import numpy as np

from vo_core.frame import Frame
from vo_core.frontend import RelativePoseMeasurement, StepResult
from vo_core.pose import invert
from vo_core.presets import at_least, one_of
from .base import FrameState, NetworkFrontEnd, NetworkFrontEndConfig
from .network_runner import ROADS_WEIGHTS

__all__ = ["LearnedConfig", "LearnedFrontEnd"]

MODES = ("triplet", "pairwise")


@dataclass
class LearnedConfig(NetworkFrontEndConfig):
    """Options of ``learned`` (mirrored by ``configs/run/learned.yaml``)."""

    mode: str = "triplet"
    skip_measurements: bool = True
    #: Run DepthNet on every n-th frame only (speed); the frames between keep the last factor. Not the
    #: default: 2 cost 9 % / 15 % ATE on KITTI 01 / the 03 video (3.21 → 3.51 m, 15.3 → 17.6 m; KITTI 00 5.80 → 5.25).
    depth_every: int = 1
    #: Run DepthNet of the new frame in a second thread while PoseNet runs (the two are independent):
    #: two single-threaded networks side by side on two cores, where one network on two threads loses.
    #: The same poses; on KITTI 00 (bench_frontends, one run, loaded 2-core machine) 9.4 → 11.8 fps best,
    #: 6.4 → 7.7 median, 2.46x → 3.09x the floor. In ``run`` (depth_every 1) DepthNet goes further ahead:
    #: two frames' DepthNets at once in the prepare threads (``FrontEnd.prepare_workers``), PoseNet in the
    #: step; the same poses (tested). KITTI 00 (bench_frontends, quiet): 78.3 → 133.6 fps; the shipped
    #: networks at 416x128 inputs 24.7 → 43.4 fps.
    overlap_depth: bool = True

    def __post_init__(self):
        super().__post_init__()
        at_least(self, 1, "depth_every", fix="use 1 (every frame)")
        one_of(self, "mode", choices=MODES)


class LearnedFrontEnd(NetworkFrontEnd):
    """PoseNet + DepthNet online odometry; options as :class:`~vo_app.frontends.base.NetworkFrontEnd`."""

    name = "learned"
    config_class = LearnedConfig
    needs = ("depth_net", "pose_net")
    #: v2: its PoseNet reads turns that v1's reads as straight (MODEL_CARD_v2_416x128.md); ATE on KITTI
    #: 00 / 01 / 03 301-800 / 03 701-800 3.44 / 1.88 / 10.49 / 1.31 m against v1's 5.80 / 3.21 / 15.28 / 1.33
    #: (benchmarks/bench_real_clips.py, one thread).
    default_weights = ROADS_WEIGHTS
    #: the thread of ``overlap_depth``, made on first use
    _worker: ThreadPoolExecutor | None = None

    @property
    def prepares(self) -> bool:
        return self.config.overlap_depth and self.config.depth_every == 1

    #: DepthNet is most of a frame's work (KITTI 00, 416x128 inputs: 38 of 44 ms), so two frames' DepthNets
    #: run at once, in two single-threaded sessions, while PoseNet runs in the step.
    prepare_workers = 2

    def prepare(self, frame: Frame) -> np.ndarray:
        """DepthNet of ``frame`` (the provider caches it; the step then reads it from there)."""
        return self.provider.depth(frame)

    def step(self, frame: Frame) -> StepResult:
        t0 = time.perf_counter()
        cfg = self.config
        problem = self._unusable(frame)
        if problem is not None:
            return self._lost(frame, None, problem, t0)
        if not self._states:
            return self._first(frame, self.provider.depth(frame), t0)
        want_depth = self._n_frames % cfg.depth_every == 0
        depth = self._prepared_for(frame)  # run(): DepthNet already ran in a prepare thread
        job = None
        if want_depth and depth is None and cfg.overlap_depth:
            self.provider.prepare(frame)  # the frame's input is made here, so the two threads only read it
            job = self._depth_worker().submit(self.provider.depth, frame)
        try:
            return self._step(frame, want_depth, job, t0, depth)
        finally:
            if job is not None:
                wait([job])  # never leave DepthNet running into the next frame

    def _depth_worker(self) -> ThreadPoolExecutor:
        if self._worker is None:
            self._worker = ThreadPoolExecutor(max_workers=1, thread_name_prefix="depthnet")
        return self._worker

    def _step(self, frame: Frame, want_depth: bool, job, t0: float, depth: np.ndarray | None = None) -> StepResult:
        cfg = self.config
        if depth is None and job is None and want_depth:
            depth = self.provider.depth(frame)
        prev = self._states[-1]
        before = self._states[-2] if len(self._states) > 1 else None
        if cfg.mode == "triplet" and before is not None:
            T_t_back, T_t_fwd = self.provider.pose_triplet(before.frame, prev.frame, frame)
            T_t_back, used = self._scaled(T_t_back, prev.k), "triplet"
        else:
            T_t_back, T_t_fwd, used = None, self.provider.pose_pair(prev.frame, frame), "pairwise"
        T_t_fwd = self._scaled(T_t_fwd, prev.k)
        if job is not None:
            depth = job.result()
        if not np.all(np.isfinite(T_t_fwd)) or (T_t_back is not None and not np.all(np.isfinite(T_t_back))):
            return self._lost(frame, depth, "posenet_not_finite", t0)
        self._count(f"posenet:{used}")

        T_world = prev.T_world_cam @ T_t_fwd
        measurements = [RelativePoseMeasurement(prev.frame.index, frame.index, T_t_fwd,
                                                self._posenet_sigmas(T_t_fwd))]
        if T_t_back is not None:
            if cfg.skip_measurements:
                T_skip = invert(T_t_back) @ T_t_fwd
                # Composed of two PoseNet motions: variances add.
                measurements.append(RelativePoseMeasurement(before.frame.index, frame.index, T_skip,
                                                            self._posenet_sigmas(T_skip, np.sqrt(2.0))))
            else:
                measurements.append(RelativePoseMeasurement(prev.frame.index, before.frame.index, T_t_back,
                                                            self._posenet_sigmas(T_t_back)))
        k, scale_diag = self._carry_scale(depth, self.provider.camera(frame).K, T_world)
        self._push(FrameState(frame, T_world, depth, k))
        return StepResult(frame.index, frame.timestamp, T_world, measurements,
                          diagnostics={"pose_source": f"posenet_{used}", **scale_diag,
                                       "translation": float(np.linalg.norm(T_t_fwd[:3, 3])),
                                       "seconds": time.perf_counter() - t0})
