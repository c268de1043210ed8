"""Pairing an estimate with ground truth, without interpolation.

Two ways, both returning :class:`MatchedTrajectories` (ground truth on its frame grid, the estimate
at the grid frames it has):

* by frame index (KITTI files, ``vo-eval`` suites): the estimate's ``meta["frame_index"]`` (see
  :mod:`vo_core.trajectory`) names the ground-truth frame of each pose; frames the estimate lacks are
  counted as missing and never filled in;
* by timestamp (TUM files): evo's nearest-timestamp association within ``max_diff`` seconds
  (``evo.core.sync.matching_time_indices``, searched from the shorter trajectory as
  ``evo.core.sync.associate_trajectories`` does); the associated pairs become the frame grid.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from evo.core.sync import matching_time_indices

from vo_core import trajectory as tr
from vo_core.errors import InputError

__all__ = ["MatchedTrajectories", "match_by_frame_index", "match_by_timestamp"]


@dataclass(frozen=True)
class MatchedTrajectories:
    """Ground truth on its frame grid and the estimate at some of the grid's frames.

    Attributes:
        gt_poses: N×4×4 ``T_world_cam`` of the ground-truth frame grid.
        est_poses: M×4×4 ``T_world_cam`` of the estimate, in grid order.
        grid_index: M strictly increasing positions in the grid of the estimate's poses.
        frame_numbers: N source frame indices of the grid (for reports).
        frames_missing: frames that could not be evaluated (see ``missing_definition``).
        missing_definition: what ``frames_missing`` counts, for the printed protocol.
    """

    gt_poses: np.ndarray
    est_poses: np.ndarray
    grid_index: np.ndarray
    frame_numbers: np.ndarray
    frames_missing: int
    missing_definition: str

    @property
    def num_grid(self) -> int:
        return len(self.gt_poses)

    @property
    def num_present(self) -> int:
        return len(self.est_poses)

    @property
    def present(self) -> np.ndarray:
        """N bool: the grid frames the estimate has."""
        mask = np.zeros(self.num_grid, dtype=bool)
        mask[self.grid_index] = True
        return mask

    def est_on_grid(self, est_poses: np.ndarray | None = None) -> np.ndarray:
        """N×4×4 estimate on the grid, NaN where it has no pose (never interpolated)."""
        poses = self.est_poses if est_poses is None else est_poses
        out = np.full((self.num_grid, 4, 4), np.nan)
        out[self.grid_index] = poses
        return out


def _check_finite(poses: np.ndarray, what: str) -> None:
    bad = ~np.all(np.isfinite(poses), axis=(1, 2))
    if bad.any():
        raise InputError(f"{what} has {int(bad.sum())} NaN/inf pose(s) (first at pose {int(np.argmax(bad))}); "
                         "nothing was computed", "fix or drop the broken poses before evaluating")


def match_by_frame_index(gt_traj, est_traj) -> MatchedTrajectories:
    """Pair by ``meta["frame_index"]``; the ground truth's frames form the grid.

    Raises :class:`InputError` when the estimate names a frame the ground truth lacks or names a
    frame twice.
    """
    gt_poses = tr.poses_of(gt_traj)
    est_poses = tr.poses_of(est_traj)
    _check_finite(gt_poses, "the ground truth")
    _check_finite(est_poses, "the estimate")
    gt_idx = tr.frame_indices(gt_traj)
    est_idx = tr.frame_indices(est_traj)
    if len(np.unique(est_idx)) != len(est_idx):
        raise InputError("the estimate names some frame index twice; nothing was computed",
                         "write one pose per frame")
    pos = {int(i): k for k, i in enumerate(gt_idx)}
    unknown = [int(i) for i in est_idx if int(i) not in pos]
    if unknown:
        raise InputError(f"the estimate has frame {unknown[0]} (and {len(unknown) - 1} more) that the ground truth "
                         f"({len(gt_idx)} poses, frames {int(gt_idx.min())}..{int(gt_idx.max())}) does not have; "
                         "nothing was computed", "pass the ground truth of the same sequence")
    grid = np.array([pos[int(i)] for i in est_idx], dtype=np.int64)
    order = np.argsort(grid, kind="stable")
    return MatchedTrajectories(
        gt_poses=gt_poses, est_poses=est_poses[order], grid_index=grid[order], frame_numbers=gt_idx,
        frames_missing=len(gt_idx) - len(grid),
        missing_definition="ground-truth frames without an estimated pose")


def match_by_timestamp(gt_traj, est_traj, max_diff: float = 0.01) -> MatchedTrajectories:
    """Pair by nearest timestamp within ``max_diff`` s; the associated pairs form the grid.

    Ground truth is usually denser than the camera (TUM: 100 Hz against 30 Hz), so here
    ``frames_missing`` counts the *estimate* poses left without a ground-truth partner.
    """
    gt_poses = tr.poses_of(gt_traj)
    est_poses = tr.poses_of(est_traj)
    _check_finite(gt_poses, "the ground truth")
    _check_finite(est_poses, "the estimate")
    if est_traj.num_poses <= gt_traj.num_poses:
        i_est, i_gt = matching_time_indices(est_traj.timestamps, gt_traj.timestamps, max_diff)
    else:
        i_gt, i_est = matching_time_indices(gt_traj.timestamps, est_traj.timestamps, max_diff)
    i_gt, i_est = np.asarray(i_gt, dtype=np.int64), np.asarray(i_est, dtype=np.int64)
    if len(i_gt) == 0:
        raise InputError(f"no estimate timestamp is within {max_diff} s of a ground-truth timestamp; nothing was computed",
                         "check that both files use the same clock (seconds) or raise max_diff")
    order = np.argsort(i_gt, kind="stable")
    i_gt, i_est = i_gt[order], i_est[order]
    return MatchedTrajectories(
        gt_poses=gt_poses[i_gt], est_poses=est_poses[i_est], grid_index=np.arange(len(i_gt)),
        frame_numbers=i_gt, frames_missing=int(est_traj.num_poses - len(np.unique(i_est))),
        missing_definition=f"estimate poses with no ground-truth timestamp within {max_diff} s")
