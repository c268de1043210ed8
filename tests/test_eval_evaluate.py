"""One estimate, every metric: the JSON record, n/a reasons, missing frames, per-window predictions."""

import numpy as np
import pytest

from eval.config import TrajectoryMetricsConfig
from eval.evaluate import METRIC_KEYS, evaluate_trajectory, protocol_sentence
from eval.matching import match_by_frame_index
from eval.snippet_ate import snippet_ate
from eval.trajectory_files import match_files, read_for_eval
from vo_core.errors import InputError
from vo_core.trajectory import from_poses
from support import turning_drive


def _loop(n=400):
    """A 1.5 m/frame drive with turns: 600 m of path, so 100-500 m segments exist."""
    return turning_drive(n, 0.012, 0.02, [0.0, 0.0, 1.5])


def test_json_record_has_exactly_the_issue_keys(shared_data):
    d = shared_data / "kitti_odom_gt"
    m = match_files(read_for_eval(d / "poses" / "09.txt"), read_for_eval(d / "peer_results" / "LongruiDong_IMLS" / "09.txt"))
    rec = evaluate_trajectory(m, TrajectoryMetricsConfig(align="6dof")).to_json()
    assert list(rec) == METRIC_KEYS
    assert rec["align"] == "6dof" and rec["frames_evaluated"] == 1591 and rec["frames_missing"] == 0
    assert all(isinstance(rec[k], float) for k in METRIC_KEYS[:9])
    for phrase in ("devkit", "100-800 m", "every 10 frames", "SE(3) Umeyama", "RMSE", "mean over consecutive",
                   "SfMLearner", "population std", "never interpolated"):
        assert phrase in rec["protocol"], phrase


def test_estimate_starting_late_with_a_gap():
    gt = _loop()
    keep = np.r_[7:200, 230:400]  # starts at frame 7, 30 frames lost in the middle
    est = gt[keep].copy()
    est[:, :3, 3] *= 0.25  # monocular scale
    ev = evaluate_trajectory(match_by_frame_index(from_poses(gt), from_poses(est, frame_indices=keep)),
                             TrajectoryMetricsConfig(align="7dof"))
    assert ev.frames_missing == 7 + 30 and ev.frames_evaluated == len(keep)
    assert ev.t_err_pct == pytest.approx(0.0, abs=1e-9) and ev.ate_rmse_m == pytest.approx(0.0, abs=1e-9)
    assert ev.gt_rebased[7] == pytest.approx(np.eye(4), abs=1e-12)  # both re-based on frame 7
    # segments from frame 0 (not in the estimate) and those ending in the gap are skipped
    starts = set(ev.devkit.segments.first_frame.tolist())
    assert 0 not in starts and 10 in starts
    assert not np.isin(ev.devkit.segments.last_frame, np.arange(200, 230)).any()
    assert ev.snippets[5].num_windows == (193 - 4) + (170 - 4)


def test_degenerate_alignment_still_gives_snippet_ate():
    gt = np.tile(np.eye(4), (50, 1, 1))
    gt[:, 2, 3] = np.arange(50.0)  # a straight line: Sim(3) Umeyama is degenerate
    ev = evaluate_trajectory(match_by_frame_index(from_poses(gt), from_poses(gt)), TrajectoryMetricsConfig(align="7dof"))
    assert ev.ate_rmse_m is None and "line" in ev.not_computed["ate_rmse_m"]
    assert ev.snippets[5].mean == pytest.approx(0.0, abs=1e-12)
    assert ev.anything_computed
    assert "not computed" in protocol_sentence(ev)


def test_too_few_frames_is_an_input_error():
    gt = _loop(10)
    with pytest.raises(InputError, match="nothing was computed"):
        evaluate_trajectory(match_by_frame_index(from_poses(gt), from_poses(gt[:1])))


def test_per_window_predictions_replace_trajectory_windows():
    gt = _loop(60)
    est = gt.copy()
    est[:, :3, 3] += 0.02 * np.cos(np.arange(60))[:, None]
    m = match_by_frame_index(from_poses(gt), from_poses(est))
    starts = np.arange(0, 56)
    wins = np.stack([np.linalg.inv(gt[s])[None] @ gt[s:s + 5] for s in starts])  # perfect PoseNet windows
    ev = evaluate_trajectory(m, TrajectoryMetricsConfig(), pose_windows={5: (starts, wins)})
    assert ev.snippets[5].mean == pytest.approx(0.0, abs=1e-12) and ev.snippets[5].num_windows == 56
    assert ev.snippets[3].mean == pytest.approx(snippet_ate(gt, est, 3).mean, rel=1e-12)  # from the trajectory
    assert "per-window predictions" in protocol_sentence(ev)
