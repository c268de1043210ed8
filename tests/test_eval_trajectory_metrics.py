"""ATE and RPE against evo's own stored reference results and known answers."""

import json
import zipfile

import numpy as np
import pytest
from evo.core import metrics
from evo.core.trajectory import PosePath3D

from eval.alignment import fit_alignment, rebase_on
from eval.config import TrajectoryMetricsConfig
from eval.evaluate import evaluate_trajectory
from eval.trajectory_files import match_files, read_for_eval
from eval.trajectory_metrics import ate_rmse, consecutive_pairs, rpe
from vo_core.pose import make_pose, so3_exp


def _evo_stats(zip_path):
    with zipfile.ZipFile(zip_path) as z:
        name = next(n for n in z.namelist() if n.endswith("stats.json"))
        return json.loads(z.read(name))


def _evaluate(gt_path, est_path, align):
    m = match_files(read_for_eval(gt_path, role="ground truth"), read_for_eval(est_path))
    return evaluate_trajectory(m, TrajectoryMetricsConfig(align=align))


@pytest.mark.parametrize("est, archive, published", [("KITTI_00_ORB.txt", "orb_ape.zip", 1.303450),
                                                     ("KITTI_00_SPTAM.txt", "sptam_ape.zip", 3.738488)])
def test_ape_se3_reproduces_evo_reference_archives(shared_data, est, archive, published):
    d = shared_data / "evo_testdata"
    stored = _evo_stats(d / "res_files" / archive)["rmse"]
    assert round(stored, 6) == published  # the archive is the number PROVENANCE.md quotes
    ev = _evaluate(d / "KITTI_00_gt.txt", d / est, "6dof")
    assert round(ev.ate_rmse_m, 6) == round(stored, 6)
    assert ev.frames_evaluated == 4541 and ev.frames_missing == 0


def test_ape_tum_fr2_desk_with_timestamp_association(shared_data):
    d = shared_data / "evo_testdata"
    ev = _evaluate(d / "fr2_desk_groundtruth.txt", d / "fr2_desk_ORB.txt", "6dof")
    assert round(ev.ate_rmse_m, 6) == 0.008119  # evo doc/performance.md: evo_ape tum ... --align
    # fr2_desk is an 18 m indoor loop: no 100 m devkit segment exists, and the output says so.
    assert ev.t_err_pct is None and ev.r_err_deg_per_100m is None
    assert "18.7 m" in ev.not_computed["t_err_pct"] and "100 m" in ev.not_computed["t_err_pct"]


def test_ape_sim3_fr1_xyz_monocular_keyframes(shared_data):
    d = shared_data / "evo_testdata"
    ev = _evaluate(d / "freiburg1_xyz-groundtruth.txt", d / "freiburg1_xyz-ORB_kf_mono.txt", "7dof")
    assert round(ev.ate_rmse_m, 6) == 0.009755  # evo_ape tum ... -as, re-run with evo 1.38.1 (PROVENANCE.md)


def test_rpe_is_the_mean_of_evo_rpe_translation_over_consecutive_frames(shared_data):
    d = shared_data / "evo_testdata"
    gt = read_for_eval(d / "KITTI_00_gt.txt").traj
    est = read_for_eval(d / "KITTI_00_ORB.txt").traj
    G, E = np.stack(gt.poses_se3), np.stack(est.poses_se3)
    al = fit_alignment(G[:, :3, 3], E[:, :3, 3], "6dof")
    Ea = al.apply(E)
    ref = metrics.RPE(metrics.PoseRelation.translation_part, delta=1, delta_unit=metrics.Unit.frames)
    ref.process_data((PosePath3D(poses_se3=list(G)), PosePath3D(poses_se3=list(Ea))))
    r = rpe(G, Ea)
    assert r.num_pairs == 4540
    assert r.trans_m == pytest.approx(ref.get_statistic(metrics.StatisticsType.mean), rel=1e-6)
    assert r.trans_m < ref.get_statistic(metrics.StatisticsType.rmse)  # mean, not RMSE


def _curvy(n=60):
    poses = []
    for k in range(n):
        yaw = 0.02 * k
        poses.append(make_pose(so3_exp([0.0, yaw, 0.0]), [5 * np.sin(0.05 * k), 0.1 * np.sin(0.3 * k), 1.0 * k]))
    return np.stack(poses)


def test_rpe_known_step_error():
    gt = _curvy()
    delta = make_pose(so3_exp(np.radians([0.0, 0.0, 1.0])), [0.1, 0.0, 0.0])
    est = [gt[0]]
    for k in range(1, len(gt)):
        est.append(est[-1] @ np.linalg.inv(gt[k - 1]) @ gt[k] @ delta)  # every step off by delta
    r = rpe(gt, np.stack(est))
    assert r.trans_m == pytest.approx(0.1, abs=1e-9)
    assert r.rot_deg == pytest.approx(1.0, abs=1e-9)


def test_rpe_skips_pairs_across_missing_frames():
    assert consecutive_pairs(np.array([0, 1, 2, 5, 6, 9])).tolist() == [[0, 1], [1, 2], [3, 4]]
    gt = _curvy(10)
    est = gt.copy()
    est[5:, :3, 3] += 3.0  # a jump across the gap 2 -> 5 only
    keep = np.array([0, 1, 2, 5, 6, 7])
    r = rpe(gt[keep], est[keep], keep)
    assert r.num_pairs == 4 and r.trans_m == pytest.approx(0.0, abs=1e-9)


def test_rpe_rotation_robust_to_non_orthonormal_rotations():
    gt = _curvy(20)
    est = gt.copy()
    est[:, :3, :3] *= 1.0 + 2e-6  # as in files printed with 6 digits
    with pytest.raises(Exception):  # evo's so3_log refuses such matrices
        metrics.RPE(metrics.PoseRelation.rotation_angle_deg).process_data(
            (PosePath3D(poses_se3=list(gt)), PosePath3D(poses_se3=list(est))))
    r = rpe(gt, est)
    assert np.isfinite(r.rot_deg) and r.rot_deg < 1e-3


def test_ate_of_a_known_offset():
    gt = _curvy(30)
    est = gt.copy()
    est[:, :3, 3] += [0.3, 0.4, 0.0]
    assert ate_rmse(gt, est) == pytest.approx(0.5, abs=1e-12)
    est[::2, :3, 3] = gt[::2, :3, 3]  # half the frames exact: RMSE = sqrt(0.25/2)
    assert ate_rmse(gt, est) == pytest.approx(np.sqrt(0.125), abs=1e-12)


def test_rebasing_keeps_evo_se3_reference_exact(shared_data):
    # KITTI 00's first GT pose has R[2,2] = 0.9999999; a general-inverse re-basing would move the result.
    d = shared_data / "evo_testdata"
    G = np.stack(read_for_eval(d / "KITTI_00_gt.txt").traj.poses_se3)
    E = np.stack(read_for_eval(d / "KITTI_00_ORB.txt").traj.poses_se3)
    raw = ate_rmse(G, fit_alignment(G[:, :3, 3], E[:, :3, 3], "6dof").apply(E))
    Gr, Er = rebase_on(G, 0), rebase_on(E, 0)
    reb = ate_rmse(Gr, fit_alignment(Gr[:, :3, 3], Er[:, :3, 3], "6dof").apply(Er))
    assert reb == pytest.approx(raw, rel=1e-12)
