"""Sparse correspondences from dense optical flow (DF-VO's selection; pure numpy, no state).

Dense flow gives a match for every pixel but most are not worth a RANSAC sample: occluded pixels,
textureless sky, the image border. Following DF-VO (Zhan et al. 2020), a pixel is kept when its forward
flow and the backward flow at its target agree (forward-backward consistency, the error doubling as
the confidence score), and the kept pixels are spread over the image by taking the best N of each cell
of a grid, so that the essential matrix sees the whole field of view and not one textured building.
"""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np

from baselines.two_view import derotated_parallax  # re-exported: it moved to the geometry floor

__all__ = ["forward_backward_error", "bucketed_best", "flow_correspondences", "derotated_parallax"]


def forward_backward_error(flow_ab: np.ndarray, flow_ba: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``|F_ab(p) + F_ba(p + F_ab(p))|`` for every pixel p of image a.

    Args:
        flow_ab: H×W×2 flow (u, v) px from image a to image b.
        flow_ba: H×W×2 flow from image b to image a (same size).

    Returns:
        ``(error H×W px, inside H×W bool)``; ``inside`` is False where ``p + F_ab(p)`` leaves image b
        (those pixels have no match; their error is +inf).
    """
    H, W = flow_ab.shape[:2]
    u, v = np.meshgrid(np.arange(W, dtype=np.float32), np.arange(H, dtype=np.float32))
    map_u = u + flow_ab[..., 0].astype(np.float32)
    map_v = v + flow_ab[..., 1].astype(np.float32)
    # Bilinear lookup of the backward flow at the (sub-pixel) targets.
    back = cv2.remap(np.ascontiguousarray(flow_ba, dtype=np.float32), map_u, map_v, cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_CONSTANT, borderValue=(0.0, 0.0))
    inside = (map_u >= 0) & (map_u <= W - 1) & (map_v >= 0) & (map_v <= H - 1)
    err = np.linalg.norm(flow_ab + back, axis=-1)
    return np.where(inside, err, np.inf), inside


def bucketed_best(score: np.ndarray, valid: np.ndarray, rows: int, cols: int, per_cell: int,
                  border: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Pixels with the lowest ``score`` in each cell of a ``rows×cols`` grid, at most ``per_cell`` each.

    Args:
        score: H×W, lower is better (e.g. the forward-backward error).
        valid: H×W bool, candidates.
        border: pixels this close to the image edge are never chosen.

    Returns:
        ``(ys, xs)`` integer pixel coordinates of the chosen pixels, grouped by cell (row-major
        cells; pixel ``(y, x)`` is in cell ``(y·rows // H, x·cols // W)``).
    """
    H, W = score.shape
    cells = _cell_pixels(H, W, rows, cols, border)                 # n_cells × max cell size, -1 padded
    flat = np.append(np.where(valid, score, np.inf).ravel(), np.inf)  # index -1 reads the inf pad
    s = flat[cells]
    k = min(per_cell, s.shape[1])
    if k == 0:
        return np.zeros(0, np.intp), np.zeros(0, np.intp)
    # One vectorised partial sort of all cells at once: ~10× faster at 416×128 than sorting every
    # pixel by (cell, score).
    best = np.argpartition(s, k - 1, axis=1)[:, :k] if k < s.shape[1] else np.broadcast_to(
        np.arange(s.shape[1]), s.shape)
    rows_idx = np.arange(len(cells))[:, None]
    chosen = cells[rows_idx, best][np.isfinite(s[rows_idx, best])]
    return chosen // W, chosen % W


@lru_cache(maxsize=16)
def _cell_pixels(H: int, W: int, rows: int, cols: int, border: int) -> np.ndarray:
    """Flat pixel indices of every grid cell (inside the border), one row per cell, -1 padded."""
    ys, xs = np.arange(H), np.arange(W)
    ys_in = (ys >= border) & (ys < H - border)
    xs_in = (xs >= border) & (xs < W - border)
    cells = [(ys[ys_in & (ys * rows // H == r)][:, None] * W + xs[xs_in & (xs * cols // W == c)][None, :]).ravel()
             for r in range(rows) for c in range(cols)]
    out = np.full((len(cells), max(len(c) for c in cells)), -1, dtype=np.intp)
    for i, c in enumerate(cells):
        out[i, :len(c)] = c
    out.setflags(write=False)
    return out


def flow_correspondences(flow_ab: np.ndarray, flow_ba: np.ndarray, *, max_fb_error_px: float,
                         rows: int, cols: int, num_points: int, border: int = 0
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Forward-backward-consistent, bucketed correspondences a ↔ b.

    Returns:
        ``(pts_a N×2, pts_b N×2, fb_error (N,))``: pixel centres of image a, their flow targets in
        image b (sub-pixel), and the forward-backward error of each, with
        ``N ≤ num_points`` (``ceil(num_points / (rows·cols))`` per cell).
    """
    err, inside = forward_backward_error(flow_ab, flow_ba)
    valid = inside & (err <= max_fb_error_px)
    per_cell = -(-num_points // (rows * cols))
    ys, xs = bucketed_best(err, valid, rows, cols, per_cell, border)
    pts_a = np.stack([xs, ys], axis=1).astype(np.float64)
    pts_b = pts_a + flow_ab[ys, xs].astype(np.float64)
    return pts_a, pts_b, err[ys, xs].astype(np.float64)
