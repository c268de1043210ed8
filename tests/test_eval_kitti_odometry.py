"""KITTI devkit drift on the full-length real trajectories of kitti_odom_gt, against a direct loop."""

import numpy as np
import pytest

from eval.config import TrajectoryMetricsConfig
from eval.evaluate import evaluate_trajectory
from eval.kitti_odometry import devkit_errors, last_frame_from_segment_length, trajectory_distances
from eval.trajectory_files import match_files, read_for_eval

PEERS = ["kitti-odom-eval_example_0", "kitti-odom-eval_example_1", "LongruiDong_myloam_kitti", "LongruiDong_IMLS"]


def _load(path):
    """KITTI file → {frame: 4×4}, read here without the project's readers."""
    out = {}
    for n, line in enumerate(open(path)):
        v = [float(x) for x in line.split()]
        if not v:
            continue
        idx, vals = (int(v[0]), v[1:]) if len(v) == 13 else (n, v)
        T = np.eye(4)
        T[:3, :4] = np.reshape(vals, (3, 4))
        out[idx] = T
    return out


def _direct_devkit(gt: dict, est: dict):
    """The devkit definition written out as plain loops (independent of eval.kitti_odometry)."""
    frames = sorted(gt)
    dist = [0.0]
    for a, b in zip(frames[:-1], frames[1:]):
        dist.append(dist[-1] + float(np.linalg.norm(gt[b][:3, 3] - gt[a][:3, 3])))
    t_errs, r_errs = [], []
    for first in range(0, len(frames), 10):
        for length in (100, 200, 300, 400, 500, 600, 700, 800):
            last = next((i for i in range(first, len(dist)) if dist[i] > dist[first] + length), None)
            if last is None or first not in est or last not in est:
                continue
            d_gt = np.linalg.inv(gt[first]) @ gt[last]
            d_est = np.linalg.inv(est[first]) @ est[last]
            E = np.linalg.inv(d_est) @ d_gt
            t_errs.append(np.linalg.norm(E[:3, 3]) / length)
            c = min(1.0, max(-1.0, (E[0, 0] + E[1, 1] + E[2, 2] - 1.0) / 2.0))
            r_errs.append(np.arccos(c) / length)
    return 100.0 * np.mean(t_errs), np.degrees(np.mean(r_errs)) * 100.0, len(t_errs)


@pytest.mark.parametrize("seq", ["09", "10"])
@pytest.mark.parametrize("peer", PEERS)
def test_devkit_matches_direct_loop_on_peer_results(shared_data, peer, seq):
    d = shared_data / "kitti_odom_gt"
    gt, est = _load(d / "poses" / f"{seq}.txt"), _load(d / "peer_results" / peer / f"{seq}.txt")
    t_ref, r_ref, n_ref = _direct_devkit(gt, est)
    G = np.stack([gt[k] for k in sorted(gt)])
    grid = np.full_like(G, np.nan)
    for k, T in est.items():
        grid[k] = T
    res = devkit_errors(G, grid)
    assert res.num_segments == n_ref > 400
    assert res.t_err_pct == pytest.approx(t_ref, rel=1e-9)
    assert res.r_err_deg_per_100m == pytest.approx(r_ref, rel=1e-9)
    assert sum(c for _, _, c in res.per_length.values()) == n_ref
    assert set(res.per_length) <= {100.0 * k for k in range(1, 9)}


# PROVENANCE.md's sanity figures (2 decimals, no alignment) for the metric-scale peers.
SANITY = {("kitti-odom-eval_example_1", "09"): (2.61, 0.29), ("kitti-odom-eval_example_1", "10"): (2.29, 0.37),
          ("LongruiDong_myloam_kitti", "09"): (0.98, 0.29), ("LongruiDong_myloam_kitti", "10"): (1.46, 0.58),
          ("LongruiDong_IMLS", "09"): (0.55, 0.12), ("LongruiDong_IMLS", "10"): (0.53, 0.17)}


@pytest.mark.parametrize("peer, seq", sorted(SANITY))
def test_devkit_in_provenance_sanity_range(shared_data, peer, seq):
    d = shared_data / "kitti_odom_gt"
    m = match_files(read_for_eval(d / "poses" / f"{seq}.txt"), read_for_eval(d / "peer_results" / peer / f"{seq}.txt"))
    ev = evaluate_trajectory(m, TrajectoryMetricsConfig(align="none"))
    assert (round(ev.t_err_pct, 2), round(ev.r_err_deg_per_100m, 2)) == SANITY[(peer, seq)]


def test_identical_trajectories_give_zero(shared_data):
    d = shared_data / "kitti_odom_gt" / "poses" / "10.txt"
    ev = evaluate_trajectory(match_files(read_for_eval(d), read_for_eval(d)), TrajectoryMetricsConfig(align="none"))
    assert ev.t_err_pct == pytest.approx(0.0, abs=1e-9)
    assert ev.r_err_deg_per_100m == pytest.approx(0.0, abs=1e-4)  # arccos near 1 on 1e-7-orthonormal files
    assert ev.ate_rmse_m == pytest.approx(0.0, abs=1e-9)


def test_scaled_trajectory_same_under_7dof_large_under_none(shared_data, tmp_path):
    d = shared_data / "kitti_odom_gt"
    gt = read_for_eval(d / "poses" / "10.txt")
    est_path = d / "peer_results" / "kitti-odom-eval_example_1" / "10.txt"
    M = np.loadtxt(est_path)
    M[:, [3, 7, 11]] *= 2.0
    np.savetxt(tmp_path / "x2.txt", M)
    base = evaluate_trajectory(match_files(gt, read_for_eval(est_path)), TrajectoryMetricsConfig(align="7dof"))
    for align, check in (("7dof", lambda v: v == pytest.approx(base.t_err_pct, rel=1e-9)), ("none", lambda v: v > 50.0)):
        ev = evaluate_trajectory(match_files(gt, read_for_eval(tmp_path / "x2.txt")), TrajectoryMetricsConfig(align=align))
        assert check(ev.t_err_pct), (align, ev.t_err_pct)
        assert ev.r_err_deg_per_100m == pytest.approx(base.r_err_deg_per_100m, rel=1e-9)  # rotations untouched


def test_segment_ends_strictly_beyond_the_length():
    p = np.zeros((300, 3))
    p[:, 2] = np.arange(300)  # 1 m per frame, exact in float64
    dist = trajectory_distances(p)
    assert dist[100] == 100.0
    assert last_frame_from_segment_length(dist, 0, 100.0) == 101  # 100 m is not *beyond* 100 m
    assert last_frame_from_segment_length(dist, 10, 100.0) == 111
    assert last_frame_from_segment_length(dist, 250, 100.0) == -1


def test_missing_segment_ends_are_skipped_not_moved():
    n = 250
    G = np.tile(np.eye(4), (n, 1, 1))
    G[:, 2, 3] = np.arange(n)
    est = G.copy()
    est[:, 2, 3] *= 1.1  # 10 % too long everywhere
    full = devkit_errors(G, est)
    # A segment of length L spans L + 1 m (its end is the first frame strictly beyond L), so its
    # error is 0.1·(L + 1)/L: 10.1 % at 100 m, 10.05 % at 200 m. Starts 0..140 fit 100 m, 0..40 fit 200 m.
    assert full.num_segments == 20 and full.per_length[200.0][2] == 5
    assert full.per_length[100.0][0] == pytest.approx(10.1, rel=1e-12)
    assert full.t_err_pct == pytest.approx((15 * 10.1 + 5 * 10.05) / 20, rel=1e-12)
    holed = est.copy()
    holed[101] = np.nan  # the end of the 100 m segment from frame 0
    res = devkit_errors(G, holed)
    assert res.num_segments == 19 and res.t_err_pct == pytest.approx((14 * 10.1 + 5 * 10.05) / 19, rel=1e-12)


def test_shorter_than_100m_gives_none_and_a_reason():
    G = np.tile(np.eye(4), (60, 1, 1))
    G[:, 2, 3] = np.arange(60)
    assert devkit_errors(G, G.copy()) is None
    from eval.matching import match_by_frame_index
    from vo_core.trajectory import from_poses

    ev = evaluate_trajectory(match_by_frame_index(from_poses(G), from_poses(G)), TrajectoryMetricsConfig(align="scale"))
    assert ev.t_err_pct is None and "59.0 m" in ev.not_computed["t_err_pct"]
    assert ev.ate_rmse_m == pytest.approx(0.0, abs=1e-12)  # the rest is still computed
