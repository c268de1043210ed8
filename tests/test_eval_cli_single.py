"""vo-eval --gt/--est: rotations checked, unreadable and unwritable files refused before any work,
atomic JSON, --threads, --plot, the alignment in the JSON, and KITTI ground truth against a TUM estimate."""

import json
import os
import pathlib

import numpy as np
import pytest

from vo_app.cli.evaluate import main
from eval.trajectory_files import read_for_eval
from vo_core import trajectory as tr
from vo_core.errors import InputError
from vo_core.pose import make_pose, project_to_so3, so3_exp


@pytest.fixture
def gt09(shared_data):
    return shared_data / "kitti_odom_gt" / "poses" / "09.txt"


@pytest.fixture
def peer09(shared_data):
    return shared_data / "kitti_odom_gt" / "peer_results" / "kitti-odom-eval_example_1" / "09.txt"


def _one_error_line(capsys, *phrases):
    cap = capsys.readouterr()
    lines = [ln for ln in cap.err.splitlines() if ln.strip()]
    assert "Traceback" not in cap.err
    assert len(lines) == 1 and lines[0].startswith("vo-eval: error:"), lines
    for p in phrases:
        assert p in lines[0], (p, lines[0])
    return cap.out


def _drive(n=60):
    poses, T = [], np.eye(4)
    for k in range(n):
        poses.append(T.copy())
        T = T @ make_pose(so3_exp([0.0, 0.02, 0.0]), [0.1, 0.0, 1.0])
    return np.stack(poses)


def _write_kitti(path, poses):
    np.savetxt(path, np.asarray(poses)[:, :3, :4].reshape(len(poses), 12))
    return path


@pytest.mark.parametrize("broken, what", [
    (lambda R: 1.1 * R, "not a rotation"),
    (lambda R: R + np.array([[0, 0.2, 0], [0, 0, 0], [0, 0, 0]]), "not a rotation"),  # shear
    (lambda R: R @ np.diag([1.0, 1.0, -1.0]), "a reflection"),
    (lambda R: 0.0 * R, "all zeros"),
])
def test_kitti_rotation_blocks_that_are_not_rotations_are_refused_naming_file_and_line(tmp_path, capsys, broken,
                                                                                        what):
    P = _drive()
    gt = _write_kitti(tmp_path / "gt.txt", P)
    bad = P.copy()
    bad[17, :3, :3] = broken(bad[17, :3, :3])
    est = _write_kitti(tmp_path / "est.txt", bad)
    assert main(["--gt", str(gt), "--est", str(est)]) == 2
    out = _one_error_line(capsys, f"{est}:18:", what)
    assert "t_err" not in out  # no numbers printed
    assert main(["--gt", str(est), "--est", str(gt)]) == 2  # the same for a ground truth
    _one_error_line(capsys, f"{est}:18:")


def test_tum_quaternions_that_are_not_unit_are_refused(tmp_path, capsys, shared_data):
    src = shared_data / "evo_testdata" / "fr2_desk_ORB.txt"
    lines = src.read_text().splitlines()
    k = next(i for i, ln in enumerate(lines) if ln.strip() and not ln.startswith("#"))
    for q, norm in (("0 0 0 0", "norm 0"), ("0 0 0 2", "norm 2")):
        v = lines[k].split()
        bad = lines.copy()
        bad[k] = " ".join(v[:4]) + " " + q
        est = tmp_path / "e.txt"
        est.write_text("\n".join(bad) + "\n")
        assert main(["--gt", str(shared_data / "evo_testdata" / "fr2_desk_groundtruth.txt"), "--est", str(est)]) == 2
        _one_error_line(capsys, f"{est}:{k + 1}:", norm)


def test_real_files_still_load(shared_data):
    d = shared_data / "kitti_odom_gt"
    for p in sorted((d / "poses").glob("*.txt")) + sorted((d / "peer_results").glob("*/*.txt")):
        assert read_for_eval(p, role="ground truth" if p.parent.name == "poses" else "estimate").traj.num_poses > 200
    for name in ("KITTI_00_ORB.txt", "KITTI_00_SPTAM.txt", "fr2_desk_ORB.txt", "fr2_desk_groundtruth.txt",
                 "freiburg1_xyz-ORB_kf_mono.txt"):
        read_for_eval(shared_data / "evo_testdata" / name)
    with pytest.raises(InputError, match="not a rotation"):  # a 1 % scale is beyond the rounding of any file
        P = _drive(3)
        P[1, :3, :3] *= 1.01
        from eval.rotation_check import check_rotation_blocks
        check_rotation_blocks(P[:, :3, :3], [1, 2, 3], "f.txt")


def test_unreadable_gt_or_est_is_one_line(gt09, peer09, monkeypatch, capsys):
    real = pathlib.Path.read_text

    def deny(self, *a, **k):  # tests run as root, where chmod does not stop reads
        if self.name == "09.txt" and "peer_results" in str(self):
            raise PermissionError(13, "Permission denied")
        return real(self, *a, **k)

    monkeypatch.setattr(pathlib.Path, "read_text", deny)
    assert main(["--gt", str(gt09), "--est", str(peer09)]) == 2
    _one_error_line(capsys, "cannot read the estimate", str(peer09), "Permission denied")
    assert main(["--gt", str(peer09), "--est", str(gt09)]) == 2
    _one_error_line(capsys, "cannot read the ground truth")


def test_unwritable_json_is_refused_before_any_work(gt09, peer09, tmp_path, capsys, monkeypatch):
    afile = tmp_path / "a_file"
    afile.write_text("x")
    assert main(["--gt", str(gt09), "--est", str(peer09), "--json", str(afile / "m.json")]) == 2
    assert "t_err" not in _one_error_line(capsys, "is a file, not a folder")
    folder = tmp_path / "results"
    folder.mkdir()
    assert main(["--gt", str(gt09), "--est", str(peer09), "--json", str(folder)]) == 2
    assert "t_err" not in _one_error_line(capsys, "is a folder")
    assert sorted(os.listdir(tmp_path)) == ["a_file", "results"]  # no results.tmp left

    import tempfile
    real = tempfile.mkstemp

    def read_only(*a, dir=None, **k):  # a read-only folder, as root would not see it through chmod
        if dir is not None and pathlib.Path(dir) == folder:
            raise PermissionError(13, "Permission denied")
        return real(*a, dir=dir, **k)

    monkeypatch.setattr(tempfile, "mkstemp", read_only)
    assert main(["--gt", str(gt09), "--est", str(peer09), "--json", str(folder / "m.json")]) == 2
    assert "t_err" not in _one_error_line(capsys, "not writable", "Permission denied")


def test_json_write_failure_at_the_end_leaves_no_temporary_file(gt09, peer09, tmp_path, capsys, monkeypatch):
    def full_disk(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", full_disk)
    out = tmp_path / "m.json"
    assert main(["--gt", str(gt09), "--est", str(peer09), "--json", str(out)]) == 2
    _one_error_line(capsys, "cannot write --json", "No space left")
    assert os.listdir(tmp_path) == []


def test_threads_default_and_option_are_recorded(gt09, peer09, tmp_path, capsys, keep_threads):
    import torch

    from vo_core.threads import default_threads

    out = tmp_path / "m.json"
    assert main(["--gt", str(gt09), "--est", str(peer09), "--json", str(out)]) == 0
    assert json.loads(out.read_text())["threads"] == default_threads() == torch.get_num_threads()
    assert main(["--gt", str(gt09), "--est", str(peer09), "--json", str(out), "--threads", "3"]) == 0
    assert json.loads(out.read_text())["threads"] == 3 == torch.get_num_threads()
    assert main(["--gt", str(gt09), "--est", str(peer09), "--threads", "-1"]) == 2
    _one_error_line(capsys, "--threads -1")


def test_alignment_in_the_json_maps_the_estimate_file_onto_the_ground_truth(gt09, peer09, tmp_path):
    out = tmp_path / "m.json"
    assert main(["--gt", str(gt09), "--est", str(peer09), "--json", str(out)]) == 0
    rec = json.loads(out.read_text())
    al = rec["alignment"]["in_file_frames"]
    p_est = tr.poses_of(tr.read_kitti(peer09))[:, :3, 3]
    p_gt = tr.poses_of(tr.read_kitti(gt09))[:, :3, 3]
    mapped = al["scale"] * p_est @ np.array(al["rotation"]).T + np.array(al["translation"])
    ate = np.sqrt(np.mean(np.sum((mapped - p_gt) ** 2, axis=1)))
    assert ate == pytest.approx(rec["ate_rmse_m"], rel=1e-9)
    assert rec["alignment"]["mode"] == "7dof" and 0.9 < rec["alignment"]["scale"] < 1.1
    assert np.allclose(np.array(al["rotation"]) @ np.array(al["rotation"]).T, np.eye(3), atol=1e-12)


@pytest.mark.parametrize("mode, cols", [("xz", (0, 2)), ("xy", (0, 1)), ("yz", (1, 2)), ("3d", (0, 1, 2))])
def test_plot_draws_the_aligned_estimate_over_ground_truth(gt09, peer09, tmp_path, monkeypatch, mode, cols):
    from matplotlib.figure import Figure

    drawn = {}
    real = Figure.savefig

    def spy(self, *a, **k):
        ax = self.axes[0]
        for line in ax.get_lines():
            xyz = line.get_data_3d() if hasattr(line, "get_data_3d") else line.get_data()
            drawn[line.get_label()] = np.stack([np.asarray(c, dtype=float) for c in xyz], axis=1)
        return real(self, *a, **k)

    monkeypatch.setattr(Figure, "savefig", spy)
    out, js = tmp_path / "p.png", tmp_path / "m.json"
    assert main(["--gt", str(gt09), "--est", str(peer09), "--plot", str(out), "--plot-mode", mode,
                 "--json", str(js)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 20000
    rec = json.loads(js.read_text())
    al = rec["alignment"]
    est_label = next(k for k in drawn if k.startswith("estimate"))
    gt_file = tr.poses_of(tr.read_kitti(gt09))[:, :3, 3]
    # the drawn estimate is the aligned one: its RMSE to the drawn ground truth is the reported ATE
    d = drawn[est_label] - drawn["ground truth"]
    if len(cols) == 3:
        assert np.sqrt(np.mean(np.sum(d ** 2, axis=1))) == pytest.approx(rec["ate_rmse_m"], rel=1e-9)
    assert drawn["ground truth"].shape == (len(gt_file), len(cols))
    assert al["mode"] == "7dof" and f"scale {al['scale']:.4g}" in est_label


def _tum_lines(times, poses):
    traj = tr.from_poses(poses, times)
    xyz, q = traj.positions_xyz, np.roll(traj.orientations_quat_wxyz, -1, axis=1)
    return "".join(" ".join(repr(float(x)) for x in (t, *p, *qq)) + "\n" for t, p, qq in zip(times, xyz, q))


def test_tum_estimate_pairs_with_kitti_ground_truth_by_time_as_by_index(shared_data, tmp_path, capsys):
    ev = shared_data / "evo_testdata"
    n = 1200
    times = np.loadtxt(shared_data / "kitti_odom_gt" / "times" / "00.txt")[:n]
    gt = _write_kitti(tmp_path / "gt.txt", tr.poses_of(tr.read_kitti(shared_data / "kitti_odom_gt" / "poses" /
                                                                      "00.txt"))[:n])
    np.savetxt(tmp_path / "times.txt", times, fmt="%.6e")
    est = tr.poses_of(tr.read_kitti(ev / "KITTI_00_ORB.txt"))[:n]
    # exact rotations, so that the quaternions of the TUM file hold the same poses as the KITTI lines
    est[:, :3, :3] = [project_to_so3(R) for R in est[:, :3, :3]]
    kf = np.sort(np.r_[np.arange(0, n, 3), np.arange(1, n, 7), np.arange(500, 530)])  # irregular, one run
    kf = np.unique(kf)
    (tmp_path / "kf13.txt").write_text("".join(f"{k} " + " ".join(repr(float(x)) for x in est[k, :3, :4].ravel())
                                               + "\n" for k in kf))
    (tmp_path / "kf.tum").write_text(_tum_lines(times[kf], est[kf]))
    by_index, by_time = tmp_path / "i.json", tmp_path / "t.json"
    assert main(["--gt", str(gt), "--est", str(tmp_path / "kf13.txt"), "--json", str(by_index)]) == 0
    assert main(["--gt", str(gt), "--gt-times", str(tmp_path / "times.txt"), "--est", str(tmp_path / "kf.tum"),
                 "--json", str(by_time)]) == 0
    a, b = json.loads(by_index.read_text()), json.loads(by_time.read_text())
    assert a["frames_missing"] == b["frames_missing"] == n - len(kf) and a["frames_evaluated"] == len(kf)
    for key in ("ate_rmse_m", "t_err_pct", "r_err_deg_per_100m", "rpe_trans_m", "rpe_rot_deg", "snippet_ate_3_mean"):
        assert a[key] is not None and b[key] == pytest.approx(a[key], rel=1e-9), key
    capsys.readouterr()
    # without the times the mix is refused, and the message names the flag that pairs them
    assert main(["--gt", str(gt), "--est", str(tmp_path / "kf.tum")]) == 2
    _one_error_line(capsys, "--gt-times")
    assert main(["--gt", str(gt), "--gt-times", str(tmp_path / "times.txt"), "--est", str(tmp_path / "kf13.txt")]) == 2
    _one_error_line(capsys, "drop --gt-times")
