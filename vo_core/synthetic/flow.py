"""Exact optical flow and occlusion between two rendered views.

The flow of pixel p of view t is where its surface point lands in view n (t±1) minus p: the point
is back-projected with its depth, moved with its object (static scene: identity; a moving car: its
rigid motion from t to n), and projected into view n. It is *occluded* in n when it falls behind
the camera or outside the image, or when view n sees something nearer at that spot: the depth test
compares the point's inverse depth with view n's inverse depth bilinearly interpolated at the
landing position (inverse depth is affine across a plane, so the test is exact on planar surfaces
and flags a band of at most about one pixel on the far side of silhouettes).
"""

from __future__ import annotations

import numpy as np

from .raycast import NEAR, Geometry, View

__all__ = ["flow_and_occlusion"]


def flow_and_occlusion(geometry: Geometry, view: View, rays: np.ndarray, other: Geometry,
                       other_view: View, motions: dict[int, np.ndarray],
                       tolerance: float) -> tuple[np.ndarray, np.ndarray]:
    """Flow H×W×2 float32 (u, v) = (x, y) px from ``view`` to ``other_view`` and occlusion H×W bool.

    ``rays`` 3×H×W are ``view``'s scene-frame pixel rays (camera-z component 1, see
    :mod:`.raycast`); ``motions`` maps moving box ids to their 4×4 scene-frame motion between the
    two frames. A point is hidden when view n's surface at its landing spot is nearer by more
    than the relative ``tolerance``. Points that land behind the other camera get flow 0 (and are
    occluded).
    """
    H, W = geometry.depth.shape
    depth = geometry.depth
    X = [view.C[k] + depth * rays[k] for k in range(3)]  # scene frame
    for box_id, M in motions.items():
        sel = geometry.box == box_id
        if sel.any():
            P = np.stack([X[0][sel], X[1][sel], X[2][sel]])
            P = M[:3, :3] @ P + M[:3, 3:4]
            for k in range(3):
                X[k][sel] = P[k]
    # Into the other camera, then through its K (upper triangular, as every monovo camera's).
    R, C, K = other_view.R, other_view.C, other_view.K
    rel = [X[k] - C[k] for k in range(3)]
    Xn = [R[0, k] * rel[0] + R[1, k] * rel[1] + R[2, k] * rel[2] for k in range(3)]
    z = Xn[2]
    in_front = z > NEAR
    inv_z = np.where(in_front, 1.0 / np.where(in_front, z, 1.0), 0.0)
    qx = (K[0, 0] * Xn[0] + K[0, 1] * Xn[1]) * inv_z + K[0, 2]
    qy = K[1, 1] * Xn[1] * inv_z + K[1, 2]
    u = np.arange(W, dtype=np.float64)[None, :]
    v = np.arange(H, dtype=np.float64)[:, None]
    flow = np.empty((H, W, 2), np.float32)
    flow[..., 0] = np.where(in_front, qx - u, 0.0)
    flow[..., 1] = np.where(in_front, qy - v, 0.0)

    Hn, Wn = other.depth.shape
    inside = in_front & (qx >= 0.0) & (qx <= Wn - 1) & (qy >= 0.0) & (qy <= Hn - 1)
    # float32 inverse depth: ample for a 1 % test, half the memory traffic of the gathers.
    inv_depth = (1.0 / other.depth).astype(np.float32)
    nearer = _bilinear(inv_depth, np.where(inside, qx, 0.0), np.where(inside, qy, 0.0))
    hidden = nearer > (1.0 + tolerance) * inv_z
    return flow, ~inside | hidden


def _bilinear(img: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Bilinear samples of ``img`` (H×W) at in-range coordinates ``x``, ``y`` (pixel centres)."""
    H, W = img.shape
    x0 = np.minimum(x.astype(np.int32), W - 2)  # x >= 0, so truncation is floor
    y0 = np.minimum(y.astype(np.int32), H - 2)
    fx, fy = (x - x0).astype(img.dtype), (y - y0).astype(img.dtype)
    flat = img.ravel()
    i00 = y0 * W + x0
    top = flat.take(i00)
    top = top + (flat.take(i00 + 1) - top) * fx
    bottom = flat.take(i00 + W)
    bottom = bottom + (flat.take(i00 + W + 1) - bottom) * fx
    return top + (bottom - top) * fy
