"""Trajectory alignment modes of kitti-odom-eval, on top of evo's Umeyama fit.

Every mode first re-bases both trajectories on the first frame the *estimate* has (which need not
be frame 0): ``gt ← inv(gt[k0]) @ gt`` and ``est ← inv(est[k0]) @ est``. Then, with positions
``p_gt`` and ``p_est`` (M×3, the frames both have):

* ``none``       — nothing more;
* ``scale``      — one uncentred least-squares scale ``s = Σ p_gt·p_est / Σ p_est·p_est``, applied to
  the estimate's translations;
* ``scale_7dof`` — only the scale ``s`` of the Sim(3) Umeyama fit, applied to the translations;
* ``6dof``       — the SE(3) Umeyama fit ``p ← R p + t`` (rotations become ``R @ R_est``);
* ``7dof``       — the Sim(3) Umeyama fit ``p ← s R p + t``.

Reference: Huangying-Zhan/kitti-odom-eval ``kitti_odometry.py`` (``KittiEvalOdom.eval``,
``scale_optimization``); the Umeyama fit itself is evo's ``evo.core.geometry.umeyama_alignment``
(numerically the same as kitti-odom-eval's copy of it).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from evo.core.geometry import GeometryException, umeyama_alignment

from vo_core.errors import InputError
from vo_core.pose import invert, make_pose, project_to_so3

__all__ = ["ALIGN_MODES", "ALIGN_DESCRIPTIONS", "Alignment", "rebase_on", "fit_alignment", "least_squares_scale"]

ALIGN_MODES = ("none", "scale", "scale_7dof", "6dof", "7dof")

#: One phrase per mode, used in every printed protocol.
ALIGN_DESCRIPTIONS = {
    "none": "no alignment (both re-based on the estimate's first frame)",
    "scale": "one least-squares scale s = Σgt·est/Σest·est over positions (after re-basing on the estimate's first frame)",
    "scale_7dof": "scale only, taken from the Sim(3) Umeyama fit (after re-basing on the estimate's first frame)",
    "6dof": "SE(3) Umeyama alignment (after re-basing on the estimate's first frame)",
    "7dof": "Sim(3) Umeyama alignment (after re-basing on the estimate's first frame)",
}


@dataclass(frozen=True)
class Alignment:
    """``p_aligned = scale · R @ p + t`` on positions; rotations become ``R @ R_est``."""

    mode: str
    scale: float = 1.0
    rotation: np.ndarray = field(default_factory=lambda: np.eye(3))
    translation: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def apply(self, poses: np.ndarray) -> np.ndarray:
        """Aligned copy of ``...×4×4`` estimate poses ``T_world_cam``.

        The order is kitti-odom-eval's: scale the translations first, then left-multiply by the
        rigid transform ``[R | t]``.
        """
        out = np.array(poses, dtype=np.float64, copy=True)
        out[..., :3, 3] *= self.scale
        if self.mode in ("6dof", "7dof"):
            S = np.eye(4)
            S[:3, :3] = self.rotation
            S[:3, 3] = self.translation
            out = S @ out
        return out


def rebase_on(poses: np.ndarray, k: int, with_base: bool = False):
    """``inv(poses[k]) @ poses`` for N×4×4 ``T_world_cam``, with ``poses[k]``'s rotation projected
    onto SO(3) first so that the re-basing is an exactly rigid motion.

    Why: real files hold slightly non-orthonormal rotations (KITTI 00's first pose has
    ``R[2,2] = 0.9999999``); kitti-odom-eval's general inverse of such a pose also stretches the whole
    trajectory by ~1e-7, which moves evo's SE(3)/Sim(3) reference ATE (1.303450 m on KITTI 00 ORB) in
    the 6th decimal. A rigid re-basing leaves 6dof/7dof results exactly invariant, and relative poses
    (the devkit drift, RPE) are unchanged by any re-basing.

    ``with_base`` also returns the rigid pose re-based on (to express results in the file's frame).
    """
    poses = np.asarray(poses, dtype=np.float64)
    first = make_pose(project_to_so3(poses[k][:3, :3]), poses[k][:3, 3])
    out = invert(first)[None] @ poses
    return (out, first) if with_base else out


def least_squares_scale(p_gt: np.ndarray, p_est: np.ndarray) -> float:
    """Uncentred least-squares scale ``Σ p_gt·p_est / Σ p_est·p_est`` (M×3 positions).

    kitti-odom-eval ``scale_lse_solver``; SfmLearner ``compute_pose_error`` uses the same formula per
    snippet.
    """
    den = float(np.sum(p_est * p_est))
    if den <= 0.0:
        raise InputError("the estimate does not move (all positions at the origin), so no scale can be fitted",
                         "check the estimate file")
    return float(np.sum(p_gt * p_est)) / den


def fit_alignment(p_gt: np.ndarray, p_est: np.ndarray, mode: str) -> Alignment:
    """Fit ``mode`` mapping estimate positions onto ground truth (both M×3, already re-based), as
    kitti-odom-eval's ``KittiEvalOdom.eval`` does with evo's ``umeyama_alignment``.

    Raises :class:`InputError` when the mode is unknown or the Umeyama fit is degenerate
    (positions on a line or a point).
    """
    if mode not in ALIGN_MODES:
        raise InputError(f"unknown alignment {mode!r}", f"choose one of: {', '.join(ALIGN_MODES)}")
    p_gt = np.asarray(p_gt, dtype=np.float64).reshape(-1, 3)
    p_est = np.asarray(p_est, dtype=np.float64).reshape(-1, 3)
    if mode == "none":
        return Alignment(mode)
    if mode == "scale":
        return Alignment(mode, scale=least_squares_scale(p_gt, p_est))
    try:
        R, t, s = umeyama_alignment(p_est.T, p_gt.T, with_scale=(mode != "6dof"))
    except GeometryException:
        raise InputError(f"{mode} alignment is impossible: the {len(p_est)} estimated positions lie on a line "
                         "or a point (degenerate Umeyama covariance)",
                         "use --align scale or none for straight-line motion") from None
    if mode == "scale_7dof":
        return Alignment(mode, scale=float(s))
    return Alignment(mode, scale=float(s), rotation=R, translation=t)
