"""The online GTSAM back end: an ISAM2 fixed-lag smoother over the front end's measurements.

``vo-run --backend gtsam`` drives it frame by frame::

    backend = GtsamBackend(config)
    for step in steps:                 # StepResult of an online front end
        T_world_cam = backend.add(step)   # refined pose of the current frame, 4×4
    result = backend.finish()          # BackendResult: refined N×4×4 poses + diagnostics

Each :meth:`GtsamBackend.add` inserts the frame's node (initialised from the previous node's
estimate composed with the front end's own motion, which no outlier edge can corrupt), its edges
(:mod:`vo_app.backend.gtsam_graph`) and runs ISAM2 (``gtsam.IncrementalFixedLagSmoother``). Frames
older than ``window`` are marginalised; their last estimate is kept, and a later measurement from
such a frame becomes a prior on the newer frame at (frozen estimate ∘ measurement) — the
"fix the old poses" treatment of fixed-lag visual odometry. A frame no measurement reaches is
bridged with a weak edge from the front end's own poses and reported; it never aborts a run.
"""

from __future__ import annotations

import sys
import time
from collections import Counter
from dataclasses import dataclass, replace

import gtsam
import numpy as np

from vo_core.errors import InputError
from vo_core.frontend import RunResult, StepResult
from vo_core.pose import invert
from .config import GtsamBackendConfig, load_backend_config
from .gtsam_graph import (Edge, EdgeIntake, bridge_edge, bridge_factor, disconnected_message,
                          downweighted_edges, edge_factor, edge_noise, gauge_noise, node_key, prior_factor,
                          relative_value, to_pose3, to_sim3, value_scale, value_to_pose)

__all__ = ["BackendResult", "GtsamBackend", "refine_run"]

#: Rejected edges listed by name in the diagnostics (summary.json stays readable on long runs).
_MAX_LISTED = 50


@dataclass
class BackendResult:
    """What the back end hands back after the last frame.

    Attributes:
        frame_indices: source frame index of each node, in the order the steps were added.
        poses: N×4×4 refined ``T_world_cam``: each frame's latest estimate (the smoothed one for the
            last ``window`` frames, the estimate at marginalisation for the older ones).
        online_poses: N×4×4 the pose :meth:`GtsamBackend.add` returned when the frame arrived (what
            an online consumer saw).
        raw_poses: N×4×4 the front end's own ``T_world_cam``, untouched.
        scales: (N,) metres per front-end length unit of each frame (1 in the SE(3) graph).
        diagnostics: JSON-able counts, warnings and timings (see :meth:`GtsamBackend.finish`).
    """

    frame_indices: list[int]
    poses: np.ndarray
    online_poses: np.ndarray
    raw_poses: np.ndarray
    scales: np.ndarray
    diagnostics: dict


class GtsamBackend:
    """Online pose-graph refinement of any online front end's measurements.

    Args:
        config: None (defaults), a :class:`GtsamBackendConfig`, a mapping or a YAML preset path.
        **overrides: any field of :class:`GtsamBackendConfig` (e.g. ``kernel="huber"``).
    """

    name = "gtsam"

    @property
    def reads_extra_measurements(self) -> bool:
        """The keyframe-to-keyframe skips are edges of the graph unless the config turns them off."""
        return bool(self.config.use_skip_measurements)

    def __init__(self, config=None, **overrides):
        self.config: GtsamBackendConfig = load_backend_config(config, **overrides)
        self.reset()

    def reset(self) -> None:
        self._smoother = self._new_smoother()
        self._intake = EdgeIntake(self.config)
        self._estimate: list = []        # latest GTSAM value (Pose3 / Similarity3) per graph position
        self._online: list[np.ndarray] = []
        self._raw: list[np.ndarray] = []
        self._in_window: set[int] = set()
        self._edges: list[Edge] = []
        self._factors: Counter = Counter()
        self._disconnected: list[int] = []
        self._seconds: list[float] = []
        self._restarts = 0

    def _new_smoother(self) -> gtsam.IncrementalFixedLagSmoother:
        cfg = self.config
        params = gtsam.ISAM2Params()
        params.setRelinearizeThreshold(cfg.relinearize_threshold)
        params.relinearizeSkip = 1
        # Keys whose timestamp (graph position) is older than newest − lag are marginalised, so a
        # lag of window − 1 keeps exactly ``window`` frames.
        return gtsam.IncrementalFixedLagSmoother(float(cfg.window - 1), params)

    # --------------------------------------------------------------------------------------------
    def _value(self, T: np.ndarray):
        return to_sim3(T) if self.config.sim3 else to_pose3(T)

    def add(self, step: StepResult) -> np.ndarray:
        """Add one frame and its measurements; returns the frame's refined ``T_world_cam`` (4×4)."""
        t0 = time.perf_counter()
        cfg = self.config
        edges = self._intake.add_step(step)
        b = len(self._raw)
        raw = np.asarray(step.T_world_cam, dtype=np.float64)
        graph = gtsam.NonlinearFactorGraph()
        if b == 0:
            initial = self._value(raw)
            graph.add(prior_factor(node_key(0), initial, gauge_noise(cfg)))
        else:
            initial = self._estimate[b - 1].compose(relative_value(invert(self._raw[b - 1]) @ raw, cfg.sim3))
            reached = self._add_edges(graph, edges, b)
            if not reached:
                bridge = bridge_edge(b - 1, b, self._intake.frames[b - 1], step.index, self._raw[b - 1], raw, cfg)
                graph.add(bridge_factor(bridge, cfg, node_key(b - 1), node_key(b)))
                self._edges.append(bridge)
                self._factors["bridge"] += 1
                self._disconnected.append(step.index)
        values = gtsam.Values()
        values.insert(node_key(b), initial)
        self._raw.append(raw)
        self._estimate.append(initial)
        try:
            self._update(graph, values, b)
        except RuntimeError as err:
            if "Indeterminate" not in str(err):
                raise
            # The marginals carry the whole past's uncertainty (in the Sim(3) graph a scale random
            # walk too); after some hundred frames the window's system gets too ill-conditioned for
            # ISAM2's Cholesky. Re-anchor: a fresh smoother with the oldest window frame fixed at
            # its estimate, the window's factors re-added — "old poses are fixed" again.
            self._restart()
            self._update(graph, values, b)
        T = value_to_pose(self._estimate[b])
        self._online.append(T)
        self._seconds.append(time.perf_counter() - t0)
        return T

    def _update(self, graph: gtsam.NonlinearFactorGraph, values: gtsam.Values, b: int) -> None:
        self._smoother.update(graph, values, {node_key(b): float(b)})
        for _ in range(self.config.extra_iterations):
            self._smoother.update()
        self._read_window()

    def _restart(self) -> None:
        """Rebuild the smoother over the current window, its oldest frame fixed (see :meth:`add`)."""
        cfg = self.config
        window = sorted(self._in_window)
        inside = set(window)
        graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
        graph.add(prior_factor(node_key(window[0]), self._estimate[window[0]], gauge_noise(cfg)))
        for p in window:
            values.insert(node_key(p), self._estimate[p])
        for e in self._edges:
            if e.b not in inside:
                continue
            if e.a in inside:
                make = bridge_factor if e.kind == "bridge" else edge_factor
                graph.add(make(e, cfg, node_key(e.a), node_key(e.b)))
            else:
                fixed = self._estimate[e.a].compose(relative_value(e.T_i_j, cfg.sim3))
                graph.add(prior_factor(node_key(e.b), fixed, edge_noise(e, cfg)))
        self._smoother = self._new_smoother()
        self._smoother.update(graph, values, {node_key(p): float(p) for p in window})
        self._restarts += 1

    def _add_edges(self, graph: gtsam.NonlinearFactorGraph, edges: list[Edge], b: int) -> bool:
        """Add the factors of ``edges``; True when one of them reaches the new node ``b``."""
        cfg = self.config
        reached = False
        for e in edges:
            if e.a in self._in_window:
                graph.add(edge_factor(e, cfg, node_key(e.a), node_key(e.b)))
                self._factors["between"] += 1
            elif e.b in self._in_window or e.b == b:
                # The older frame was marginalised: fix it at its last estimate, which turns the
                # between factor into an equivalent prior on the newer frame.
                fixed = self._estimate[e.a].compose(relative_value(e.T_i_j, cfg.sim3))
                graph.add(prior_factor(node_key(e.b), fixed, edge_noise(e, cfg)))
                self._factors["prior from a frame outside the window"] += 1
            else:
                self._intake.dropped["both frames outside the window"] += 1
                continue
            self._edges.append(e)
            reached |= e.b == b
        return reached

    def _read_window(self) -> None:
        """Copy the smoother's estimate of the frames still in the window."""
        estimate = self._smoother.calculateEstimate()
        window = set()
        for key in estimate.keys():
            p = gtsam.Symbol(key).index()
            self._estimate[p] = estimate.atSimilarity3(key) if self.config.sim3 else estimate.atPose3(key)
            window.add(p)
        self._in_window = window

    # --------------------------------------------------------------------------------------------
    def finish(self) -> BackendResult:
        """Refined poses of every added frame, and diagnostics.

        ``diagnostics``: ``frames``, ``window``, ``kernel``, ``sim3``, ``factors`` (count by kind),
        ``dropped_measurements`` (count by reason), ``disconnected_frames`` (bridged frame indices),
        ``downweighted_edges`` (measurements the kernel gave weight < 0.1 at the final estimate:
        the rejected outliers; the first 50, and ``downweighted_edges_total``), ``warnings`` (one-line messages), ``ms_per_frame`` (mean, max),
        ``smoother_restarts`` (re-anchorings after an ill-conditioned update), ``scale_range``
        (Sim(3) graph only).
        """
        cfg = self.config
        if not self._raw:
            raise InputError("the back end got no frames", "run a front end that poses at least one frame")
        final = gtsam.Values()
        for p, v in enumerate(self._estimate):
            final.insert(node_key(p), v)
        scales = np.array([value_scale(v) for v in self._estimate])
        warnings = [disconnected_message(self._disconnected)] if self._disconnected else []
        rejected = downweighted_edges(self._edges, final, cfg)
        ms = 1e3 * np.asarray(self._seconds)
        diagnostics = {
            "backend": "gtsam",
            "solver": "isam2_fixed_lag",
            "frames": len(self._raw),
            "window": cfg.window,
            "kernel": cfg.kernel,
            "kernel_param": cfg.kernel_param,
            "sim3": cfg.sim3,
            "factors": dict(self._factors),
            "edges_by_kind": dict(Counter(e.kind for e in self._edges)),
            "dropped_measurements": dict(self._intake.dropped),
            "disconnected_frames": list(self._disconnected),
            "downweighted_edges": rejected[:_MAX_LISTED],
            "downweighted_edges_total": len(rejected),
            "warnings": warnings,
            "ms_per_frame": {"mean": float(ms.mean()), "max": float(ms.max())},
            "smoother_restarts": self._restarts,
        }
        if cfg.sim3:
            diagnostics["scale_range"] = [float(scales.min()), float(scales.max())]
        for w in warnings:
            print(f"gtsam back end: warning: {w}", file=sys.stderr)
        return BackendResult(list(self._intake.frames), np.stack([value_to_pose(v) for v in self._estimate]),
                             np.stack(self._online), np.stack(self._raw), scales, diagnostics)


def refine_run(run: RunResult, config=None, progress: bool = False) -> tuple[RunResult, BackendResult]:
    """Refine a finished online run; returns ``(RunResult named '<frontend>+gtsam', BackendResult)``.

    The refined run keeps every step's measurements and diagnostics, replaces ``T_world_cam`` and
    adds the back end's time to ``seconds``; ``notes["backend"]`` holds the diagnostics.
    """
    if not run.steps:
        raise InputError(f"{run.frontend} posed no frame, there is nothing to refine", "check the input")
    if not run.measurements:
        raise InputError(f"{run.frontend} reported no relative-pose measurements (an offline method?), so "
                         "there is no pose graph to refine",
                         "use the GTSAM back end after an online front end (orb, klt, learned, hybrid)")
    return replay_run(GtsamBackend(config), run, "gtsam", progress)


def replay_run(backend, run: RunResult, label: str, progress: bool = False) -> tuple[RunResult, BackendResult]:
    """Feed a finished run's steps to an online back end (``add`` per step, then ``finish``); the
    refined run is named ``'<frontend>+<label>'``, keeps every step's measurements and diagnostics,
    replaces ``T_world_cam``, adds the back end's time and puts its diagnostics in ``notes["backend"]``."""
    steps = run.steps
    if progress:
        from tqdm import tqdm
        steps = tqdm(steps, desc=label, unit="frame", file=sys.stderr)
    t0 = time.perf_counter()
    for step in steps:
        backend.add(step)
    result = backend.finish()
    seconds = time.perf_counter() - t0
    refined = [replace(s, T_world_cam=T) for s, T in zip(run.steps, result.poses)]
    notes = {**run.notes, "backend": result.diagnostics}
    return RunResult(f"{run.frontend}+{label}", refined, run.seconds + seconds, list(run.frame_indices), notes), result
