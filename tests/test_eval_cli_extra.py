"""vo-eval suites: --extra beside the baselines, --out checked before work, fixed colours, defaults of
`vo-eval --seq NN --kitti ROOT`, and --results re-tabulation."""

import csv
import json

import numpy as np
import pytest

import eval.suite
import vo_app.suite
from vo_app.cli.evaluate import main
from eval.evaluate import METRIC_KEYS

NUMERIC = [k for k in METRIC_KEYS if k not in ("align", "protocol")]


@pytest.fixture
def gt_dir(shared_data):
    return shared_data / "kitti_odom_gt" / "poses"


@pytest.fixture
def peer(shared_data):
    return shared_data / "kitti_odom_gt" / "peer_results" / "LongruiDong_myloam_kitti"


@pytest.fixture
def poses_only_root(tmp_path, gt_dir):
    """A KITTI root with ground truth but no images: --extra needs no frames."""
    (tmp_path / "kitti" / "poses").mkdir(parents=True)
    for s in ("09", "10"):
        (tmp_path / "kitti" / "poses" / f"{s}.txt").symlink_to(gt_dir / f"{s}.txt")
    return tmp_path / "kitti"


def _lines(capsys):
    cap = capsys.readouterr()
    assert "Traceback" not in cap.err
    return [ln for ln in cap.err.splitlines() if ln.strip()]


def test_extra_scores_a_peer_exactly_as_gt_est_does(poses_only_root, gt_dir, peer, tmp_path, capsys):
    out = tmp_path / "eval"
    assert main(["--seq", "09", "10", "--kitti", str(poses_only_root), "--extra", f"loam={peer}",
                 "--out", str(out), "--table", "md"]) == 0
    rows = {r["sequence"]: r for r in csv.DictReader(open(out / "results.csv"))}
    for s in ("09", "10"):
        js = tmp_path / f"{s}.json"
        assert main(["--gt", str(gt_dir / f"{s}.txt"), "--est", str(peer / f"{s}.txt"), "--json", str(js)]) == 0
        direct = json.loads(js.read_text())
        assert rows[s]["method"] == "loam" and rows[s]["status"] == "ok"
        for k in NUMERIC:
            assert float(rows[s][k]) == direct[k], (s, k)
    table = (out / "table.md").read_text()
    assert "| 09 | loam |" in table and "| mean | loam |" in table
    # re-tabulating results.csv (nothing re-run) gives the same table
    capsys.readouterr()
    assert main(["--results", str(out / "results.csv"), "--table", "md"]) == 0
    assert capsys.readouterr().out == table + "\n"


def test_extra_beside_traj_dir_in_fixed_order(gt_dir, shared_data, tmp_path):
    res = tmp_path / "res"
    (res / "imls").mkdir(parents=True)
    (res / "imls" / "09.txt").symlink_to(shared_data / "kitti_odom_gt" / "peer_results" / "LongruiDong_IMLS" / "09.txt")
    single = shared_data / "kitti_odom_gt" / "peer_results" / "kitti-odom-eval_example_0" / "09.txt"
    out = tmp_path / "o"
    assert main(["--seq", "09", "--gt-dir", str(gt_dir), "--traj-dir", str(res), "--extra", f"ex0={single}",
                 "--out", str(out), "--table", "csv"]) == 0
    got = list(csv.DictReader(open(out / "table.csv")))
    assert [r["method"] for r in got] == ["imls", "ex0"]  # one sequence: no mean block
    assert float(got[1]["ATE [m]"]) > float(got[0]["ATE [m]"]) > 0  # the lidar odometry is the better one


@pytest.mark.parametrize("extra, phrase", [
    (["--extra", "nothing"], "is not NAME=PATH"),
    (["--extra", "a=/no/such/folder"], "not found"),
    (["--extra", "one=FILE09"], "is one file but the suite has 2 sequences"),
    (["--extra", "e=EMPTY"], "holds none of 09.txt, 10.txt"),
    (["--extra", "x=EMPTY", "--extra", "x=EMPTY"], "used twice"),
])
def test_bad_extras_are_refused_before_any_work(poses_only_root, peer, tmp_path, capsys, monkeypatch, extra,
                                                phrase):
    (tmp_path / "empty").mkdir()
    extra = [e.replace("FILE09", str(peer / "09.txt")).replace("EMPTY", str(tmp_path / "empty")) for e in extra]
    monkeypatch.setattr(eval.suite, "evaluate_traj_dir", lambda *a, **k: pytest.fail("work started"))
    assert main(["--seq", "09", "10", "--kitti", str(poses_only_root), "--out", str(tmp_path / "o")] + extra) == 2
    lines = _lines(capsys)
    assert len(lines) == 1 and lines[0].startswith("vo-eval: error:") and phrase in lines[0], lines


def test_unwritable_out_is_refused_before_any_method_runs(poses_only_root, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(vo_app.suite, "run_suite", lambda *a, **k: pytest.fail("a method ran"))
    afile = tmp_path / "afile"
    afile.write_text("x")
    assert main(["--seq", "09", "--kitti", str(poses_only_root), "--methods", "orb", "--out", str(afile)]) == 2
    assert "is an existing file" in _lines(capsys)[0]

    import pathlib
    import tempfile
    real = tempfile.mkstemp

    def read_only(*a, dir=None, **k):
        if dir is not None and pathlib.Path(dir) == tmp_path:
            raise PermissionError(13, "Permission denied")
        return real(*a, dir=dir, **k)

    monkeypatch.setattr(tempfile, "mkstemp", read_only)
    assert main(["--seq", "09", "--kitti", str(poses_only_root), "--methods", "orb", "--out",
                 str(tmp_path / "new" / "out")]) == 2
    lines = _lines(capsys)
    assert len(lines) == 1 and "not writable" in lines[0] and "Permission denied" in lines[0]


def test_each_method_keeps_its_colour_in_every_figure(tmp_path, monkeypatch):
    from matplotlib.figure import Figure

    from vo_app.cli.evaluate import write_suite_outputs
    from eval.config import TrajectoryMetricsConfig
    from eval.evaluate import evaluate_trajectory
    from eval.matching import match_by_frame_index
    from eval.suite import SuiteRow
    from vo_core.trajectory import from_poses
    from support import turning_drive

    P = turning_drive(250, 0.01, 0.03, [0.0, 0.0, 1.0])

    def row(seq, method, noise):
        est = P.copy()
        est[:, :3, 3] += noise * np.sin(np.arange(len(P)) * 0.1)[:, None]
        ev = evaluate_trajectory(match_by_frame_index(from_poses(P), from_poses(est)), TrajectoryMetricsConfig())
        return SuiteRow(seq, method, method, "none", "ok", ev)

    rows = [row("A", "orb", 0.1), row("A", "klt", 0.2), row("A", "mine", 0.3),
            SuiteRow("B", "orb", "orb", "none", "failed", note="lost"), row("B", "klt", 0.2), row("B", "mine", 0.3)]
    seen = []
    real = Figure.savefig

    def spy(self, *a, **k):
        seen.append({ln.get_label().split(":")[0].split(" (")[0]: ln.get_color()
                     for ax in self.axes for ln in ax.get_lines() if not ln.get_label().startswith("_")})
        return real(self, *a, **k)

    monkeypatch.setattr(Figure, "savefig", spy)
    assert write_suite_outputs(tmp_path, rows, TrajectoryMetricsConfig(), "t") == 0
    assert len(seen) == 4  # trajectories and errors of A and B
    for m in ("klt", "mine"):
        assert len({fig[m] for fig in seen}) == 1, m  # orb failing on B does not shift the others' colours
    assert seen[0]["orb"] != seen[0]["klt"] != seen[0]["mine"]


def _fake_kitti_09(shared_data, root, n):
    """KITTI's own layout for sequence 09 (calib.txt with P0-P3 and Tr, times.txt, image_0) holding n
    real frames, with their poses as poses/09.txt."""
    clip = shared_data / "kitti00_f000-150_gray"
    seq = root / "sequences" / "09"
    (seq / "image_0").mkdir(parents=True)
    for k in range(n):
        (seq / "image_0" / f"{k:06d}.png").symlink_to(clip / "image_0" / f"{k:06d}.png")
    p0, p1 = (clip / "calib_P0P1.txt").read_text().split("\n")[:2]
    (seq / "calib.txt").write_text(f"P0: {p0}\nP1: {p1}\nP2: {p0}\nP3: {p1}\n"
                                   "Tr: 1 0 0 0 0 1 0 0 0 0 1 0\n")
    (seq / "times.txt").write_text("".join(f"{0.1 * k:.6e}\n" for k in range(n)))
    (root / "poses").mkdir()
    (root / "poses" / "09.txt").write_text("".join((clip / "poses.txt").read_text().splitlines(True)[:n]))
    return root


def test_plain_kitti_command_runs_the_default_methods_into_a_default_folder(shared_data, tmp_path, monkeypatch,
                                                                            capsys):
    root = _fake_kitti_09(shared_data, tmp_path / "dataset", 30)
    monkeypatch.chdir(tmp_path)
    assert main(["--seq", "09", "--kitti", str(root), "--no-progress", "--table", "md"]) == 0
    err = _lines(capsys)
    assert any("running orb,klt" in ln for ln in err) and any("runs/eval_kitti_09" in ln for ln in err)
    out = tmp_path / "runs" / "eval_kitti_09"
    rows = {r["method"]: r for r in csv.DictReader(open(out / "results.csv"))}
    assert list(rows) == ["orb", "klt"]
    for r in rows.values():
        assert r["status"] == "ok" and int(r["frames_evaluated"]) == 30 and float(r["ate_rmse_m"]) < 1.0
        assert int(r["threads"]) >= 1
    assert (out / "orb" / "09.txt").is_file() and (out / "table.md").is_file()


def test_suite_yaml_takes_extras_by_clip_name(shared_data, tmp_path, capsys):
    clip = shared_data / "kitti00_f000-150_gray"
    cfg = tmp_path / "s.yaml"
    cfg.write_text("name: c\nmethods: [orb]\nsequences:\n  - name: clip20\n    images: kitti00_f000-150_gray\n"
                   "    calib: kitti00_f000-150_gray/calib_P0P1.txt\n    gt: kitti00_f000-150_gray/poses.txt\n"
                   "    max_frames: 20\n")
    gt20 = np.loadtxt(clip / "poses.txt")[:20]
    mine = tmp_path / "mine"
    mine.mkdir()
    est = gt20.copy()
    est[:, [3, 7, 11]] += 0.05 * np.sin(np.arange(20))[:, None]
    np.savetxt(mine / "clip20.txt", est)
    np.savetxt(tmp_path / "gt20.txt", gt20)
    out = tmp_path / "o"
    assert main(["--suite", str(cfg), "--data-root", str(shared_data), "--out", str(out), "--no-progress",
                 "--extra", f"mine={mine}"]) == 0
    rows = {r["method"]: r for r in csv.DictReader(open(out / "results.csv"))}
    assert list(rows) == ["orb", "mine"] and rows["mine"]["status"] == "ok"
    js = tmp_path / "m.json"
    assert main(["--gt", str(tmp_path / "gt20.txt"), "--est", str(mine / "clip20.txt"), "--json", str(js)]) == 0
    direct = json.loads(js.read_text())
    # the suite scores against its source's ground truth (the same the orb row is scored on), which the
    # source re-bases on its first frame: KITTI's 7-decimal rotations move the 7th digit
    for k in ("ate_rmse_m", "rpe_trans_m", "rpe_rot_deg", "snippet_ate_5_mean"):
        assert float(rows["mine"][k]) == pytest.approx(direct[k], rel=1e-6), k


def test_tum_extra_pairs_by_the_sequences_times(shared_data, tmp_path):
    from vo_core import trajectory as tr
    from vo_core.pose import project_to_so3

    n = 600
    d = shared_data / "kitti_odom_gt"
    root = tmp_path / "kitti"
    (root / "poses").mkdir(parents=True)
    (root / "sequences" / "00").mkdir(parents=True)
    (root / "poses" / "00.txt").write_text("".join((d / "poses" / "00.txt").read_text().splitlines(True)[:n]))
    times = np.loadtxt(d / "times" / "00.txt")[:n]
    np.savetxt(root / "sequences" / "00" / "times.txt", times, fmt="%.6e")
    est = tr.poses_of(tr.read_kitti(shared_data / "evo_testdata" / "KITTI_00_ORB.txt"))[:n]
    est[:, :3, :3] = [project_to_so3(R) for R in est[:, :3, :3]]  # exact rotations survive the quaternions
    kf = np.unique(np.r_[np.arange(0, n, 4), np.arange(200, 230)])
    (tmp_path / "kf").mkdir()
    tr.write_tum(tmp_path / "kf" / "00.txt", tr.from_poses(est[kf], times[kf]))
    (tmp_path / "kf13.txt").write_text("".join(f"{k} " + " ".join(repr(float(x)) for x in est[k, :3, :4].ravel())
                                               + "\n" for k in kf))
    out = tmp_path / "o"
    assert main(["--seq", "00", "--kitti", str(root), "--extra", f"orbslam={tmp_path / 'kf'}", "--out", str(out)]) == 0
    row = next(csv.DictReader(open(out / "results.csv")))
    js = tmp_path / "i.json"
    assert main(["--gt", str(root / "poses" / "00.txt"), "--est", str(tmp_path / "kf13.txt"), "--json", str(js)]) == 0
    direct = json.loads(js.read_text())
    assert row["status"] == "ok" and int(row["frames_evaluated"]) == len(kf)
    for k in ("ate_rmse_m", "t_err_pct", "rpe_rot_deg", "snippet_ate_5_mean"):
        assert float(row[k]) == pytest.approx(direct[k], rel=1e-9), k
