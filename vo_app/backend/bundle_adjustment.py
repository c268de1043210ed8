"""The sliding-window bundle-adjustment back end (``vo-run --backend gtsam-ba``).

Driven frame by frame like the pose graph (:class:`~vo_app.backend.GtsamBackend`)::

    backend = GtsamBABackend(config)
    for step in steps:                   # StepResult of an online front end with feature tracks
        T_world_cam = backend.add(step)     # refined pose of the current frame, 4×4
    result = backend.finish()            # BackendResult: refined N×4×4 poses + diagnostics

What a keyframe step (``step.keyframe`` with ``step.observations``, at most one every
``keyframe_every`` frames) does:

1. its pose is initialised from the previous keyframe's refined pose composed with the front end's
   own relative motion (optionally rescaled by the front end's current scale in the back end's
   unit, ``scale_ratio_steps``);
2. its tracks join the landmark table (:mod:`vo_app.backend.landmarks`); tracks seen by at least
   two window keyframes are triangulated (midpoint, from the refined poses) or, with too little
   parallax, placed at the front end's depth;
3. a windowed batch Levenberg-Marquardt solve over the newest ``window_keyframes`` keyframes:
   ``GenericProjectionFactorCal3_S2`` per observation (robust kernel; its pixel sigma grows with
   the observation's age in keyframes, ``track_drift_px``, as a KLT track drifts), the front end's relative
   pose between consecutive keyframes as a ``BetweenFactorPose3`` prior, gauge and scale held (the
   first ``first_fixed_keyframes`` keyframes once the next has come, and with one alone the first
   baseline's length, while the first window fills; later the oldest ``fixed_keyframes`` of the
   window), and the views of up to ``frozen_keyframes`` older, frozen keyframes of the same
   landmarks at their fixed poses (the oldest ``frozen_views`` of each landmark). Keyframes leaving the window are frozen for good (the "fixed
   old poses" marginalisation: a windowed batch solve, chosen over ISAM2, whose marginals needed
   re-anchoring restarts in the pose graph, :mod:`vo_app.backend.smoother`), and landmarks only
   frozen keyframes saw are forgotten, so memory and time stay flat;
   A solve whose refined keyframe steps break from the front end's (length beyond
   ``guard_step_ratio``, direction beyond ``guard_step_deg``) is rejected: the window keeps its
   previous estimate instead of freezing a collapsed one in for good;
4. observations reprojecting beyond ``outlier_px`` (or points nearer than ``min_depth_baselines``)
   are dropped for good;
5. the road under the keyframe (``ground_sigma_rel`` > 0): the tracks it sees in the road region,
   triangulated against their views a few keyframes back, give a plane; its height against the
   median of the first ``ground_calibration`` heights turns into a length for the keyframe's step (a
   ``RangeFactorPose3`` in the solves that follow). The road under a car stays at one height, so this
   scale cannot drift the way the tracks' can (Song & Chandraker, CVPR 2014; hybrid's ``ground_anchor``
   does it in the front end). It assumes a camera on a car: turn it off for a handheld or flying one.

Every other frame is posed relative to its keyframe: the front end's relative pose (rescaled as in 1)
composed onto the keyframe's refined pose, so poses come out frame by frame online.
"""

from __future__ import annotations

import contextlib
import os
import sys
import time
from collections import Counter, deque

import gtsam
import numpy as np

from vo_core.errors import InputError
from vo_core.frontend import RunResult, StepResult
from vo_core.ground_plane import fit_ground_plane, road_region
from vo_core.pose import invert, make_pose, so3_exp, so3_log
from .ba_config import GtsamBAConfig, load_ba_config
from .landmarks import LandmarkTable, project, triangulate_midpoint
from .smoother import BackendResult, replay_run

__all__ = ["GtsamBABackend", "refine_run_ba", "no_tracks_error"]

#: Steps without any keyframe observations after which the front end is judged to have no tracks.
_NO_TRACKS_AFTER = 10


def no_tracks_error(frontend: str) -> InputError:
    return InputError(f"front end {frontend} reports no feature tracks (StepResult.observations), which the "
                      "bundle-adjustment back end needs",
                      "use --frontend klt or hybrid with --backend gtsam-ba, or --backend gtsam (pose graph)")


def _X(position: int) -> int:
    return gtsam.symbol("x", position)


def _L(track_id: int) -> int:
    return gtsam.symbol("l", track_id)


#: The refined focal length's key (``focal_sigma`` > 0).
_F = gtsam.symbol("f", 0)


@contextlib.contextmanager
def _native_stdout_silenced(active: bool):
    """While active, the process's file descriptor 1 goes to the null device: GTSAM's calibrated
    projection factor (``GeneralSFMFactor2``) writes a line to C++'s stdout for each view it finds
    behind its camera during a trial step (the view then counts zero; the gate drops it after the
    solve). Python's own stdout is flushed first, so nothing of ours is lost."""
    if not active:
        yield
        return
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "wb") as null:
            os.dup2(null.fileno(), 1)
            yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)


def _focal_prior(f0: float, sigma: float) -> gtsam.CustomFactor:
    """A prior on the refined focal length (a ``Cal3f``, one parameter) at ``f0``: GTSAM has no
    ``PriorFactorCal3f``; this is its one-line equivalent, called a few times per solve."""
    def error(this, values, H):
        if H is not None:
            H[0] = np.ones((1, 1))
        return np.array([values.atCal3f(_F).fx() - f0])
    return gtsam.CustomFactor(gtsam.noiseModel.Isotropic.Sigma(1, sigma), [_F], error)


def _scaled(T: np.ndarray, ratio: float) -> np.ndarray:
    out = np.array(T, dtype=np.float64)
    out[:3, 3] *= ratio
    return out


def _blend(T_a: np.ndarray, T_b: np.ndarray, f: float) -> np.ndarray:
    """The pose a fraction ``f`` of the way from ``T_a`` to ``T_b``: rotation along the geodesic,
    centre on the straight line."""
    R = T_a[:3, :3] @ so3_exp(f * so3_log(T_a[:3, :3].T @ T_b[:3, :3]))
    return make_pose(R, (1.0 - f) * T_a[:3, 3] + f * T_b[:3, 3])


class GtsamBABackend:
    """Online sliding-window bundle adjustment over a front end's keyframe tracks.

    Args:
        config: None (defaults), a :class:`GtsamBAConfig`, a mapping or a YAML preset path.
        frontend: the front end's name, for messages.
        **overrides: any field of :class:`GtsamBAConfig` (e.g. ``kernel="cauchy"``).
    """

    name = "gtsam-ba"
    #: keyframe poses and tracks only: the pose graph's skip measurements are not read (not computed)
    reads_extra_measurements = False

    def __init__(self, config=None, frontend: str = "the front end", **overrides):
        self.config: GtsamBAConfig = load_ba_config(config, **overrides)
        self.frontend = frontend
        self.reset()

    def reset(self) -> None:
        cfg = self.config
        self._table = LandmarkTable(cfg.max_track_keyframes, cfg.max_track_px)
        self._K: np.ndarray | None = None
        self._cal: gtsam.Cal3_S2 | None = None
        #: the front end's first fx, the refinement's anchor (``focal_sigma`` > 0)
        self._fx_given: float | None = None
        # Keyframes, by position: source index, the front end's pose, the refined pose (4×4 each).
        self._kf_index: list[int] = []
        self._kf_raw: list[np.ndarray] = []
        self._kf_est: list[np.ndarray] = []
        self._kf_pos_of: dict[int, int] = {}
        self._ratios: deque = deque(maxlen=max(cfg.scale_ratio_steps, 1))
        # Every frame: source index, its reference keyframe position (None before the first) and its
        # pose relative to that keyframe in the back end's unit.
        self._frames: list[int] = []
        self._ref: list[int | None] = []
        self._rel: list[np.ndarray] = []
        self._raw: list[np.ndarray] = []
        self._online: list[np.ndarray] = []
        self._seconds: list[float] = []
        self._solve_ms: list[float] = []
        self._n_landmarks: list[int] = []
        self._counts: Counter = Counter()
        self._noise_px = self._pixel_noise()
        self._noise_by_age: dict = {}
        #: road heights of the first keyframes (back-end units) and each step's road-scaled length target
        self._road_heights: list[float] = []
        self._ground_length: dict[int, float] = {}

    def _noise_at(self, age: int):
        """The pixel noise of an observation ``age`` keyframes after its landmark's first view."""
        if self.config.track_drift_px <= 0:
            return self._noise_px
        age = min(age, 64)
        noise = self._noise_by_age.get(age)
        if noise is None:
            noise = self._noise_by_age[age] = self._pixel_noise(float(np.hypot(self.config.pixel_sigma,
                                                                               self.config.track_drift_px * age)))
        return noise

    def _pixel_noise(self, sigma: float | None = None):
        cfg = self.config
        base = gtsam.noiseModel.Isotropic.Sigma(2, cfg.pixel_sigma if sigma is None else sigma)
        if cfg.kernel == "huber":
            return gtsam.noiseModel.Robust.Create(gtsam.noiseModel.mEstimator.Huber.Create(cfg.kernel_param), base)
        if cfg.kernel == "cauchy":
            return gtsam.noiseModel.Robust.Create(gtsam.noiseModel.mEstimator.Cauchy.Create(cfg.kernel_param), base)
        return base

    @property
    def ratio(self) -> float:
        """The front end's current length unit in the back end's unit (1 until measured)."""
        return float(np.median(self._ratios)) if self._ratios else 1.0

    # --------------------------------------------------------------------------------------------
    def add(self, step: StepResult) -> np.ndarray:
        """Add one frame; returns its refined ``T_world_cam`` (4×4)."""
        t0 = time.perf_counter()
        raw = np.asarray(step.T_world_cam, dtype=np.float64)
        self._frames.append(step.index)
        self._raw.append(raw)
        if step.keyframe and step.observations is not None and self._takes_keyframe(step):
            T = self._add_keyframe(step, raw)
            self._ref.append(len(self._kf_est) - 1)
            self._rel.append(np.eye(4))
        elif self._kf_est:
            ref = len(self._kf_est) - 1
            rel = _scaled(invert(self._kf_raw[ref]) @ raw, self.ratio)
            self._ref.append(ref)
            self._rel.append(rel)
            T = self._kf_est[ref] @ rel
        else:  # before the first keyframe: nothing to refine against
            self._ref.append(None)
            self._rel.append(raw)
            T = raw.copy()
        if not self._kf_est and len(self._frames) >= _NO_TRACKS_AFTER:
            raise no_tracks_error(self.frontend)
        self._online.append(T)
        self._seconds.append(time.perf_counter() - t0)
        return T

    def _takes_keyframe(self, step: StepResult) -> bool:
        """Whether a front-end keyframe becomes a back-end keyframe: one every ``keyframe_every``
        source frames at most (KLT makes nearly every KITTI frame a keyframe; triangulating over
        such short baselines lets the scale drift, and each solve costs)."""
        if not self._kf_index:
            return True
        return step.index - self._kf_index[-1] >= self.config.keyframe_every

    def _add_keyframe(self, step: StepResult, raw: np.ndarray) -> np.ndarray:
        cfg = self.config
        obs = step.observations
        if cfg.focal_sigma > 0:
            if self._K is None:  # the focal length is the back end's own from here on
                self._K, self._fx_given = obs.K.astype(np.float64).copy(), float(obs.K[0, 0])
        elif self._K is None or not np.allclose(obs.K, self._K, rtol=1e-9, atol=0.0):
            # The front end's current intrinsics (orb-map self-calibrates its focal length): every factor
            # is rebuilt with them, as if the whole window had been observed through this K.
            self._K = obs.K.copy()
            k = obs.K
            self._cal = gtsam.Cal3_S2(k[0, 0], k[1, 1], k[0, 1], k[0, 2], k[1, 2])
            for lm in self._table.landmarks.values():
                lm.factors.clear()
        pos = len(self._kf_est)
        if pos == 0:
            init = raw.copy()
        else:
            init = self._kf_est[pos - 1] @ _scaled(invert(self._kf_raw[pos - 1]) @ raw, self.ratio)
        self._kf_index.append(step.index)
        self._kf_raw.append(raw)
        self._kf_est.append(init)
        self._kf_pos_of[step.index] = pos
        self._table.add_keyframe(pos, obs.track_ids, obs.pixels_uv, obs.depths)
        self._counts["keyframes"] += 1
        self._counts["observations"] += len(obs.track_ids)
        if pos >= 1:
            t0 = time.perf_counter()
            self._solve(pos)
            if cfg.ground_sigma_rel > 0:
                self._measure_road(pos)
            self._solve_ms.append(1e3 * (time.perf_counter() - t0))
        if pos >= 1:
            raw_len = np.linalg.norm((invert(self._kf_raw[pos - 1]) @ raw)[:3, 3])
            est_len = np.linalg.norm((invert(self._kf_est[pos - 1]) @ self._kf_est[pos])[:3, 3])
            if raw_len > 1e-9 and est_len > 1e-9 and cfg.scale_ratio_steps > 0:
                self._ratios.append(est_len / raw_len)
        self._table.forget_before(pos + 2 - cfg.window_keyframes - cfg.frozen_keyframes)
        return self._kf_est[pos].copy()

    # --------------------------------------------------------------------------------------------
    def _solve(self, newest: int) -> None:
        """One windowed Levenberg-Marquardt solve ending at keyframe position ``newest``."""
        cfg = self.config
        first = max(0, newest - cfg.window_keyframes + 1)
        # Frozen keyframes before the window still see some of its landmarks: their views join the
        # solve at their fixed poses (as ORB-SLAM's local BA keeps covisible keyframes fixed), which
        # anchors the landmarks' depths over a longer baseline than the window's own.
        lo = max(0, first - cfg.frozen_keyframes)
        window = range(lo, newest + 1)
        graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
        hold = gtsam.noiseModel.Isotropic.Sigma(6, 1e-6)
        if first == 0:
            # Gauge and scale of the whole run: the first first_fixed_keyframes keyframes are held,
            # each at its estimate when the next one came (their short tracks refine them poorly and
            # their errors carry over to the whole run; see the preset). With one held, the first
            # baseline's length is held at the front end's (its rotation and direction are refined).
            fixed = set(range(min(cfg.first_fixed_keyframes, newest)))
            if len(fixed) == 1:
                baseline = float(np.linalg.norm(self._kf_raw[1][:3, 3] - self._kf_raw[0][:3, 3]))
                # 0.1 % of the length: a 1e-6 sigma makes the (nonlinear) range a wall that Levenberg-
                # Marquardt's linear step cannot follow, and it stopped without iterating.
                graph.add(gtsam.RangeFactorPose3(_X(0), _X(1), baseline,
                                                 gtsam.noiseModel.Isotropic.Sigma(1, 1e-3 * max(baseline, 1e-6))))
        else:  # the oldest keyframes of a full window are frozen: gauge and scale carry over
            fixed = set(range(lo, first + cfg.fixed_keyframes))
        for p in window:
            values.insert(_X(p), gtsam.Pose3(self._kf_est[p]))
        for p in fixed:
            graph.add(gtsam.PriorFactorPose3(_X(p), gtsam.Pose3(self._kf_est[p]), hold))
        refine_focal = cfg.focal_sigma > 0
        if refine_focal:
            f = float(self._K[0, 0])
            values.insert(_F, gtsam.Cal3f(f, float(self._K[0, 2]), float(self._K[1, 2])))
            graph.add(_focal_prior(f, cfg.focal_sigma * f))
        for p in window:
            if p not in fixed:
                self._add_odometry(graph, p)
        landmarks = self._select_landmarks(first, newest, fixed)
        in_window, first = first, lo  # the landmarks' observations from the frozen keyframes count from here on
        self._n_landmarks.append(len(landmarks))
        cap = cfg.frozen_views if cfg.frozen_views > 0 else len(self._kf_est)
        add, insert = graph.add, values.insert
        for lm in landmarks:
            insert(_L(lm.track_id), lm.point)
            frozen = 0
            cached = lm.factors
            for p in lm.obs:  # in keyframe order: the oldest frozen views (the longest lever) first
                if p < first:
                    continue
                if p < in_window:
                    frozen += 1
                    if frozen > cap:
                        continue
                factor = cached.get(p)
                if factor is None:
                    args = (np.asarray(lm.obs[p], np.float64), self._noise_at(p - lm.first), _X(p), _L(lm.track_id))
                    factor = cached[p] = (gtsam.GeneralSFMFactor2Cal3f(*args, _F) if refine_focal
                                          else gtsam.GenericProjectionFactorCal3_S2(*args, self._cal))
                add(factor)
        params = gtsam.LevenbergMarquardtParams()
        params.setMaxIterations(cfg.max_iterations)
        with _native_stdout_silenced(refine_focal):  # the constructor evaluates the error too
            optimizer = gtsam.LevenbergMarquardtOptimizer(graph, values, params)
            result = optimizer.optimize()
        self._counts["lm_iterations"] += optimizer.iterations()
        if cfg.guard_step_ratio > 0 and not self._plausible(result, window, fixed):
            self._counts["rejected_solves"] += 1
            self._gate(landmarks, first)
            return
        for p in window:
            if p not in fixed:
                self._kf_est[p] = result.atPose3(_X(p)).matrix()
        for lm in landmarks:
            lm.point = np.asarray(result.atPoint3(_L(lm.track_id)), np.float64)
        if refine_focal:
            lo_f, hi_f = (1.0 - cfg.focal_max_change) * self._fx_given, (1.0 + cfg.focal_max_change) * self._fx_given
            f = float(np.clip(result.atCal3f(_F).fx(), lo_f, hi_f))
            self._K[0, 0] = self._K[1, 1] = f
        self._gate(landmarks, first)

    def _measure_road(self, pos: int) -> None:
        """The road plane under keyframe ``pos``: the tracks it sees in the road region, triangulated
        (midpoint) between its refined pose and their oldest view in the last ``ground_span``
        keyframes. The first ``ground_calibration`` heights set the reference, later ones a length
        target for the step that ends at ``pos`` (its length × reference / height, one unit)."""
        cfg = self.config
        seen = self._table.seen.get(pos)
        if seen is None or pos < 1:
            return
        K = self._K
        table = self._table.landmarks
        lo = max(0, pos - cfg.ground_span)
        # The image size is not reported with the tracks: twice the principal point stands for it.
        road = road_region(self._table.seen_uv[pos], K[0, 2], 2 * K[0, 2], 2 * K[1, 2], cfg.road_top,
                           cfg.road_half_width)
        uv_a, uv_b, pa = [], [], []
        for tid in seen[road].tolist():
            lm = table.get(tid)
            if lm is None or pos not in lm.obs:
                continue
            older = next((q for q in lm.obs if lo <= q < pos), None)  # keys ascend: the oldest in the span
            if older is not None:
                uv_a.append(lm.obs[older])
                uv_b.append(lm.obs[pos])
                pa.append(older)
        if len(pa) < cfg.ground_min_points:
            self._counts["road_not_found"] += 1
            return
        T_b = self._kf_est[pos]
        T_a = np.stack([self._kf_est[q] for q in pa])
        X, parallax, ok = triangulate_midpoint(T_a, np.array(uv_a, np.float64), np.repeat(T_b[None], len(pa), axis=0),
                                               np.array(uv_b, np.float64), K)
        ok &= parallax >= cfg.min_parallax_deg
        Xc = (X[ok] - T_b[:3, 3]) @ T_b[:3, :3]  # R^T (X - c): keyframe pos's camera frame
        plane = fit_ground_plane(Xc, min_inliers=cfg.ground_min_points)
        if plane is None:
            self._counts["road_not_found"] += 1
            return
        if len(self._road_heights) < cfg.ground_calibration:
            self._road_heights.append(plane.height)
            return
        ref = float(np.median(self._road_heights))
        if abs(np.log(ref / plane.height)) > cfg.ground_gate:
            self._counts["road_gated"] += 1
            return
        length = float(np.linalg.norm(self._kf_est[pos][:3, 3] - self._kf_est[pos - 1][:3, 3]))
        self._ground_length[pos] = length * ref / plane.height
        self._counts["road_scaled_steps"] += 1
        for q in [q for q in self._ground_length if q <= pos - cfg.window_keyframes]:
            del self._ground_length[q]  # out of every window from here on: memory stays flat

    def _plausible(self, result, window, fixed) -> bool:
        """Whether every free keyframe's refined step agrees with the front end's within the guard
        (length factor ``guard_step_ratio``, direction ``guard_step_deg``)."""
        cfg = self.config
        pose = {p: (self._kf_est[p] if p in fixed else result.atPose3(_X(p)).matrix()) for p in window}
        for p in window:
            if p in fixed or p - 1 not in pose:
                continue
            t_est = (invert(pose[p - 1]) @ pose[p])[:3, 3]
            t_raw = _scaled(invert(self._kf_raw[p - 1]) @ self._kf_raw[p], self.ratio)[:3, 3]
            a, b = float(np.linalg.norm(t_est)), float(np.linalg.norm(t_raw))
            if a < 1e-9 or b < 1e-9:
                continue
            if not 1.0 / cfg.guard_step_ratio <= a / b <= cfg.guard_step_ratio:
                return False
            if np.degrees(np.arccos(np.clip(t_est @ t_raw / (a * b), -1.0, 1.0))) > cfg.guard_step_deg:
                return False
        return True

    def _add_odometry(self, graph: gtsam.NonlinearFactorGraph, p: int) -> None:
        """The front end's relative pose from keyframe ``p − 1`` to ``p`` (its chained measurements,
        rescaled to the back end's unit) as a between factor: a weak prior that holds the window
        where tracks are few; the reprojections decide where they are many."""
        cfg = self.config
        T = _scaled(invert(self._kf_raw[p - 1]) @ self._kf_raw[p], self.ratio)
        length = max(float(np.linalg.norm(T[:3, 3])), 1e-6)
        sig = np.array([cfg.odometry_sigma_rot] * 3 + [cfg.odometry_sigma_trans_rel * length] * 3)
        noise = gtsam.noiseModel.Robust.Create(gtsam.noiseModel.mEstimator.Cauchy.Create(3.0),
                                               gtsam.noiseModel.Diagonal.Sigmas(sig))
        graph.add(gtsam.BetweenFactorPose3(_X(p - 1), _X(p), gtsam.Pose3(T), noise))
        self._counts["odometry_factors"] += 1
        target = self._ground_length.get(p)
        if target is not None:
            graph.add(gtsam.RangeFactorPose3(_X(p - 1), _X(p), target,
                                             gtsam.noiseModel.Isotropic.Sigma(1, cfg.ground_sigma_rel * target)))
        if cfg.scale_sigma_rel > 0:
            graph.add(gtsam.RangeFactorPose3(_X(p - 1), _X(p), length,
                                             gtsam.noiseModel.Isotropic.Sigma(1, cfg.scale_sigma_rel * length)))

    def _select_landmarks(self, first: int, newest: int, fixed: set[int]) -> list:
        """Landmarks of this solve, about ``max_landmarks``: tracks seen by ≥ ``min_observations``
        window keyframes (one of them free), an equal share for every window keyframe (newest
        first), the longest tracks first; new ones are initialised on the way.

        The share matters: ranking the whole window by one score gave the newest keyframe all the
        landmarks, and older free keyframes that no chosen track reached were held by the weak
        odometry factor alone: a block of the window with its own gauge, whose drift the solve cannot see.
        """
        cfg = self.config
        seen = self._table.seen
        window = [p for p in range(first, newest + 1) if p in seen]
        tids, counts = np.unique(np.concatenate([seen[p] for p in window]), return_counts=True)
        keep = counts >= cfg.min_observations
        keep &= np.isin(tids, np.concatenate([seen[p] for p in window if p not in fixed]))
        tids, counts = tids[keep], counts[keep]
        table = self._table.landmarks
        chosen: dict[int, object] = {}
        rejected: set[int] = set()
        # Every window keyframe gets its share first (newest first), then the rest of the budget
        # goes to the window's longest tracks, those the newest keyframe sees first.
        share = max(cfg.max_landmarks // (2 * len(window)), 1)
        in_newest = np.isin(tids, seen[newest])
        by_rank = tids[np.lexsort((-counts, ~in_newest))]
        rounds = []
        for p in reversed(window):
            # A keyframe's tracks, longest first (ties in id order): a stable sort before the filtering
            # below is the same as after it.
            mine = np.intersect1d(seen[p], tids, assume_unique=True)
            rounds.append((p, share, mine[np.argsort(-counts[np.searchsorted(tids, mine)], kind="stable")]))
        rounds.append((None, cfg.max_landmarks, by_rank))
        for p, quota, mine in rounds:
            have = sum(1 for t in mine.tolist() if t in chosen) if p is not None else len(chosen)
            todo = [t for t in mine.tolist() if t not in chosen and t not in rejected]
            start = 0
            while have < quota and start < len(todo):
                batch = todo[start:start + quota - have]
                start += len(batch)
                fresh = []
                for tid in batch:
                    lm = table.get(tid)
                    if lm is None or sum(1 for q in lm.obs if q >= first) < cfg.min_observations:
                        rejected.add(tid)
                    elif lm.point is not None:
                        chosen[tid] = lm
                        have += 1
                    else:
                        fresh.append(lm)
                made = self._initialise(fresh, first)
                for lm in made:
                    chosen[lm.track_id] = lm
                have += len(made)
                rejected.update(lm.track_id for lm in fresh if lm.point is None)
        return list(chosen.values())

    def _initialise(self, fresh: list, first: int) -> list:
        """Triangulate new landmarks from their two most distant window views (midpoint), or place
        them at the front end's depth when the parallax is too small; returns those initialised."""
        if not fresh:
            return []
        cfg = self.config
        K = self._K
        views = [sorted(p for p in lm.obs if p >= first) for lm in fresh]
        pa, pb = [v[0] for v in views], [v[-1] for v in views]
        est = np.stack(self._kf_est[first:])
        uv_a = np.stack([lm.obs[p] for lm, p in zip(fresh, pa)])
        uv_b = np.stack([lm.obs[p] for lm, p in zip(fresh, pb)])
        ia, ib = np.array(pa) - first, np.array(pb) - first
        X, parallax, ok = triangulate_midpoint(est[ia], uv_a, est[ib], uv_b, K)
        good = ok & (parallax >= cfg.min_parallax_deg)
        out = []
        Kinv = np.linalg.inv(K)
        for k, lm in enumerate(fresh):
            if good[k]:
                lm.point = X[k]
                self._counts["triangulated"] += 1
            elif (cfg.depth_init and lm.depth_hint is not None and lm.depth_hint[0] in lm.obs
                  and lm.depth_hint[0] >= first):
                p, depth = lm.depth_hint
                ray = Kinv @ np.array([*lm.obs[p], 1.0])
                lm.point = (self._kf_est[p] @ np.array([*(ray * depth * self.ratio), 1.0]))[:3]
                self._counts["initialised_from_depth"] += 1
            else:
                continue
            out.append(lm)
        return out

    def _gate(self, landmarks: list, first: int) -> None:
        """Drop observations the solve leaves beyond ``outlier_px``, and points too near or behind."""
        cfg = self.config
        if not landmarks:
            return
        est = np.stack(self._kf_est[first:])  # the solve's keyframes only: the cost must not grow with the run
        views, pixels, counts = [], [], []
        for lm in landmarks:
            mine = [p for p in lm.obs if p >= first]
            views += mine
            pixels += [lm.obs[p] for p in mine]
            counts.append(len(mine))
        owner = np.repeat(np.arange(len(landmarks)), counts)  # each view's landmark
        ps = np.array(views) - first
        X = np.repeat(np.array([lm.point for lm in landmarks]), counts, axis=0)
        uv = np.array(pixels, np.float64)
        pred, z = project(est[ps], X, self._K)
        err = np.linalg.norm(pred - uv, axis=1)
        centres = est[:, :3, 3]
        baseline = float(np.mean(np.linalg.norm(np.diff(centres, axis=0), axis=1))) if len(centres) > 1 else 0.0
        too_near = z < cfg.min_depth_baselines * baseline
        bad = np.flatnonzero((err > cfg.outlier_px) | too_near | ~np.isfinite(err))
        for k in bad.tolist():
            landmarks[owner[k]].drop(views[k])
        self._counts["outlier_observations"] += len(bad)
        left = np.asarray(counts) - np.bincount(owner[bad], minlength=len(landmarks))
        for i in np.flatnonzero(left < cfg.min_observations).tolist():
            landmarks[i].point = None  # re-triangulated when seen again

    # --------------------------------------------------------------------------------------------
    def _final_poses(self) -> np.ndarray:
        """N×4×4 ``T_world_cam`` of every added frame from the keyframes' final estimates (see
        ``GtsamBAConfig.interpolate_frames``)."""
        out = []
        for k, (ref, rel) in enumerate(zip(self._ref, self._rel)):
            nxt = None if ref is None else ref + 1
            if (ref is None or not self.config.interpolate_frames or nxt >= len(self._kf_est)
                    or self._frames[k] == self._kf_index[ref]):
                out.append(rel if ref is None else self._kf_est[ref] @ rel)
                continue
            raw_a, raw_b, raw = self._kf_raw[ref], self._kf_raw[nxt], self._raw[k]
            raw_len = np.linalg.norm((invert(raw_a) @ raw_b)[:3, 3])
            est_len = np.linalg.norm((invert(self._kf_est[ref]) @ self._kf_est[nxt])[:3, 3])
            ratio = est_len / raw_len if raw_len > 1e-12 and est_len > 1e-12 else self.ratio
            from_a = self._kf_est[ref] @ _scaled(invert(raw_a) @ raw, ratio)
            from_b = self._kf_est[nxt] @ _scaled(invert(raw_b) @ raw, ratio)
            f = (self._frames[k] - self._kf_index[ref]) / (self._kf_index[nxt] - self._kf_index[ref])
            out.append(_blend(from_a, from_b, float(np.clip(f, 0.0, 1.0))))
        return np.stack(out)

    def finish(self) -> BackendResult:
        """Refined poses of every added frame (from its keyframes' final estimates, see
        ``GtsamBAConfig.interpolate_frames``), the online ones, the front end's, and diagnostics."""
        if not self._frames:
            raise InputError("the back end got no frames", "run a front end that poses at least one frame")
        if not self._kf_est:
            raise no_tracks_error(self.frontend)
        poses = self._final_poses()
        ms = 1e3 * np.asarray(self._seconds)
        solve = np.asarray(self._solve_ms) if self._solve_ms else np.zeros(1)
        diagnostics = {
            "backend": "gtsam-ba",
            "solver": "windowed_batch_lm",
            "frames": len(self._frames),
            "keyframes": len(self._kf_est),
            "window_keyframes": self.config.window_keyframes,
            "fixed_keyframes": self.config.fixed_keyframes,
            "kernel": self.config.kernel,
            "kernel_param": self.config.kernel_param,
            "counts": dict(self._counts),
            "landmarks_per_solve": float(np.mean(self._n_landmarks)) if self._n_landmarks else 0.0,
            "landmarks_in_memory": len(self._table),
            "scale_ratio_last": self.ratio,
            "focal_scale": (float(self._K[0, 0]) / self._fx_given) if self._fx_given else 1.0,
            # The road's height under the camera in the trajectory's unit (None: not measured, or off).
            "road_reference_height": (float(np.median(self._road_heights))
                                      if len(self._road_heights) >= self.config.ground_calibration else None),
            "ms_per_frame": {"mean": float(ms.mean()), "max": float(ms.max())},
            "ms_per_solve": {"mean": float(solve.mean()), "max": float(solve.max())},
            "warnings": [],
        }
        return BackendResult(list(self._frames), poses, np.stack(self._online), np.stack(self._raw),
                             np.ones(len(self._frames)), diagnostics)


def refine_run_ba(run: RunResult, config=None, progress: bool = False) -> tuple[RunResult, BackendResult]:
    """Refine a finished online run by bundle adjustment; returns
    ``(RunResult named '<frontend>+gtsam-ba', BackendResult)`` (like :func:`~vo_app.backend.refine_run`)."""
    if not run.steps:
        raise InputError(f"{run.frontend} posed no frame, there is nothing to refine", "check the input")
    if not any(s.observations is not None for s in run.steps):
        raise no_tracks_error(run.frontend)
    return replay_run(GtsamBABackend(config, frontend=run.frontend), run, "gtsam-ba", progress)
