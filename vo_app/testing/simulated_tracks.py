"""Simulated feature tracks over a known trajectory: the bundle-adjustment back end's test input.

:func:`simulate_track_steps` scatters scene points beside a ``T_world_cam`` drive (facades and road
on both sides, like a street), projects them into every frame with exact geometry, cuts each
point's visibility into tracks of at most ``track_length`` frames (a re-detected corner gets a new
id, as KLT's do), adds Gaussian pixel noise and, optionally, outlier tracks that slide onto a wrong
corner (a constant jump of ``outlier_jump_px`` from some frame on). The relative poses and raw chain
come from :func:`~vo_app.testing.simulated_odometry.simulate_steps`; every frame is a keyframe
carrying its :class:`~vo_core.frontend.TrackObservations` (the exact depths too, when asked).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from vo_core.frontend import StepResult, TrackObservations
from vo_app.backend.landmarks import project
from .simulated_odometry import simulate_steps

__all__ = ["street_points", "simulate_track_steps", "SIM_K", "ROAD_HEIGHT_M"]

#: A KITTI-like camera (1241×376 px, focal 718 px).
SIM_K = np.array([[718.0, 0.0, 620.0], [0.0, 718.0, 188.0], [0.0, 0.0, 1.0]])
SIM_SIZE = (1241, 376)
#: The camera's height above the street's road (m).
ROAD_HEIGHT_M = 1.6


def street_points(gt: np.ndarray, per_frame: int = 30, seed: int = 0) -> np.ndarray:
    """M×3 world points beside the drive ``gt`` (N×4×4): facades 4-15 m either side, up to 6 m up,
    and the road 1.6 m below the camera (y down), 5-40 m ahead of each frame."""
    rng = np.random.default_rng(seed)
    pts = []
    for T in gt:
        side = rng.choice([-1.0, 1.0], per_frame)
        x = side * rng.uniform(4.0, 15.0, per_frame)
        y = rng.uniform(-6.0, ROAD_HEIGHT_M, per_frame)
        road = rng.random(per_frame) < 0.3
        x[road] = rng.uniform(-6.0, 6.0, road.sum())
        y[road] = ROAD_HEIGHT_M
        z = rng.uniform(5.0, 40.0, per_frame)
        local = np.column_stack([x, y, z])
        pts.append(local @ T[:3, :3].T + T[:3, 3])
    return np.concatenate(pts)


def simulate_track_steps(gt: np.ndarray, sigmas, *, pixel_noise_px: float = 0.5, track_length: int = 10,
                         outlier_fraction: float = 0.0, outlier_jump_px: float = 25.0, with_depths: bool = False,
                         scale_drift_per_frame: float = 0.0, seed: int = 0, points_per_frame: int = 30,
                         max_range_m: float = 60.0) -> list[StepResult]:
    """Front-end steps over ``gt`` (N×4×4 ``T_world_cam``) with odometry (``sigmas`` (6,), consecutive
    measurements only) and keyframe observations of simulated tracks (see the module docstring)."""
    rng = np.random.default_rng(seed + 1)
    steps = simulate_steps(gt, sigmas, skips=(1,), seed=seed, scale_drift_per_frame=scale_drift_per_frame)
    X = street_points(gt, points_per_frame, seed)
    n, m = len(gt), len(X)
    w, h = SIM_SIZE
    uv = np.zeros((n, m, 2))
    visible = np.zeros((n, m), bool)
    depth = np.zeros((n, m))
    for k, T in enumerate(gt):
        p, z = project(np.repeat(T[None], m, axis=0), X, SIM_K)
        uv[k], depth[k] = p, z
        visible[k] = (z > 1.0) & (z < max_range_m) & (p[:, 0] >= 0) & (p[:, 0] < w) & (p[:, 1] >= 0) & (p[:, 1] < h)
    # Track ids: a point's consecutive visible frames, cut every track_length frames.
    ids = np.full((n, m), -1, np.int64)
    next_id = 0
    for j in range(m):
        run = 0
        for k in range(n):
            if not visible[k, j]:
                run = 0
                continue
            if run % track_length == 0:
                next_id += 1
            ids[k, j] = next_id
            run += 1
    # Outlier tracks: from a random frame of the track on, the tracker sits on another corner.
    jumps: dict[int, tuple[int, np.ndarray]] = {}
    if outlier_fraction > 0:
        all_ids = np.unique(ids[ids >= 0])
        for tid in rng.choice(all_ids, int(outlier_fraction * len(all_ids)), replace=False):
            frames = np.flatnonzero((ids == tid).any(axis=1))
            angle = rng.uniform(0, 2 * np.pi)
            jumps[int(tid)] = (int(rng.choice(frames)), outlier_jump_px * np.array([np.cos(angle), np.sin(angle)]))
    out = []
    for k, step in enumerate(steps):
        cols = np.flatnonzero(ids[k] >= 0)
        tids = ids[k, cols]
        pix = uv[k, cols] + rng.normal(0.0, pixel_noise_px, (len(cols), 2))
        for r, tid in enumerate(tids.tolist()):
            if tid in jumps and k >= jumps[tid][0]:
                pix[r] += jumps[tid][1]
        d = depth[k, cols] * np.exp(-scale_drift_per_frame * k) if with_depths else None
        out.append(replace(step, keyframe=True, observations=TrackObservations(tids, pix, SIM_K, d)))
    return out
