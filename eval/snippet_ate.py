"""Snippet ATE of the SfMLearner pose table (the paper's Table "ego-motion on KITTI 09/10").

For one window of N consecutive frames (reference: ClementPinard/SfmLearner-Pytorch ``test_pose.py``,
``compute_pose_error``, with the window re-basing of ``kitti_eval/pose_evaluation_utils.py``):

1. re-base ground truth and estimate on the window's first frame (``inv(T_0) @ T_k``);
2. fit one uncentred least-squares scale ``s = Σ p_gt·p_est / Σ p_est·p_est`` over the N positions;
3. ``ATE = sqrt(Σ_k ‖p_gt,k − s·p_est,k‖²) / N``, the identity first frame counted in N.

The table reports the mean and the population standard deviation over every window of N
consecutive frames (N = 5 and N = 3), here in float64 (SfmLearner accumulates in float32, which
moves the 4th significant digit at most). Windows are taken from a trajectory (every run of N
consecutive frame indices the estimate has) or from per-window predictions (a PoseNet predicts the
N poses of a window directly).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["SnippetATE", "window_ate", "window_ates", "snippet_ate", "snippet_ate_from_windows", "window_starts"]


@dataclass(frozen=True)
class SnippetATE:
    n: int  # frames per window
    mean: float
    std: float  # population std (ddof=0)
    num_windows: int


def window_ate(gt_window: np.ndarray, est_window: np.ndarray) -> float:
    """Snippet ATE (m) of one window (SfmLearner ``compute_pose_error``'s ATE): N×4×4 ground truth and
    estimate ``T_world_cam`` in any world frames."""
    return float(window_ates(np.asarray(gt_window)[None], np.asarray(est_window)[None])[0])


def window_ates(gt_windows: np.ndarray, est_windows: np.ndarray) -> np.ndarray:
    """(W,) snippet ATE of W windows, W×N×4×4 each (steps 1-3 of the module docstring), in one batch."""
    def rebased(w):  # positions in each window's first camera, W×N×3
        w = np.asarray(w, dtype=np.float64)
        return (np.linalg.inv(w[:, :1]) @ w)[..., :3, 3]

    p_gt, p_est = rebased(gt_windows), rebased(est_windows)
    den = np.sum(p_est * p_est, axis=(1, 2))
    # A window the estimate did not move in gets s = 0 (ATE = ‖p_gt‖/N), not a division by zero.
    s = np.divide(np.sum(p_gt * p_est, axis=(1, 2)), den, out=np.zeros_like(den), where=den > 0.0)
    return np.sqrt(np.sum((p_gt - s[:, None, None] * p_est) ** 2, axis=(1, 2))) / p_gt.shape[1]


def window_starts(frame_index: np.ndarray, n: int) -> np.ndarray:
    """Positions k into ``frame_index`` such that frames ``k..k+n-1`` are n consecutive frame indices."""
    idx = np.asarray(frame_index, dtype=np.int64)
    if len(idx) < n:
        return np.zeros(0, dtype=np.int64)
    span = idx[n - 1:] - idx[: len(idx) - n + 1]
    return np.nonzero(span == n - 1)[0]  # strictly increasing indices: span n-1 ⇔ no gap


def _summary(errors: list[float], n: int) -> SnippetATE | None:
    if not errors:
        return None
    e = np.asarray(errors, dtype=np.float64)
    return SnippetATE(n, float(np.mean(e)), float(np.std(e)), len(e))


def snippet_ate(gt_poses: np.ndarray, est_poses: np.ndarray, n: int,
                frame_index: np.ndarray | None = None) -> SnippetATE | None:
    """Snippet ATE over every window of ``n`` consecutive frames of a trajectory; None if there is none.

    Args:
        gt_poses, est_poses: M×4×4 ``T_world_cam`` at the same M frames (no alignment needed: each
            window is re-based and scaled on its own).
        n: frames per window (5 or 3 in the paper's table).
        frame_index: M increasing frame indices (default ``0..M-1``); windows never span a missing frame.
    """
    gt = np.asarray(gt_poses, dtype=np.float64)
    est = np.asarray(est_poses, dtype=np.float64)
    starts = window_starts(np.arange(len(gt)) if frame_index is None else frame_index, n)
    if len(starts) == 0:
        return None
    rows = starts[:, None] + np.arange(n)[None]  # W×n, all windows at once (1591 frames: 0.29 s one by one)
    return _summary(list(window_ates(gt[rows], est[rows])), n)


def snippet_ate_from_windows(gt_windows: np.ndarray, est_windows: np.ndarray) -> SnippetATE | None:
    """Snippet ATE from per-window predictions: W×N×4×4 estimate (each window in its own frame,
    e.g. PoseNet outputs relative to the first frame) against the W×N×4×4 ground truth of the
    same frames."""
    gt_w = np.asarray(gt_windows, dtype=np.float64)
    est_w = np.asarray(est_windows, dtype=np.float64)
    if gt_w.shape != est_w.shape or gt_w.ndim != 4 or gt_w.shape[-2:] != (4, 4):
        raise ValueError(f"windows must be W×N×4×4 of one shape, got {gt_w.shape} and {est_w.shape}")
    if len(gt_w) == 0:
        return None
    return _summary(list(window_ates(gt_w, est_w)), gt_w.shape[1])
