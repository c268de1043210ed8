"""SfMLearner snippet ATE on synthetic windows with known answers."""

import numpy as np
import pytest

from eval.snippet_ate import snippet_ate, snippet_ate_from_windows, window_ate, window_starts
from vo_core.pose import make_pose, so3_exp


def _straight(n, start=0.0):
    P = np.tile(np.eye(4), (n, 1, 1))
    P[:, 2, 3] = start + np.arange(n)
    return P


def _drive(n=40):
    return np.stack([make_pose(so3_exp([0.0, 0.03 * k, 0.0]), [np.sin(0.1 * k), 0.0, 1.2 * k]) for k in range(n)])


def test_perfect_and_scaled_estimates_give_zero():
    gt = _drive()
    assert snippet_ate(gt, gt, 5).mean == pytest.approx(0.0, abs=1e-14)
    scaled = gt.copy()
    scaled[:, :3, 3] *= 3.0
    res = snippet_ate(gt, scaled, 5)
    assert res.mean == pytest.approx(0.0, abs=1e-12) and res.std == pytest.approx(0.0, abs=1e-12)
    assert res.num_windows == len(gt) - 4


def test_known_perturbation():
    gt = _straight(5)  # positions (0, 0, k)
    est = gt.copy()
    d = 0.3
    est[4, 0, 3] += d  # last frame off sideways
    # s = Σ gt·est / Σ est·est = 30 / (30 + d²); Σ‖gt − s·est‖² = (1 − s)²·30 + s²·d²; ATE = sqrt(.)/5
    s = 30.0 / (30.0 + d * d)
    expected = np.sqrt((1 - s) ** 2 * 30.0 + s * s * d * d) / 5.0
    assert window_ate(gt, est) == pytest.approx(expected, rel=1e-12)
    assert expected == pytest.approx(0.05991, abs=1e-5)


def test_windows_are_rebased_on_their_first_frame():
    gt = _straight(5)
    est = gt.copy()
    est[4, 0, 3] += 0.3
    W1 = make_pose(so3_exp([0.2, 0.5, -0.1]), [70.0, -3.0, 200.0])  # other world frames
    W2 = make_pose(so3_exp([-0.3, 0.1, 0.4]), [-5.0, 1.0, 9.0])
    assert window_ate(W1[None] @ gt, W2[None] @ est) == pytest.approx(window_ate(gt, est), rel=1e-10)


def test_mean_and_population_std_over_all_windows():
    gt = _straight(12)
    est = gt.copy()
    est[6, 0, 3] += 0.5  # frame 6 is in the 3-windows starting at 4, 5, 6
    res = snippet_ate(gt, est, 3)
    per = [window_ate(gt[k:k + 3], est[k:k + 3]) for k in range(10)]
    assert res.num_windows == 10
    assert sum(p > 0 for p in per) == 3
    assert res.mean == pytest.approx(np.mean(per), rel=1e-14)
    assert res.std == pytest.approx(np.sqrt(np.mean((np.array(per) - np.mean(per)) ** 2)), rel=1e-12)


def test_windows_never_span_missing_frames():
    idx = np.array([0, 1, 2, 3, 4, 6, 7, 8, 9, 10, 11])
    assert window_starts(idx, 5).tolist() == [0, 5, 6]
    assert window_starts(idx, 3).tolist() == [0, 1, 2, 5, 6, 7, 8]
    gt = _straight(12)[idx]
    assert snippet_ate(gt, gt, 5, idx).num_windows == 3
    assert snippet_ate(gt[:4], gt[:4], 5) is None


def test_per_window_predictions_equal_trajectory_windows():
    gt = _drive(20)
    est = gt.copy()
    est[:, :3, 3] += 0.05 * np.sin(np.arange(20))[:, None]
    windows = np.stack([np.linalg.inv(est[k])[None] @ est[k:k + 5] for k in range(16)])  # T_first_cam
    gt_w = np.stack([gt[k:k + 5] for k in range(16)])
    a, b = snippet_ate(gt, est, 5), snippet_ate_from_windows(gt_w, windows)
    assert a.mean == pytest.approx(b.mean, rel=1e-12) and a.std == pytest.approx(b.std, rel=1e-10)
    with pytest.raises(ValueError):
        snippet_ate_from_windows(gt_w, windows[:, :3])


def test_batched_window_ates_equal_the_one_by_one_window_ate():
    from eval.snippet_ate import window_ate, window_ates
    from vo_core.pose import make_pose, so3_exp

    rng = np.random.default_rng(5)
    gt = np.stack([make_pose(so3_exp(rng.normal(scale=0.3, size=3)), rng.normal(size=3)) for _ in range(40)])
    est = gt.copy()
    est[:, :3, 3] = 0.7 * est[:, :3, 3] + rng.normal(scale=0.05, size=(40, 3))
    est[10:15, :3, 3] = est[10, :3, 3]  # a window the estimate did not move in (scale 0)
    windows = np.stack([np.arange(k, k + 5) for k in range(36)])

    def one_window(g, e):  # SfmLearner's compute_pose_error, written out one window at a time
        p_g = np.stack([(np.linalg.inv(g[0]) @ T)[:3, 3] for T in g])
        p_e = np.stack([(np.linalg.inv(e[0]) @ T)[:3, 3] for T in e])
        den = np.sum(p_e * p_e)
        s = np.sum(p_g * p_e) / den if den > 0 else 0.0
        return np.sqrt(np.sum((p_g - s * p_e) ** 2)) / len(p_g)

    expected = [one_window(gt[w], est[w]) for w in windows]
    assert np.allclose(window_ates(gt[windows], est[windows]), expected, rtol=1e-12, atol=1e-15)
    assert np.allclose([window_ate(gt[w], est[w]) for w in windows], expected, rtol=1e-12, atol=1e-15)
