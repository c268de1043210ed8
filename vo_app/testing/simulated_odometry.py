"""Simulated front-end output over a known trajectory: the back end's tests and benchmark input.

:func:`winding_trajectory` makes a smooth ``T_world_cam`` drive (about 1 m a frame, turns left and
right, slight pitch and lateral sway); :func:`simulate_steps` measures it like a front end would —
``T_i_j`` of every frame from its ``skips`` predecessors with Gaussian noise in the tangent space
(rot, trans order of :class:`~vo_core.frontend.RelativePoseMeasurement`), optional monocular scale
drift and injected gross outliers — and chains the consecutive measurements into the raw pose the
front end would report.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vo_core.frontend import RelativePoseMeasurement, StepResult
from vo_core.pose import invert, make_pose, so3_exp

__all__ = ["winding_trajectory", "Outlier", "simulate_steps"]


def winding_trajectory(num_frames: int = 150, step_m: float = 1.0, turn_rad: float = 0.06,
                       turn_period: int = 60, pitch_rad: float = 0.003) -> np.ndarray:
    """N×4×4 ``T_world_cam``, first the identity; camera z forward, y down (yaw is about y); each
    step also pitches by up to ``pitch_rad`` (0: the drive stays on one plane)."""
    poses = [np.eye(4)]
    for k in range(1, num_frames):
        yaw = turn_rad * np.sin(2 * np.pi * k / turn_period)
        pitch = pitch_rad * np.cos(k / 7.0)
        poses.append(poses[-1] @ make_pose(so3_exp([pitch, yaw, 0.0]), [0.02 * np.sin(k / 5.0), 0.0, step_m]))
    return np.stack(poses)


@dataclass(frozen=True)
class Outlier:
    """A gross error on measurement ``(i, j)``: ``T_i_j ← T_i_j @ offset`` reported with ``sigmas``."""

    i: int
    j: int
    offset: np.ndarray
    sigmas: np.ndarray | None = None


def _perturb(T: np.ndarray, sigmas: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    d = rng.normal(0.0, sigmas)
    return T @ make_pose(so3_exp(d[:3]), d[3:])


def simulate_steps(gt: np.ndarray, sigmas, skips=(1, 2, 3), seed: int = 0, outliers=(),
                   scale_drift_per_frame: float = 0.0) -> list[StepResult]:
    """Front-end steps measuring ``gt`` (N×4×4 ``T_world_cam``).

    Frame k reports ``T_{k−s}_k`` for each s in ``skips`` (the first, normally 1, is its odometry
    measurement), each perturbed by ``sigmas`` (6,) and reported with them. With
    ``scale_drift_per_frame`` = d, translations measured from frame i are in units of
    ``exp(−d·i)`` metres — the front end's scale has drifted since frame 0, as a monocular one does.
    The step's ``T_world_cam`` chains the first-skip measurements (the raw trajectory).
    """
    rng = np.random.default_rng(seed)
    sigmas = np.asarray(sigmas, dtype=np.float64)
    bad = {(o.i, o.j): o for o in outliers}
    steps, raw = [], np.eye(4)
    for k in range(len(gt)):
        measurements = []
        for s in skips:
            i = k - s
            if i < 0:
                continue
            T = _perturb(invert(gt[i]) @ gt[k], sigmas, rng)
            unit = np.exp(-scale_drift_per_frame * i)
            T[:3, 3] *= unit
            sig = sigmas * np.array([1, 1, 1, unit, unit, unit])
            if (i, k) in bad:
                T = T @ np.asarray(bad[(i, k)].offset, dtype=np.float64)
                if bad[(i, k)].sigmas is not None:
                    sig = np.asarray(bad[(i, k)].sigmas, dtype=np.float64)
            measurements.append(RelativePoseMeasurement(i, k, T, sig))
        if k > 0 and measurements and measurements[0].i == k - 1:
            raw = raw @ measurements[0].T_i_j
        steps.append(StepResult(k, float(k), raw.copy(), measurements))
    return steps
