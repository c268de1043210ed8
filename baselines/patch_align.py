"""Feature alignment against a warped reference patch (SVO's feature alignment, translation-only).

A feature re-detected in every keyframe drifts under forward motion: a detector at a fixed scale places a
corner a fixed number of pixels inside it, while the surface around it grows between the views, so the
re-detected keypoint is not the same surface point (``benchmarks/bench_keypoint_bias.py``: ORB's flow reads
0.03-0.15 px long on the synthetic drive, growing with the octave, and a map built on it comes out near).
Aligning the first view's patch, warped by the affine map that the relative pose and the point's depth
predict, onto the new view measures where that same surface point is now.

Shapes: N points; ``A`` N×2×2 maps a pixel offset in the reference view to the offset in the current view
(``d_cur = A d_ref``); patches are P×P with P = 2·half, sampled on pixel-centre offsets.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

__all__ = ["PatchImage", "PatchAlignment", "align_patches", "affine_from_depth"]


@dataclass
class PatchAlignment:
    """Result of :func:`align_patches`: ``uv`` N×2 aligned pixels (the start where it failed), ``ok`` (N,)
    converged within the shift limit with a residual under the limit, ``residual`` (N,) RMS of the
    mean-removed intensity difference (gray levels) at the end."""

    uv: np.ndarray
    ok: np.ndarray
    residual: np.ndarray


class PatchImage:
    """A view's H×W image as alignment reads it: float32 intensities and, computed once when first asked for
    (a reference view serves many alignments), its central-difference gradients."""

    def __init__(self, gray: np.ndarray):
        self.image = np.ascontiguousarray(gray, np.float32)
        self._gradients: tuple[np.ndarray, np.ndarray] | None = None

    @property
    def shape(self) -> tuple[int, int]:
        return self.image.shape[:2]

    @property
    def gradients(self) -> tuple[np.ndarray, np.ndarray]:
        if self._gradients is None:
            self._gradients = (cv2.Sobel(self.image, cv2.CV_32F, 1, 0, ksize=1, scale=0.5),
                               cv2.Sobel(self.image, cv2.CV_32F, 0, 1, ksize=1, scale=0.5))
        return self._gradients


def _as_patch_image(image) -> PatchImage:
    return image if isinstance(image, PatchImage) else PatchImage(image)


@lru_cache(maxsize=8)
def _grid(half: int) -> np.ndarray:
    """P²×2 pixel-centre offsets of a P×P patch (P = 2·half), centred on 0 (cached: read only)."""
    r = np.arange(2 * half, dtype=np.float64) - (half - 0.5)
    gx, gy = np.meshgrid(r, r)
    grid = np.c_[gx.ravel(), gy.ravel()]
    grid.flags.writeable = False
    return grid


def _sample(image: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Bilinear samples of a float32 H×W image at N×M×2 positions: N×M (cv2.remap on stacked maps)."""
    n, m = xy.shape[:2]
    mx = np.ascontiguousarray(xy[..., 0], np.float32).reshape(n, m)
    my = np.ascontiguousarray(xy[..., 1], np.float32).reshape(n, m)
    # remap wants maps of < 32767 rows; N patches of M samples are one row each.
    out = np.empty((n, m), np.float32)
    step = 32000
    for s in range(0, n, step):
        out[s:s + step] = cv2.remap(image, mx[s:s + step], my[s:s + step], cv2.INTER_LINEAR,
                                    borderMode=cv2.BORDER_REPLICATE)
    return out


def affine_from_depth(uv_ref: np.ndarray, depth_ref: np.ndarray, T_cur_ref: np.ndarray, K: np.ndarray,
                      step_px: float = 1.0) -> np.ndarray:
    """N×2×2 affine maps ``d_cur = A d_ref`` of the patches around ``uv_ref`` (N×2, reference view) onto the
    current view, for surfaces facing the reference camera at ``depth_ref`` (N,) (SVO's fronto-parallel patch);
    ``T_cur_ref`` 4×4 maps reference-camera points into the current camera."""
    K_inv = np.linalg.inv(K)
    offsets = np.array([[0.0, 0.0], [step_px, 0.0], [0.0, step_px]])
    uv = uv_ref[:, None, :] + offsets[None]  # N×3×2
    rays = np.concatenate([uv, np.ones(uv.shape[:2] + (1,))], axis=2) @ K_inv.T
    X = rays * depth_ref[:, None, None]
    Xc = X @ T_cur_ref[:3, :3].T + T_cur_ref[:3, 3]
    p = Xc @ K.T
    p = p[..., :2] / p[..., 2:3]
    return np.stack([(p[:, 1] - p[:, 0]) / step_px, (p[:, 2] - p[:, 0]) / step_px], axis=2)


def align_patches(ref_gray: np.ndarray | PatchImage, uv_ref: np.ndarray, A: np.ndarray,
                  cur_gray: np.ndarray | PatchImage,
                  uv_start: np.ndarray, half: int = 4, iterations: int = 10, max_shift_px: float = 1.0,
                  max_residual: float = 12.0) -> PatchAlignment:
    """Where the patch of ``ref_gray`` around ``uv_ref`` (N×2), warped by ``A`` (N×2×2), lies in ``cur_gray``,
    searched from ``uv_start`` (N×2) by Gauss-Newton on the translation, with each patch's mean intensity
    removed (exposure changes between views). The images are H×W uint8 or float, or PatchImage objects
    (which keep their conversion and gradients for the next call).

    A point fails (``ok`` False, ``uv`` its start) when the normal equations are singular (no texture), it
    moves more than ``max_shift_px`` from its start, it leaves the image, or its RMS residual exceeds
    ``max_residual`` gray levels.
    """
    uv_ref = np.asarray(uv_ref, np.float64).reshape(-1, 2)
    start = np.asarray(uv_start, np.float64).reshape(-1, 2)
    uv = start.copy()
    n = len(uv)
    if n == 0:
        return PatchAlignment(uv, np.zeros(0, bool), np.zeros(0))
    ref_view, cur_view = _as_patch_image(ref_gray), _as_patch_image(cur_gray)
    ref, cur = ref_view.image, cur_view.image
    grid = _grid(half)  # offsets in the current view
    A_inv = np.linalg.inv(A)  # current offsets → reference offsets
    at_ref = uv_ref[:, None, :] + grid[None] @ A_inv.transpose(0, 2, 1)
    template = _sample(ref, at_ref)
    template -= template.mean(axis=1, keepdims=True)
    # Inverse compositional (Baker & Matthews): the template's gradients, ∇T = A⁻ᵀ ∇ref, and its 2×2 normal
    # matrix are computed once; each iteration samples the current image only.
    ref_gx, ref_gy = ref_view.gradients
    rx, ry = _sample(ref_gx, at_ref), _sample(ref_gy, at_ref)
    jx = A_inv[:, 0, 0, None] * rx + A_inv[:, 1, 0, None] * ry
    jy = A_inv[:, 0, 1, None] * rx + A_inv[:, 1, 1, None] * ry
    jx -= jx.mean(axis=1, keepdims=True)
    jy -= jy.mean(axis=1, keepdims=True)
    h11, h12, h22 = (jx * jx).sum(1), (jx * jy).sum(1), (jy * jy).sum(1)
    det = h11 * h22 - h12 * h12
    textured = det > 1e-6 * np.maximum(h11 + h22, 1e-12) ** 2
    det = np.where(textured, det, 1.0)
    alive = textured.copy()
    for _ in range(iterations):
        idx = np.flatnonzero(alive)
        if not len(idx):
            break
        img = _sample(cur, uv[idx, None, :] + grid[None])
        r = img - img.mean(axis=1, keepdims=True) - template[idx]
        b1, b2 = (jx[idx] * r).sum(1), (jy[idx] * r).sum(1)
        du = (h22[idx] * b1 - h12[idx] * b2) / det[idx]
        dv = (h11[idx] * b2 - h12[idx] * b1) / det[idx]
        uv[idx, 0] -= du
        uv[idx, 1] -= dv
        alive[idx[du * du + dv * dv < 1e-4]] = False  # converged to 0.01 px
    img = _sample(cur, uv[:, None, :] + grid[None])
    final = np.sqrt(((img - img.mean(axis=1, keepdims=True) - template) ** 2).mean(1))
    h, w = cur.shape[:2]
    inside = ((uv[:, 0] >= half) & (uv[:, 0] <= w - 1 - half) & (uv[:, 1] >= half) & (uv[:, 1] <= h - 1 - half))
    shift = np.linalg.norm(uv - start, axis=1)
    ok = textured & np.isfinite(final) & inside & (shift <= max_shift_px) & (final <= max_residual)
    out = np.where(ok[:, None], uv, start)
    return PatchAlignment(out, ok, final)
