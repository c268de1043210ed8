"""Accuracy helpers shared by the front-end test modules (not a test module itself).

Protocol of every number they give (and the front-end tests assert):
* ATE: RMSE of camera positions after Sim(3) Umeyama alignment of the whole estimate onto ground
  truth (``eval.alignment`` 7dof on evo's Umeyama fit, ``eval.trajectory_metrics.ate_rmse``: evo APE);
* rotation error: mean over consecutive frame pairs of the angle of ``R_gt_rel^T R_est_rel``, degrees
  (``eval.trajectory_metrics.rpe``).
The tests' thresholds are about 2× the values measured when the front ends were written (see each
test); a wrong pose convention or a broken scale chain gives metres to tens of metres of ATE.
"""

from __future__ import annotations

import numpy as np

from baselines.opencv_vo import KltFrontEnd, OrbFrontEnd
from eval.alignment import fit_alignment
from eval.trajectory_metrics import ate_rmse, rpe

FRONT_ENDS = {"orb": OrbFrontEnd, "klt": KltFrontEnd}


def ate_sim3_m(poses: np.ndarray, gt: np.ndarray) -> float:
    """ATE RMSE (m) after Sim(3) Umeyama alignment (eval's 7dof mode, evo's Umeyama and APE)."""
    alignment = fit_alignment(gt[:, :3, 3], poses[:, :3, 3], "7dof")
    return ate_rmse(gt, alignment.apply(poses))


def mean_rotation_error_deg(poses: np.ndarray, gt: np.ndarray) -> float:
    """Mean angle (°) of the relative rotation error of consecutive frames (eval's RPE)."""
    return rpe(gt, poses).rot_deg


def path_length_m(gt: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(gt[:, :3, 3], axis=0), axis=1).sum())


def run_on(name: str, frames, **options):
    """Run front end ``name`` on a list of frames: (RunResult, N×4×4 ground truth)."""
    frontend = FRONT_ENDS[name](**options)
    result = frontend.run(frames)
    gt = np.stack([f.T_world_cam for f in frames])
    return result, gt
