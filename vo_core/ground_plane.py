"""The road plane under a camera: the scale a monocular reconstruction cannot lose on a road.

A camera on a car sees the road at a fixed height, so the height of the road plane in a
reconstruction's units is that reconstruction's scale (Song & Chandraker, CVPR 2014, for monocular
KITTI). Camera frame as everywhere (:mod:`vo_core.pose`): x right, y down, z forward.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["GroundPlane", "fit_ground_plane", "road_region"]


@dataclass
class GroundPlane:
    """A plane ``n·X = height`` fitted to points below the camera (:func:`fit_ground_plane`)."""

    #: unit normal (camera frame), pointing from the camera down to the ground
    normal: np.ndarray
    #: distance of the camera centre from the plane (units of the points)
    height: float
    n_inliers: int


def fit_ground_plane(X: np.ndarray, *, down: np.ndarray = np.array([0.0, 1.0, 0.0]), max_tilt_deg: float = 20.0,
                     threshold_rel: float = 0.05, iterations: int = 100, min_inliers: int = 10,
                     seed: int = 0) -> GroundPlane | None:
    """RANSAC plane through N×3 camera points whose normal is within ``max_tilt_deg`` of ``down``.

    A camera on a car sees the road at a fixed height, so the height of the road plane in the units
    of a reconstruction is that reconstruction's scale (Song & Chandraker, CVPR 2014 use it for
    monocular KITTI). Inliers lie within ``threshold_rel × height`` of the plane; the plane is refit
    to them by least squares. None when fewer than ``min_inliers`` support any admissible plane.
    """
    X = np.asarray(X, dtype=np.float64).reshape(-1, 3)
    X = X[np.all(np.isfinite(X), axis=1)]
    if len(X) < max(3, min_inliers):
        return None
    rng = np.random.default_rng(seed)
    cos_max = np.cos(np.radians(max_tilt_deg))
    # The hypotheses are drawn one by one (the same random stream as ever, so the same planes), then
    # scored all at once: the per-hypothesis Python loop cost ~10 ms per hybrid keyframe.
    a, b, c = (X[i] for i in np.array([rng.choice(len(X), 3, replace=False) for _ in range(iterations)]).T)
    normals = np.cross(b - a, c - a)
    norms = np.linalg.norm(normals, axis=1)
    valid = norms >= 1e-12
    normals = normals / np.where(valid, norms, 1.0)[:, None]
    normals *= np.where(normals @ down < 0, -1.0, 1.0)[:, None]
    heights = np.einsum("ij,ij->i", normals, a)
    valid &= (normals @ down >= cos_max) & (heights > 0)
    if not valid.any():
        return None
    counts = np.where(valid, (np.abs(X @ normals.T - heights) < threshold_rel * heights).sum(axis=0), -1)
    k = int(np.argmax(counts))  # the first best, as the sequential search kept it
    best, best_count = (normals[k], float(heights[k])), int(counts[k])
    if best_count < min_inliers:
        return None
    n, h = best
    inl = np.abs(X @ n - h) < threshold_rel * h
    centre = X[inl].mean(axis=0)
    # Reduced SVD: the full one builds an N×N U, which was 98 % of this function's time (90 ms at
    # 300 points on a loaded 2-core machine, 2 ms reduced; the plane is the same).
    _, _, vt = np.linalg.svd(X[inl] - centre, full_matrices=False)
    n = vt[-1] if vt[-1] @ down >= 0 else -vt[-1]
    h = float(n @ centre)
    if h <= 0 or n @ down < cos_max:
        return None
    return GroundPlane(n, h, int(inl.sum()))


def road_region(uv: np.ndarray, cx: float, width: float, height: float, top: float, half_width: float) -> np.ndarray:
    """(N,) bool: which pixels ``uv`` (N×2) lie where a car's camera sees the road ahead: rows below
    ``top`` × ``height``, within ``half_width`` × ``width`` of the principal point's column ``cx``."""
    uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
    return (uv[:, 1] >= top * height) & (np.abs(uv[:, 0] - cx) <= half_width * width)
