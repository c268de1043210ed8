"""ATE and RPE of an aligned estimate against ground truth.

* ATE: RMSE of the position errors ``‖p_est − p_gt‖`` over the frames both have — evo's APE
  (``PoseRelation.translation_part``, ``StatisticsType.rmse``), equal to kitti-odom-eval's
  ``compute_ATE``.
* RPE: over consecutive frame pairs (i, i+1) the error pose ``E = inv(inv(gt_i) gt_{i+1}) ·
  inv(est_i) est_{i+1}`` (the pose error of evo's ``RPE.rpe_base`` and kitti-odom-eval's
  ``compute_RPE``); the **mean** (not RMSE, as kitti-odom-eval) of ``‖E_t‖`` in metres and of the
  rotation angle of ``E_R`` in degrees.

Where this differs from evo: evo's RPE pairs consecutive *array positions* and reports RMSE as its
headline; here pairs are consecutive *frame indices* (a pair across a missing frame is skipped, so
a gap never counts as one large step) and the headline is the mean; inverses are general
(``np.linalg.inv``, as kitti-odom-eval) rather than evo's rigid ``se3_inverse``, which on the
non-orthonormal rotations of real files moves ``‖E_t‖`` by up to ~3e-7 relative. The rotation angle is the norm
of the rotation vector of the SVD-projected rotation (:func:`vo_core.pose.rotation_angles_deg`) rather
than evo's ``so3_log`` (which raises on the slightly non-orthonormal rotations of real files) or
kitti-odom-eval's ``arccos`` of the trace (which loses precision for small angles); for proper
rotations the three agree.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from evo.core import metrics
from evo.core.trajectory import PosePath3D

from vo_core.pose import rotation_angles_deg

__all__ = ["RPEResult", "ate_rmse", "consecutive_pairs", "rpe"]


def ate_rmse(gt_poses: np.ndarray, est_poses: np.ndarray) -> float:
    """RMSE (m) of position errors of M×4×4 aligned estimate against M×4×4 ground truth (same frames):
    evo ``APE(translation_part)`` RMSE, equal to kitti-odom-eval ``compute_ATE``."""
    gt = PosePath3D(poses_se3=list(np.asarray(gt_poses, dtype=np.float64)))
    est = PosePath3D(poses_se3=list(np.asarray(est_poses, dtype=np.float64)))
    ape = metrics.APE(metrics.PoseRelation.translation_part)
    ape.process_data((gt, est))
    return float(ape.get_statistic(metrics.StatisticsType.rmse))


def consecutive_pairs(frame_index: np.ndarray) -> np.ndarray:
    """P×2 positions (k, k+1) into ``frame_index`` whose frame indices differ by exactly one."""
    idx = np.asarray(frame_index, dtype=np.int64)
    k = np.nonzero(np.diff(idx) == 1)[0]
    return np.stack([k, k + 1], axis=1)


@dataclass(frozen=True)
class RPEResult:
    trans_m: float  # mean ‖E_t‖ over pairs
    rot_deg: float  # mean rotation angle of E_R over pairs
    num_pairs: int


def rpe(gt_poses: np.ndarray, est_poses: np.ndarray, frame_index: np.ndarray | None = None) -> RPEResult | None:
    """Mean RPE over consecutive frame pairs (kitti-odom-eval ``compute_RPE``; pose error of evo
    ``RPE.rpe_base``); None when no pair exists.

    Args:
        gt_poses, est_poses: M×4×4 ``T_world_cam`` at the same M frames (estimate aligned).
        frame_index: M increasing frame indices (default ``0..M-1``: all consecutive).
    """
    gt = np.asarray(gt_poses, dtype=np.float64)
    est = np.asarray(est_poses, dtype=np.float64)
    pairs = consecutive_pairs(np.arange(len(gt)) if frame_index is None else frame_index)
    if len(pairs) == 0:
        return None
    i, j = pairs[:, 0], pairs[:, 1]
    E = np.linalg.inv(np.linalg.inv(gt[i]) @ gt[j]) @ (np.linalg.inv(est[i]) @ est[j])
    trans = np.linalg.norm(E[:, :3, 3], axis=1)
    rot = rotation_angles_deg(E[:, :3, :3])
    return RPEResult(float(np.mean(trans)), float(np.mean(rot)), len(pairs))
