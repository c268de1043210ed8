"""Pinhole back-projection, rigid transformation, projection and rigid flow (torch, batched).

Conventions (the same as :mod:`vo_core.camera` and :mod:`vo_core.pose`):

* pixel coordinates ``(u, v) = (x, y)`` with the *centre* of the top-left pixel at ``(0, 0)``, so pixel
  ``(i, j)`` of an ``H×W`` map (row ``i``, column ``j``) sits at ``u = j, v = i``;
* ``K`` is ``B×3×3`` (a single ``3×3`` is broadcast) valid for the map it is used with;
* depth is metres along the optical axis ``z``;
* ``T_a_b`` maps points of camera ``b`` into camera ``a``. PoseNet returns, for the pair ``(t, s)``,
  ``T_t_s`` (camera ``s`` in camera ``t``; ``s = t+1`` forward, ``s = t−1`` backward), which is also
  ``vo_core.pose.relative_pose(T_world_t, T_world_s)``. To move a point of camera ``t`` into camera ``s``
  one applies the *inverse*, ``T_s_t = inv(T_t_s)``. :func:`reproject` and :func:`rigid_flow` take the
  pose as ``T_ref_other`` — exactly what PoseNet gives — and do that inversion themselves, so callers
  never invert by hand.
"""

from __future__ import annotations

import torch


from .so3 import invert_pose

__all__ = ["pixel_grid", "as_batched_K", "scale_intrinsics", "back_project", "transform_points",
           "project", "reproject", "rigid_flow"]

#: Points closer than this to the camera plane (metres) are clamped before the perspective division,
#: so projection never divides by zero; such points are reported invalid by :func:`reproject`.
MIN_DEPTH = 1e-3


def pixel_grid(height: int, width: int, *, dtype=torch.float32, device=None) -> torch.Tensor:
    """``1×2×H×W`` pixel-centre coordinates: channel 0 is ``u = x`` (column), channel 1 is ``v = y`` (row)."""
    v, u = torch.meshgrid(torch.arange(height, dtype=dtype, device=device),
                          torch.arange(width, dtype=dtype, device=device), indexing="ij")
    return torch.stack([u, v])[None]


def as_batched_K(K: torch.Tensor, batch: int, like: torch.Tensor) -> torch.Tensor:
    """``K`` as ``B×3×3`` with the dtype and device of ``like`` (a ``3×3`` is broadcast to the batch)."""
    K = torch.as_tensor(K, dtype=like.dtype, device=like.device)
    if K.shape[-2:] != (3, 3):
        raise ValueError(f"camera matrix K must be 3×3 or B×3×3, got shape {tuple(K.shape)}")
    return K.expand(batch, 3, 3) if K.dim() == 2 else K


def scale_intrinsics(K: torch.Tensor, sx: float, sy: float) -> torch.Tensor:
    """``K`` (``…×3×3``) for the same image resized by ``(sx, sy)``.

    Pixel-centre convention, as :meth:`vo_core.camera.Camera.rescaled` and ``F.interpolate(...,
    align_corners=False)``: ``u' = (u + 0.5)·s − 0.5``, hence ``cx' = (cx + 0.5)·sx − 0.5``.
    """
    S = torch.tensor([[sx, 0.0, 0.5 * sx - 0.5], [0.0, sy, 0.5 * sy - 0.5], [0.0, 0.0, 1.0]],
                     dtype=K.dtype, device=K.device)
    return S @ K


def back_project(depth: torch.Tensor, K: torch.Tensor) -> torch.Tensor:
    """``P = D(p) K⁻¹ p``: ``B×1×H×W`` depth → ``B×3×H×W`` points in the camera frame (metres)."""
    B, _, H, W = depth.shape
    K = as_batched_K(K, B, depth)
    p = pixel_grid(H, W, dtype=depth.dtype, device=depth.device).reshape(1, 2, -1)
    p_h = torch.cat([p, torch.ones_like(p[:, :1])], dim=1)  # 1×3×N
    rays = torch.linalg.solve(K, p_h.expand(B, 3, -1))      # K⁻¹ p, without forming K⁻¹
    return (rays * depth.reshape(B, 1, -1)).reshape(B, 3, H, W)


def transform_points(T_dst_src: torch.Tensor, P_src: torch.Tensor) -> torch.Tensor:
    """``P_dst = R P_src + t`` with ``T_dst_src`` ``B×4×4``; points ``B×3×…`` (any trailing shape)."""
    B = P_src.shape[0]
    flat = P_src.reshape(B, 3, -1)
    out = T_dst_src[:, :3, :3] @ flat + T_dst_src[:, :3, 3:]
    return out.reshape(P_src.shape)


def project(P: torch.Tensor, K: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Pinhole projection of ``B×3×H×W`` camera points.

    Returns ``(pixels B×2×H×W, z B×1×H×W)``; ``z`` is the un-clamped depth, the division uses
    ``max(z, MIN_DEPTH)`` so points behind the camera give finite (meaningless) pixels — check ``z``.
    """
    B = P.shape[0]
    K = as_batched_K(K, B, P)
    flat = K @ P.reshape(B, 3, -1)
    z = flat[:, 2:3]
    pix = flat[:, :2] / z.clamp_min(MIN_DEPTH)
    return pix.reshape(B, 2, *P.shape[2:]), z.reshape(B, 1, *P.shape[2:])


def reproject(depth_ref: torch.Tensor, K: torch.Tensor, T_ref_other: torch.Tensor
              ) -> tuple[torch.Tensor, torch.Tensor]:
    """Where each pixel of the reference frame lands in the other frame: ``p^dp = K T_other_ref D K⁻¹ p``.

    Args:
        depth_ref: ``B×1×H×W`` depth of the reference frame (metres).
        K: ``B×3×3`` (or ``3×3``) intrinsics of this resolution, shared by both frames.
        T_ref_other: ``B×4×4`` pose of the other camera in the reference camera (PoseNet's output for
            ``(ref, other)``); it is inverted here to carry reference points into the other camera.

    Returns:
        ``(pixels_other B×2×H×W, depth_other B×1×H×W)``: the pixel coordinates in the other image and
        the depth of the transformed point in the other camera (for depth consistency; ``≤ MIN_DEPTH``
        means behind the camera).
    """
    P_ref = back_project(depth_ref, K)
    P_other = transform_points(invert_pose(T_ref_other), P_ref)
    return project(P_other, K)


def rigid_flow(depth_ref: torch.Tensor, K: torch.Tensor, T_ref_other: torch.Tensor) -> torch.Tensor:
    """Rigid (static-scene) flow ``F_rig = p^dp − p`` from the reference frame to the other, ``B×2×H×W`` px.

    Arguments as :func:`reproject` (``T_ref_other`` = PoseNet's ``T_t_{t+1}`` gives the forward flow
    ``t → t+1``).
    """
    pix, _ = reproject(depth_ref, K, T_ref_other)
    B, _, H, W = depth_ref.shape
    return pix - pixel_grid(H, W, dtype=depth_ref.dtype, device=depth_ref.device)
