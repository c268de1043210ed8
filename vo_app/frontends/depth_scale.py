"""Keeping a monocular trajectory in the scale of the depth network (pure numpy, no state).

The learned and hybrid front ends measure each translation in the units of the network depth of the
earlier frame of a pair (self-supervised training ties PoseNet's translation to the target frame's
depth, and the hybrid front end scales its unit translation by that depth). A monocular depth
network's scale wobbles a little from frame to frame, so the front ends carry a per-frame factor
``k_t`` with ``depth in trajectory units = k_t · D_t`` (``D_t`` the network depth, ``k_0 = 1``):

1. the step ``t−1 → t`` (already in trajectory units) carries the points of frame ``t−1``, at depth
   ``k_{t−1} · D_{t−1}``, into camera ``t``: that is the depth of frame ``t`` *implied by the previous
   step*;
2. :func:`implied_depth_ratio` is the robust ratio of that implied depth to the network's own
   ``D_t`` at the pixels the points land on; it is the ``k_t`` that makes the two agree;
3. :func:`anchored_scale` pulls ``log k_t`` a fraction ``anchor`` towards 0 (the network's absolute
   scale): a pure chain (``anchor = 0``) random-walks, trusting every frame's scale (``anchor = 1``, as
   DF-VO does with its depth network) passes every frame's wobble into the translations.

Why the ratio of depths rather than solving for the translation length that makes the two depth
maps agree: for forward motion the depth change over one step is ``|t|`` on points ``~10·|t|``
away, so a 1 % depth-scale mismatch between frames would become a ~10 % error of the translation;
the ratio is hit by that mismatch only once (1 % → 1 %).
"""

from __future__ import annotations

import numpy as np

from baselines.two_view import back_project, depth_scale_ratio
from vo_core.pose import invert

__all__ = ["grid_pixels", "back_project", "project", "sample_nearest", "implied_depth_ratio",
           "anchored_scale"]


def grid_pixels(width: int, height: int, step: int, border: int = 0) -> np.ndarray:
    """N×2 float pixel centres ``(u, v)`` on a regular grid of spacing ``step`` (px)."""
    us = np.arange(border, width - border, step, dtype=np.float64)
    vs = np.arange(border, height - border, step, dtype=np.float64)
    u, v = np.meshgrid(us, vs)
    return np.stack([u.ravel(), v.ravel()], axis=1)


def project(points: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """N×3 camera points → (N×2 pixels, (N,) z); pixels are NaN for z ≤ 0."""
    h = points @ K.T
    z = h[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        pix = np.where((z > 0)[:, None], h[:, :2] / z[:, None], np.nan)
    return pix, z


def sample_nearest(image: np.ndarray, pixels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Values of an H×W map at N×2 pixels (nearest pixel centre) and an (N,) inside mask.

    Nearest, not bilinear: interpolating a depth map across an occlusion edge invents depths that
    belong to neither surface.
    """
    H, W = image.shape[:2]
    with np.errstate(invalid="ignore"):
        u = np.rint(pixels[:, 0])
        v = np.rint(pixels[:, 1])
        inside = np.isfinite(u) & np.isfinite(v) & (u >= 0) & (u <= W - 1) & (v >= 0) & (v <= H - 1)
    out = np.full(len(pixels), np.nan)
    out[inside] = image[v[inside].astype(np.intp), u[inside].astype(np.intp)]
    return out, inside


def implied_depth_ratio(depth_a: np.ndarray, depth_b: np.ndarray, K: np.ndarray, T_a_b: np.ndarray, *,
                        k_a: float = 1.0, step: int = 4, min_depth: float = 0.0, max_depth: float = np.inf,
                        min_points: int = 50) -> tuple[float | None, int]:
    """The factor ``k_b`` with ``k_b · depth_b`` ≈ the depth of frame b implied by frame a.

    Args:
        depth_a, depth_b: H×W network depths of frames a and b (network units), same resolution as K.
        K: 3×3 intrinsics of those maps.
        T_a_b: 4×4 pose of camera b in camera a, translation in trajectory units.
        k_a: factor of frame a (its depth in trajectory units is ``k_a · depth_a``).
        step: grid spacing (px) of the points of frame a that are used.
        min_depth, max_depth: depths (network units, both maps) outside this open range are not
            used (the sky and the far field sit at the network's maximum depth and carry no
            scale); NaN depths never are.
        min_points: fewer usable points give ``None``.

    Returns:
        ``(k_b, n_used)``; ``k_b`` is None when too few points land in frame b in front of it.
    """
    H, W = depth_a.shape
    pix_a = grid_pixels(W, H, step, border=step // 2)
    d_a = depth_a[pix_a[:, 1].astype(np.intp), pix_a[:, 0].astype(np.intp)].astype(np.float64)
    keep = np.isfinite(d_a) & (d_a > min_depth) & (d_a < max_depth)
    X_a = back_project(pix_a[keep], k_a * d_a[keep], K)
    T_b_a = invert(T_a_b)
    X_b = X_a @ T_b_a[:3, :3].T + T_b_a[:3, 3]
    pix_b, z_b = project(X_b, K)
    d_b, inside = sample_nearest(depth_b, pix_b)
    ok = inside & (z_b > 0) & np.isfinite(d_b) & (d_b > min_depth) & (d_b < max_depth)
    return depth_scale_ratio(z_b[ok], d_b[ok], min_points=min_points)


def anchored_scale(k_chain: float, anchor: float) -> float:
    """``exp((1 − anchor) · log k_chain)``: the chained factor pulled towards the network's scale (1)."""
    return float(np.exp((1.0 - anchor) * np.log(k_chain)))
