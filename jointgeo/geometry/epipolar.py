"""Epipolar geometry: the fundamental matrix from a pose (torch) and from correspondences (OpenCV).

Which ``(R, t)``: for a reference frame and another frame with ``T_ref_other`` (the pose of the other
camera in the reference one, PoseNet's output; see :mod:`.projection`), the motion that carries
reference-camera points into the other camera is ``[R | t] = T_other_ref = inv(T_ref_other)``
(``X_other = R X_ref + t``). Then ``E = [t]× R`` and ``F = K⁻ᵀ E K⁻¹`` satisfy
``x_otherᵀ F x_ref = 0`` for corresponding homogeneous pixels, which is also the order of
``cv2.findFundamentalMat(points_ref, points_other)``.

Normalised form (so that two fundamentals can be compared): unit Frobenius norm and a fixed sign.
No sign rule that looks only at ``F`` can be continuous everywhere (an odd function on the sphere
vanishes somewhere), and the obvious rules fail exactly on driving data: for a camera moving forward
``F ≈ [e]×`` is skew-symmetric, so its largest entries come in ``±`` pairs and ``F[2, 2] ≈ 0``.
Hence :func:`normalize_fundamental` aligns the sign with a *reference* when one is given
(``⟨F, F_ref⟩ ≥ 0``; the geometric loss compares ``F_est`` with ``F_cal`` this way) and only falls back to
"largest-|·| entry positive" as a canonical display form; :func:`fundamental_distance` is sign-free.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import torch


from .projection import as_batched_K, pixel_grid
from .so3 import invert_pose, skew

__all__ = ["fundamental_from_pose", "normalize_fundamental", "fundamental_distance",
           "epipolar_residual", "sampson_distance", "FundamentalEstimate", "select_fundamental",
           "estimate_fundamental", "estimate_fundamental_from_flow"]


def fundamental_from_pose(T_ref_other: torch.Tensor, K: torch.Tensor) -> torch.Tensor:
    """``B×3×3`` fundamental ``F = K⁻ᵀ [t]× R K⁻¹`` with ``[R | t] = inv(T_ref_other)``, so that
    ``x_otherᵀ F x_ref = 0``; differentiable in the pose. ``K``: ``B×3×3`` or ``3×3``, both frames."""
    B = T_ref_other.shape[0]
    K = as_batched_K(K, B, T_ref_other)
    T_other_ref = invert_pose(T_ref_other)
    E = skew(T_other_ref[:, :3, 3]) @ T_other_ref[:, :3, :3]
    K_inv = torch.linalg.inv(K)
    return K_inv.transpose(-1, -2) @ E @ K_inv


def normalize_fundamental(F: torch.Tensor, reference: torch.Tensor | None = None,
                          eps: float = 1e-12) -> torch.Tensor:
    """``…×3×3`` ``F / ‖F‖_F`` with a fixed sign: ``⟨F, reference⟩ ≥ 0`` if a reference is given, else the
    entry of largest magnitude positive (see the module docstring for why the reference is preferred)."""
    Fn = F / F.flatten(-2).norm(dim=-1).clamp_min(eps)[..., None, None]
    if reference is not None:
        s = (Fn * reference).flatten(-2).sum(-1)
    else:
        flat = Fn.flatten(-2)
        s = torch.take_along_dim(flat, flat.abs().argmax(-1, keepdim=True), dim=-1)[..., 0]
    sign = torch.where(s < 0, -1.0, 1.0).to(Fn.dtype)
    return Fn * sign[..., None, None]


def fundamental_distance(F1: torch.Tensor, F2: torch.Tensor) -> torch.Tensor:
    """Sign-free distance ``min(‖F̂1 − F̂2‖, ‖F̂1 + F̂2‖)`` of the unit-Frobenius forms, shape ``…``,
    in ``[0, √2]``."""
    a = normalize_fundamental(F1)
    b = normalize_fundamental(F2)
    return torch.minimum((a - b).flatten(-2).norm(dim=-1), (a + b).flatten(-2).norm(dim=-1))


def _homogeneous(x: torch.Tensor) -> torch.Tensor:
    return torch.cat([x, torch.ones_like(x[..., :1])], dim=-1)


def epipolar_residual(F: torch.Tensor, x_ref: torch.Tensor, x_other: torch.Tensor) -> torch.Tensor:
    """Algebraic residual ``x_otherᵀ F x_ref`` for ``B×N×2`` pixels and ``B×3×3`` F → ``B×N``."""
    return (_homogeneous(x_other) * (_homogeneous(x_ref) @ F.transpose(-1, -2))).sum(-1)


def sampson_distance(F: torch.Tensor, x_ref: torch.Tensor, x_other: torch.Tensor) -> torch.Tensor:
    """First-order geometric (Sampson) distance in pixels, ``B×N``, for ``B×N×2`` pixels."""
    a = _homogeneous(x_ref)
    b = _homogeneous(x_other)
    Fa = a @ F.transpose(-1, -2)  # rows: F x_ref (epipolar lines in the other image)
    Ftb = b @ F                    # rows: Fᵀ x_other
    r = (b * Fa).sum(-1)
    den = Fa[..., 0] ** 2 + Fa[..., 1] ** 2 + Ftb[..., 0] ** 2 + Ftb[..., 1] ** 2
    return r.abs() / den.clamp_min(1e-30).sqrt()


@dataclass
class FundamentalEstimate:
    """Result of :func:`estimate_fundamental`: ``F`` (3×3 float64, ``x_otherᵀ F x_ref = 0``) or ``None``
    when OpenCV found no model, and the ``N`` bool inlier mask (all False when ``F`` is None)."""

    F: np.ndarray | None
    inliers: np.ndarray

    @property
    def num_inliers(self) -> int:
        return int(self.inliers.sum())


_METHODS = {"ransac": cv2.FM_RANSAC, "lmeds": cv2.FM_LMEDS, "8point": cv2.FM_8POINT,
            "7point": cv2.FM_7POINT}


def _check_points(name: str, x) -> np.ndarray:
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != 2 or not np.all(np.isfinite(x)):
        raise ValueError(f"{name} must be a finite N×2 array of (u, v) pixel coordinates, got shape {x.shape}")
    return x


def estimate_fundamental(x_ref, x_other, method: str = "ransac", threshold_px: float = 1.0,
                         confidence: float = 0.999, max_iters: int = 2000) -> FundamentalEstimate:
    """Fundamental from ``N×2`` pixel correspondences through ``cv2.findFundamentalMat`` (no gradient).

    ``method="ransac"`` is the 8-point algorithm inside RANSAC (OpenCV draws minimal 7-point samples
    and re-fits the final model on all inliers). OpenCV's awkward returns are normalised here:
    ``None``/empty (degenerate or too few points: fewer than 8, or 7 for ``"7point"``) gives
    ``F=None`` rather than an error, since a training batch may have few static pixels; a stacked
    ``(3k)×3`` return (up to three real 7-point solutions) is reduced to the solution with the
    smallest median Sampson distance on the given points.
    """
    x_ref = _check_points("x_ref", x_ref)
    x_other = _check_points("x_other", x_other)
    if len(x_ref) != len(x_other):
        raise ValueError(f"correspondence arrays differ in length ({len(x_ref)} vs {len(x_other)})")
    if method not in _METHODS:
        raise ValueError(f"unknown fundamental estimation method {method!r}; use one of {sorted(_METHODS)}")
    n = len(x_ref)
    none = FundamentalEstimate(None, np.zeros(n, dtype=bool))
    if n < (7 if method == "7point" else 8):
        return none
    try:
        F, mask = cv2.findFundamentalMat(x_ref, x_other, _METHODS[method], threshold_px, confidence,
                                         max_iters)
    except cv2.error:
        return none  # OpenCV raises on some degenerate inputs (e.g. all points identical)
    if F is None or F.size == 0:
        return none
    inliers = np.ones(n, dtype=bool) if mask is None else mask.reshape(-1).astype(bool)
    return FundamentalEstimate(select_fundamental(F, x_ref, x_other), inliers)


def select_fundamental(F_stack: np.ndarray, x_ref: np.ndarray, x_other: np.ndarray) -> np.ndarray:
    """One 3×3 from OpenCV's ``(3k)×3`` stack of candidate fundamentals: the one with the smallest
    median Sampson distance on the ``N×2`` correspondences (with exactly the 7 points of a 7-point
    solve every candidate fits them, and the first is as good as any)."""
    F = np.asarray(F_stack, dtype=np.float64).reshape(-1, 3, 3)
    if len(F) == 1:
        return F[0]
    k = len(F)
    d = sampson_distance(torch.from_numpy(F),
                         torch.from_numpy(np.asarray(x_ref, np.float64))[None].expand(k, -1, -1),
                         torch.from_numpy(np.asarray(x_other, np.float64))[None].expand(k, -1, -1))
    return F[int(d.median(dim=1).values.argmin())]


def estimate_fundamental_from_flow(flow: torch.Tensor, mask: torch.Tensor | None = None,
                                   max_points: int = 4000, generator: torch.Generator | None = None,
                                   **kwargs) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-sample RANSAC fundamental from a flow field (the paper's ``F_est``; no gradient).

    Args:
        flow: ``B×2×H×W`` flow from the reference frame to the other, pixels.
        mask: optional ``B×1×H×W`` selection (e.g. static, non-occluded pixels), nonzero = use.
        max_points: pixels per sample passed to RANSAC (a uniform random subset; RANSAC cost grows
            with N and a few thousand well-spread points determine F).
        generator: for a reproducible subset.
        kwargs: forwarded to :func:`estimate_fundamental` (``threshold_px``, ``confidence``, ...).
    Returns:
        ``(F B×3×3, found B bool)`` on the flow's device and dtype; ``F`` is zero where none was found.
    """
    B, _, H, W = flow.shape
    grid = pixel_grid(H, W, dtype=torch.float64).reshape(2, -1).T.numpy()
    flow_np = flow.detach().to("cpu", torch.float64).reshape(B, 2, -1).transpose(1, 2).numpy()
    sel = (torch.ones(B, H * W, dtype=torch.bool) if mask is None
           else mask.detach().to("cpu").reshape(B, -1) != 0)
    out = torch.zeros(B, 3, 3, dtype=torch.float64)
    found = torch.zeros(B, dtype=torch.bool)
    for b in range(B):
        idx = sel[b].nonzero()[:, 0]
        if len(idx) > max_points:
            idx = idx[torch.randperm(len(idx), generator=generator)[:max_points]]
        idx = idx.numpy()
        est = estimate_fundamental(grid[idx], grid[idx] + flow_np[b, idx], **kwargs)
        if est.F is not None:
            out[b] = torch.from_numpy(est.F)
            found[b] = True
    return out.to(flow.device, flow.dtype), found.to(flow.device)
