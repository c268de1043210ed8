"""Pose-graph pieces shared by the online smoother and the batch solve (GTSAM 4.3 python).

* **Nodes** are frames in the order they were added (graph position ``p``, key ``x<p>``); each holds
  ``T_world_cam`` as a ``Pose3`` — or, in the Sim(3) graph, a ``Similarity3`` ``S = (R, p, s)`` that
  maps camera points to the world as ``X_world = s·R·X_cam + p``: ``p`` is the camera position and
  ``s`` the metres per front-end length unit at that frame (monocular scale drift).
* **Edges** are the front end's :class:`~vo_core.frontend.RelativePoseMeasurement` ``T_i_j`` (camera j
  in camera i, :mod:`vo_core.pose`), consecutive or over skips, as ``BetweenFactorPose3`` (or
  ``BetweenFactorSimilarity3`` with relative scale 1 measured: the translation is in frame i's units).
  GTSAM's between error is ``Log(T_ij⁻¹ · X_i⁻¹ · X_j)`` in tangent order (rot, trans[, log-scale]),
  the order of the measurement sigmas.
* **Noise** is the front end's sigmas, floored, wrapped in a robust kernel (Cauchy by default:
  its influence vanishes for a gross outlier, Huber's stays constant and drags the graph).

:class:`EdgeIntake` turns each :class:`~vo_core.frontend.StepResult` into validated edges (the
book-keeping both solvers share, no GTSAM in it); :func:`optimize_batch` is the batch
Levenberg-Marquardt solve of the whole graph, the reference the online smoother is checked against.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from typing import Iterable

import gtsam
import numpy as np

from vo_core.errors import InputError
from vo_core.frontend import RelativePoseMeasurement, StepResult
from vo_core.pose import invert
from .config import GtsamBackendConfig

__all__ = [
    "Edge", "EdgeIntake", "node_key", "to_pose3", "to_sim3", "value_to_pose", "value_scale",
    "relative_value", "edge_noise", "robust_kernel", "edge_factor", "prior_factor", "gauge_noise",
    "bridge_edge", "bridge_factor",
    "BatchResult", "optimize_batch", "disconnected_message", "downweighted_edges",
]


def node_key(position: int) -> int:
    """GTSAM key of the node at graph position ``position`` (``x0, x1, ...``)."""
    return gtsam.symbol("x", position)


# ------------------------------------------------------------------------------------------------
# Conversions between monovo's 4×4 T_world_cam and GTSAM values
# ------------------------------------------------------------------------------------------------
def to_pose3(T: np.ndarray) -> gtsam.Pose3:
    return gtsam.Pose3(np.asarray(T, dtype=np.float64))


def to_sim3(T: np.ndarray, scale: float = 1.0) -> gtsam.Similarity3:
    """``Similarity3`` with rotation and *position* of ``T`` and the given scale.

    GTSAM stores ``(R, t, s)`` acting as ``s·(R·X + t)``, so its ``t`` is the position over ``s``.
    """
    T = np.asarray(T, dtype=np.float64)
    return gtsam.Similarity3(gtsam.Rot3(T[:3, :3]), T[:3, 3] / scale, float(scale))


def value_to_pose(value) -> np.ndarray:
    """4×4 ``T_world_cam`` (rotation and camera position) of a ``Pose3`` or ``Similarity3``."""
    if isinstance(value, gtsam.Similarity3):
        T = np.eye(4)
        T[:3, :3] = value.rotation().matrix()
        T[:3, 3] = value.scale() * np.asarray(value.translation())
        return T
    return np.asarray(value.matrix(), dtype=np.float64)


def value_scale(value) -> float:
    return float(value.scale()) if isinstance(value, gtsam.Similarity3) else 1.0


def relative_value(T_i_j: np.ndarray, sim3: bool):
    """The measurement as a GTSAM value (relative scale 1 in the Sim(3) graph)."""
    return to_sim3(T_i_j, 1.0) if sim3 else to_pose3(T_i_j)


# ------------------------------------------------------------------------------------------------
# Edges: validated measurements in graph order
# ------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Edge:
    """A usable measurement between graph positions ``a < b`` (frames ``i``, ``j``)."""

    a: int
    b: int
    i: int
    j: int
    T_i_j: np.ndarray
    #: (6,) floored sigmas, rot [rad] then trans [m or front-end units].
    sigmas: np.ndarray
    scale_known: bool
    #: Kind for diagnostics: "odometry" (from the frame's most recent reference), "skip" or
    #: "bridge" (a weak link from the front end's own poses to a frame nothing measured).
    kind: str

    @property
    def gap(self) -> int:
        return self.b - self.a


@dataclass
class EdgeIntake:
    """Book-keeping of the graph's frames and their measurements, shared by both solvers.

    :meth:`add_step` registers the step's frame as the next node and returns the step's usable
    edges; every dropped measurement is counted by reason in :attr:`dropped`.
    """

    config: GtsamBackendConfig
    frames: list[int] = field(default_factory=list)
    position: dict[int, int] = field(default_factory=dict)
    dropped: Counter = field(default_factory=Counter)

    def add_step(self, step: StepResult) -> list[Edge]:
        if step.index in self.position:
            raise InputError(f"frame {step.index} was given to the back end twice",
                             "give each frame's StepResult once, in time order")
        raw = np.asarray(step.T_world_cam, dtype=np.float64)
        if raw.shape != (4, 4) or not np.all(np.isfinite(raw)):
            raise InputError(f"frame {step.index}: the front end's pose is not a finite 4×4 matrix",
                             "fix the front end (it must report T_world_cam for every frame it steps)")
        self.position[step.index] = len(self.frames)
        self.frames.append(step.index)
        edges = [e for e in (self._edge(m) for m in step.measurements) if e is not None]
        return self._select(edges, step.index)

    def _edge(self, m: RelativePoseMeasurement) -> Edge | None:
        T = np.asarray(m.T_i_j, dtype=np.float64)
        sig = np.asarray(m.sigmas, dtype=np.float64).reshape(-1)
        if T.shape != (4, 4) or sig.shape != (6,):
            self.dropped["malformed (T_i_j not 4×4 or sigmas not 6)"] += 1
            return None
        if not (np.all(np.isfinite(T)) and np.all(np.isfinite(sig)) and np.all(sig > 0)):
            self.dropped["non-finite pose or non-positive sigma"] += 1
            return None
        if m.i == m.j:
            self.dropped["frame measured against itself"] += 1
            return None
        if m.i not in self.position or m.j not in self.position:
            self.dropped["refers to a frame not (yet) in the graph"] += 1
            return None
        a, b, i, j = self.position[m.i], self.position[m.j], m.i, m.j
        if a > b:  # keep edges pointing forward in graph order; T_j_i = T_i_j⁻¹
            a, b, i, j, T = b, a, j, i, invert(T)
        cfg = self.config
        if cfg.max_gap and b - a > cfg.max_gap:
            self.dropped[f"spans more than max_gap={cfg.max_gap} frames"] += 1
            return None
        floor = np.array([cfg.sigma_floor_rot] * 3 + [cfg.sigma_floor_trans] * 3)
        return Edge(a, b, i, j, T, np.maximum(sig, floor), bool(m.scale_known), "skip")

    def _select(self, edges: list[Edge], newest: int) -> list[Edge]:
        """Mark the odometry edge (newest frame from its most recent reference); drop skips if off."""
        b_new = self.position[newest]
        to_new = [e for e in edges if e.b == b_new]
        odom = max(to_new, key=lambda e: e.a, default=None)
        out = []
        for e in edges:
            if e is odom:
                out.append(Edge(e.a, e.b, e.i, e.j, e.T_i_j, e.sigmas, e.scale_known, "odometry"))
            elif self.config.use_skip_measurements:
                out.append(e)
            else:
                self.dropped["skip measurement (use_skip_measurements is off)"] += 1
        return out


# ------------------------------------------------------------------------------------------------
# Noise models and factors
# ------------------------------------------------------------------------------------------------
def robust_kernel(config: GtsamBackendConfig):
    """The configured m-estimator (None for plain least squares)."""
    k = config.kernel_param
    if config.kernel == "cauchy":
        return gtsam.noiseModel.mEstimator.Cauchy.Create(k)
    if config.kernel == "huber":
        return gtsam.noiseModel.mEstimator.Huber.Create(k)
    return None


def edge_noise(edge: Edge, config: GtsamBackendConfig, robust: bool = True):
    """Diagonal noise from the edge's sigmas (+ log-scale sigma in the Sim(3) graph), robust-wrapped."""
    sigmas = edge.sigmas
    if config.sim3:
        s_scale = (config.sim3_known_scale_sigma if edge.scale_known
                   else config.sim3_scale_sigma * np.sqrt(edge.gap))
        sigmas = np.append(sigmas, s_scale)
    base = gtsam.noiseModel.Diagonal.Sigmas(sigmas)
    kernel = robust_kernel(config) if robust else None
    return base if kernel is None else gtsam.noiseModel.Robust.Create(kernel, base)


def edge_factor(edge: Edge, config: GtsamBackendConfig, key_a: int, key_b: int):
    """``BetweenFactorPose3`` / ``BetweenFactorSimilarity3`` of one edge."""
    noise = edge_noise(edge, config)
    if config.sim3:
        return gtsam.BetweenFactorSimilarity3(key_a, key_b, relative_value(edge.T_i_j, True), noise)
    return gtsam.BetweenFactorPose3(key_a, key_b, relative_value(edge.T_i_j, False), noise)


def prior_factor(key: int, value, noise):
    """``PriorFactorPose3`` / ``PriorFactorSimilarity3`` on one node."""
    if isinstance(value, gtsam.Similarity3):
        return gtsam.PriorFactorSimilarity3(key, value, noise)
    return gtsam.PriorFactorPose3(key, value, noise)


def gauge_noise(config: GtsamBackendConfig):
    """Tight prior that fixes the first pose (and, in the Sim(3) graph, its scale)."""
    return gtsam.noiseModel.Isotropic.Sigma(7 if config.sim3 else 6, config.prior_sigma)


def bridge_edge(a: int, b: int, i: int, j: int, raw_i: np.ndarray, raw_j: np.ndarray,
                config: GtsamBackendConfig) -> Edge:
    """Weak edge from the front end's own poses, for a frame no measurement reaches."""
    sig = np.array([config.bridge_sigma_rot] * 3 + [config.bridge_sigma_trans] * 3)
    return Edge(a, b, i, j, invert(raw_i) @ raw_j, sig, False, "bridge")


def bridge_factor(edge: Edge, config: GtsamBackendConfig, key_a: int, key_b: int):
    """Not robust-wrapped: it is the only link to the frame, there is nothing to reject it for."""
    noise = edge_noise(edge, config, robust=False)
    value = relative_value(edge.T_i_j, config.sim3)
    cls = gtsam.BetweenFactorSimilarity3 if config.sim3 else gtsam.BetweenFactorPose3
    return cls(key_a, key_b, value, noise)


def disconnected_message(frames: list[int],
                         consequence: str = "they follow the front end's own (tracking-lost) poses") -> str:
    """One line naming the frames no measurement reaches (shared by the warning and the error)."""
    shown = ", ".join(str(f) for f in frames[:10]) + (", ..." if len(frames) > 10 else "")
    return (f"{len(frames)} frame(s) not reached by any relative-pose measurement ({shown}); "
            f"the pose graph cannot place them, so {consequence}")


def downweighted_edges(edges: Iterable[Edge], values: gtsam.Values, config: GtsamBackendConfig,
                       min_weight: float = 0.1) -> list[dict]:
    """Edges the robust kernel all but ignored at ``values`` (weight < ``min_weight``)."""
    kernel = robust_kernel(config)
    if kernel is None:
        return []
    out = []
    for e in edges:
        if e.kind == "bridge":
            continue
        noise = edge_noise(e, config, robust=False)
        factor = edge_factor(e, config, node_key(e.a), node_key(e.b))
        whitened = noise.whiten(factor.unwhitenedError(values))
        norm = float(np.linalg.norm(whitened))
        w = float(kernel.weight(norm))
        if w < min_weight:
            out.append({"i": e.i, "j": e.j, "kind": e.kind, "whitened_error": norm, "weight": w})
    return out


# ------------------------------------------------------------------------------------------------
# Batch solve
# ------------------------------------------------------------------------------------------------
@dataclass
class BatchResult:
    """Batch Levenberg-Marquardt solution of the whole graph.

    ``poses``: N×4×4 ``T_world_cam`` in the order of the steps; ``scales``: (N,) metres per
    front-end unit (all 1 in the SE(3) graph); ``diagnostics``: counts, warnings, solver summary.
    """

    frame_indices: list[int]
    poses: np.ndarray
    scales: np.ndarray
    diagnostics: dict


def _components(n: int, edges: list[Edge]) -> np.ndarray:
    """Connected-component label of each of ``n`` nodes (union-find)."""
    parent = list(range(n))

    def find(x):
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    for e in edges:
        parent[find(e.a)] = find(e.b)
    return np.array([find(x) for x in range(n)])


def optimize_batch(steps: list[StepResult], config: GtsamBackendConfig, on_disconnected: str = "error",
                   max_iterations: int = 100) -> BatchResult:
    """Solve the graph of all ``steps`` at once (LM from the front end's own poses).

    ``on_disconnected``: "error" raises :class:`InputError` when a frame is not connected to the
    first one by any measurement; "bridge" links it with a weak edge from the front end's poses
    (as the online smoother does) and reports it in ``diagnostics["warnings"]``.
    """
    if on_disconnected not in ("error", "bridge"):
        raise ValueError(f"on_disconnected must be 'error' or 'bridge', got {on_disconnected!r}")
    if not steps:
        raise InputError("the back end got no frames", "run a front end that poses at least one frame")
    intake = EdgeIntake(config)
    edges = [e for s in steps for e in intake.add_step(s)]
    raw = np.stack([np.asarray(s.T_world_cam, dtype=np.float64) for s in steps])
    n = len(steps)
    labels = _components(n, edges)
    lonely = [p for p in range(n) if labels[p] != labels[0]]
    warnings = []
    if lonely:
        frames = [steps[p].index for p in lonely]
        if on_disconnected == "error":
            raise InputError(disconnected_message(frames, "the graph cannot be solved"),
                             "bridge them (on_disconnected='bridge') or use the raw front-end trajectory")
        warnings.append(disconnected_message(frames))
        for p in lonely:  # link each one to its predecessor; p > 0 since node 0 is in its own component
            edges.append(bridge_edge(p - 1, p, steps[p - 1].index, steps[p].index, raw[p - 1], raw[p], config))

    graph = gtsam.NonlinearFactorGraph()
    initial = gtsam.Values()
    for p in range(n):
        initial.insert(node_key(p), to_sim3(raw[p]) if config.sim3 else to_pose3(raw[p]))
    graph.add(prior_factor(node_key(0), initial.atSimilarity3(node_key(0)) if config.sim3
                           else initial.atPose3(node_key(0)), gauge_noise(config)))
    for e in edges:
        make = bridge_factor if e.kind == "bridge" else edge_factor
        graph.add(make(e, config, node_key(e.a), node_key(e.b)))
    params = gtsam.LevenbergMarquardtParams()
    params.setMaxIterations(max_iterations)
    params.setRelativeErrorTol(1e-10)
    params.setAbsoluteErrorTol(1e-12)
    optimizer = gtsam.LevenbergMarquardtOptimizer(graph, initial, params)
    result = optimizer.optimize()
    values = [result.atSimilarity3(node_key(p)) if config.sim3 else result.atPose3(node_key(p)) for p in range(n)]
    diagnostics = {
        "solver": "levenberg_marquardt",
        "iterations": int(optimizer.iterations()),
        "error_initial": float(graph.error(initial)),
        "error_final": float(graph.error(result)),
        "edges": dict(Counter(e.kind for e in edges)),
        "dropped_measurements": dict(intake.dropped),
        "disconnected_frames": [steps[p].index for p in lonely],
        "downweighted_edges": downweighted_edges(edges, result, config),
        "warnings": warnings,
    }
    return BatchResult([s.index for s in steps], np.stack([value_to_pose(v) for v in values]),
                       np.array([value_scale(v) for v in values]), diagnostics)
