"""Pairing estimate and ground truth by frame index and by timestamp, never interpolating."""

import numpy as np
import pytest

from eval.matching import match_by_frame_index, match_by_timestamp
from vo_core.errors import InputError
from vo_core.trajectory import from_poses


def _poses(n):
    P = np.tile(np.eye(4), (n, 1, 1))
    P[:, 2, 3] = np.arange(n)
    return P


def test_frame_index_pairing_counts_missing_frames():
    gt = from_poses(_poses(10))
    idx = np.array([7, 2, 3, 4, 8])  # unsorted, frames 0, 1, 5, 6, 9 missing
    est = from_poses(_poses(10)[idx], frame_indices=idx)
    m = match_by_frame_index(gt, est)
    assert m.grid_index.tolist() == [2, 3, 4, 7, 8]
    assert m.frames_missing == 5 and m.num_present == 5
    assert np.allclose(m.est_poses[:, 2, 3], [2, 3, 4, 7, 8])
    grid = m.est_on_grid()
    assert np.isnan(grid[[0, 1, 5, 6, 9]]).all() and np.allclose(grid[2], m.est_poses[0])


def test_frame_index_errors():
    gt = from_poses(_poses(5))
    with pytest.raises(InputError, match="frame 7"):
        match_by_frame_index(gt, from_poses(_poses(2), frame_indices=[1, 7]))
    with pytest.raises(InputError, match="twice"):
        match_by_frame_index(gt, from_poses(_poses(2), frame_indices=[1, 1]))


def test_timestamp_pairing_within_max_diff():
    gt = from_poses(_poses(100), timestamps=np.arange(100) * 0.01)  # 100 Hz
    ts = np.array([0.101, 0.304, 0.5, 0.9951, 2.5])  # 2.5 s is past the ground truth
    est = from_poses(_poses(5), timestamps=ts)
    m = match_by_timestamp(gt, est, max_diff=0.01)
    assert m.frame_numbers.tolist() == [10, 30, 50, 100 - 1]
    assert m.num_present == 4 and m.frames_missing == 1
    assert np.allclose(m.gt_poses[:, 2, 3], [10, 30, 50, 99])
    with pytest.raises(InputError, match="no estimate timestamp"):
        match_by_timestamp(gt, from_poses(_poses(2), timestamps=[50.0, 51.0]))
