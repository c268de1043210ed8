"""Batched, differentiable SE(3)/so(3) in torch, in the pose convention of :mod:`vo_core.pose`.

* ``T_a_b`` (``B×4×4``) maps points of frame ``b`` into frame ``a``: ``X_a = T_a_b X_b``.
* A pose vector is ``[tx, ty, tz, wx, wy, wz]`` (``B×6``): translation, then the axis-angle rotation
  vector (angle = ``|w|`` radians), the same order as :func:`vo_core.pose.pose_from_vector`.
* The exponential is exact (Rodrigues) with a Taylor branch near zero whose *gradient* is also finite:
  ``sin θ/θ`` is evaluated at a safe dummy angle where θ is small and replaced by its series, so the
  NaN of ``0/0`` never enters autograd (the ``torch.where`` double-branch trick).
"""

from __future__ import annotations

import torch

__all__ = ["skew", "so3_exp", "so3_log", "pose_vec_to_mat", "pose_mat_to_vec", "invert_pose",
           "compose_poses"]

# Below this angle (rad) the series replaces the closed form; 1e-3 keeps the series error
# (θ⁶/5040 ≈ 2e-22) and the closed form's cancellation error far below float32/float64 resolution.
_SMALL_ANGLE = 1e-3


def skew(w: torch.Tensor) -> torch.Tensor:
    """``[w]×`` for ``w`` of shape ``…×3`` → ``…×3×3`` (``[w]× v = w × v``)."""
    x, y, z = w.unbind(-1)
    o = torch.zeros_like(x)
    return torch.stack([o, -z, y, z, o, -x, -y, x, o], dim=-1).reshape(*w.shape[:-1], 3, 3)


def so3_exp(w: torch.Tensor) -> torch.Tensor:
    """Rotation matrices ``…×3×3`` from axis-angle vectors ``…×3`` (Rodrigues, exact)."""
    theta2 = (w * w).sum(-1, keepdim=True)[..., None]  # …×1×1
    small = theta2 < _SMALL_ANGLE ** 2
    theta2_safe = torch.where(small, torch.ones_like(theta2), theta2)
    theta = theta2_safe.sqrt()
    a = torch.where(small, 1.0 - theta2 / 6.0 + theta2 * theta2 / 120.0, torch.sin(theta) / theta)
    b = torch.where(small, 0.5 - theta2 / 24.0 + theta2 * theta2 / 720.0,
                    (1.0 - torch.cos(theta)) / theta2_safe)
    W = skew(w)
    eye = torch.eye(3, dtype=w.dtype, device=w.device).expand_as(W)
    return eye + a * W + b * (W @ W)


def so3_log(R: torch.Tensor) -> torch.Tensor:
    """Axis-angle vectors ``…×3`` of rotation matrices ``…×3×3``, robust near 0 and π.

    The angle comes from ``atan2(|vee|/2, (tr R − 1)/2)``, accurate at every angle (``acos`` loses
    half the digits near 0 and π). Near π the antisymmetric part vanishes, so the axis is read from
    the symmetric part ``(R + Rᵀ)/2 − cos θ I = (1 − cos θ) n nᵀ`` (its largest column), with the sign
    taken from the antisymmetric part.
    """
    vee = torch.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0],
                       R[..., 1, 0] - R[..., 0, 1]], dim=-1)
    sin_norm = vee.norm(dim=-1, keepdim=True)  # = 2 sin θ
    cos = (R.diagonal(dim1=-2, dim2=-1).sum(-1, keepdim=True) - 1.0) / 2.0
    theta = torch.atan2(sin_norm / 2.0, cos)

    small = theta < _SMALL_ANGLE
    near_pi = theta > torch.pi - 1e-2
    regular = ~(small | near_pi)
    sin_safe = torch.where(regular, sin_norm, torch.ones_like(sin_norm))
    w_regular = theta / sin_safe * vee
    w_small = 0.5 * (1.0 + theta * theta / 6.0) * vee  # θ/(2 sin θ) series

    # Near π: n nᵀ from the symmetric part; the column with the largest diagonal is the best-conditioned.
    sym = 0.5 * (R + R.transpose(-1, -2))
    eye = torch.eye(3, dtype=R.dtype, device=R.device)
    one_minus_cos = torch.where(near_pi, 1.0 - cos, torch.ones_like(cos))[..., None]
    nnT = (sym - cos[..., None] * eye) / one_minus_cos
    k = nnT.diagonal(dim1=-2, dim2=-1).argmax(-1, keepdim=True)  # …×1
    col = torch.take_along_dim(nnT, k[..., None, :].expand(*nnT.shape[:-1], 1), dim=-1)[..., 0]
    axis = col / col.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    sign = torch.where((axis * vee).sum(-1, keepdim=True) < 0, -1.0, 1.0).to(R.dtype)
    w_pi = sign * theta * axis

    return torch.where(small, w_small, torch.where(near_pi, w_pi, w_regular))


def pose_vec_to_mat(vec: torch.Tensor) -> torch.Tensor:
    """``B×6`` ``[t, w]`` → ``B×4×4`` pose ``T = [exp(w) | t]`` (differentiable)."""
    R = so3_exp(vec[..., 3:])
    t = vec[..., :3, None]
    top = torch.cat([R, t], dim=-1)
    bottom = torch.zeros_like(top[..., :1, :])
    bottom[..., 0, 3] = 1.0
    return torch.cat([top, bottom], dim=-2)


def pose_mat_to_vec(T: torch.Tensor) -> torch.Tensor:
    """``B×4×4`` pose → ``B×6`` ``[t, w]`` (inverse of :func:`pose_vec_to_mat`)."""
    return torch.cat([T[..., :3, 3], so3_log(T[..., :3, :3])], dim=-1)


def invert_pose(T_a_b: torch.Tensor) -> torch.Tensor:
    """``T_b_a = inv(T_a_b)`` for rigid ``…×4×4`` poses, exactly (``[Rᵀ | −Rᵀt]``)."""
    R = T_a_b[..., :3, :3]
    t = T_a_b[..., :3, 3:]
    Rt = R.transpose(-1, -2)
    top = torch.cat([Rt, -Rt @ t], dim=-1)
    return torch.cat([top, T_a_b[..., 3:, :]], dim=-2)


def compose_poses(T_a_b: torch.Tensor, T_b_c: torch.Tensor) -> torch.Tensor:
    """``T_a_c = T_a_b @ T_b_c``; the shared index makes the chaining order explicit."""
    return T_a_b @ T_b_c
