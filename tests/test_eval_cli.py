"""vo-eval end to end: one trajectory, --traj-dir, a KITTI suite on real frames, a YAML suite, bad input."""

import csv
import json

import numpy as np
import pytest

from vo_app.cli.evaluate import main
from eval.evaluate import METRIC_KEYS


def _err_lines(capsys):
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return [line for line in err.splitlines() if line.strip()]


def test_single_trajectory_json(shared_data, tmp_path, capsys):
    d = shared_data / "kitti_odom_gt"
    out = tmp_path / "m.json"
    rc = main(["--gt", str(d / "poses" / "10.txt"), "--est", str(d / "peer_results" / "kitti-odom-eval_example_0" / "10.txt"),
               "--align", "scale", "--json", str(out)])
    assert rc == 0
    stdout = capsys.readouterr().out
    assert "t_err [%]" in stdout and "KITTI devkit" in stdout
    rec = json.loads(out.read_text())
    assert list(rec)[:len(METRIC_KEYS)] == METRIC_KEYS and rec["align"] == "scale" and rec["frames_missing"] == 4
    assert 3.0 < rec["t_err_pct"] < 5.0  # scale-aligned monocular result (PROVENANCE.md: ~4 %)


def _kitti_file(path, rows):
    np.savetxt(path, rows)
    return str(path)


def test_bad_input_is_one_line_and_exit_2(shared_data, tmp_path, capsys):
    gt = shared_data / "kitti_odom_gt" / "poses" / "09.txt"
    M = np.loadtxt(gt)
    cases = [
        (["--est", _kitti_file(tmp_path / "short.txt", M[:100])], "cannot be matched"),
        (["--est", str(shared_data / "README.md")], "not a trajectory"),
        (["--est", str(gt), "--gt", _kitti_file(tmp_path / "nan_gt.txt", np.where(np.arange(len(M))[:, None] == 3,
                                                                                  np.nan, M))], "NaN"),
        (["--est", str(gt), "--format", "tum"], "not the TUM format"),
    ]
    for extra, phrase in cases:
        args = ["--gt", str(gt)] + extra if "--gt" not in extra else extra
        assert main(args) == 2, extra
        lines = _err_lines(capsys)
        assert len(lines) == 1 and lines[0].startswith("vo-eval: error:") and phrase in lines[0], lines
        assert "nothing was computed" in lines[0]
    assert main(["--seq", "09", "--traj-dir", str(tmp_path), "--out", str(tmp_path / "o")]) == 2
    assert "ground truth" in _err_lines(capsys)[0]


def test_partial_results_say_what_was_not_computed(shared_data, tmp_path, capsys):
    gt = shared_data / "kitti_odom_gt" / "poses" / "09.txt"
    M = np.loadtxt(gt)
    nan_est = M.copy()
    nan_est[10] = np.nan
    out = tmp_path / "n.json"
    assert main(["--gt", str(gt), "--est", _kitti_file(tmp_path / "nan.txt", nan_est), "--json", str(out)]) == 0
    lines = _err_lines(capsys)
    assert any("1 NaN/inf estimate pose(s) (first at frame 10) evaluated as missing" in line for line in lines)
    assert json.loads(out.read_text())["frames_missing"] == 1
    short = _kitti_file(tmp_path / "g60.txt", M[:60])
    assert main(["--gt", short, "--est", short, "--json", str(out)]) == 0
    lines = _err_lines(capsys)
    assert len(lines) == 1 and "t_err_pct, r_err_deg_per_100m = n/a (ground-truth path is" in lines[0]
    rec = json.loads(out.read_text())
    assert rec["t_err_pct"] is None and rec["ate_rmse_m"] == pytest.approx(0.0, abs=1e-9)


def test_traj_dir_suite_writes_tables_and_plots(shared_data, tmp_path, capsys):
    d = shared_data / "kitti_odom_gt"
    res = tmp_path / "results"
    for m in ("kitti-odom-eval_example_1", "LongruiDong_myloam_kitti"):
        (res / m).mkdir(parents=True)
        for s in ("09", "10"):
            (res / m / f"{s}.txt").symlink_to(d / "peer_results" / m / f"{s}.txt")
    out = tmp_path / "eval"
    assert main(["--seq", "09", "10", "--gt-dir", str(d / "poses"), "--traj-dir", str(res), "--out", str(out),
                 "--align", "6dof"]) == 0
    rows = list(csv.DictReader(open(out / "results.csv")))
    assert len(rows) == 4 and {r["status"] for r in rows} == {"ok"}
    assert all(r["align"] == "6dof" and float(r["t_err_pct"]) > 0 for r in rows)
    md = (out / "results.md").read_text()
    assert "## Sequence 09" in md and "SE(3) Umeyama" in md
    for s in ("09", "10"):
        for kind in ("trajectories", "errors"):
            assert (out / f"{s}_{kind}.png").stat().st_size > 20000


def test_yaml_suite_over_an_image_folder(shared_data, tmp_path, capsys):
    cfg = tmp_path / "s.yaml"
    cfg.write_text("name: clip40\nmethods: [orb]\nbackends: [none]\nalign: 7dof\nsequences:\n"
                   "  - name: clip40\n    images: kitti00_f000-150_gray\n    calib: kitti00_f000-150_gray/calib_P0P1.txt\n"
                   "    gt: kitti00_f000-150_gray/poses.txt\n    max_frames: 40\n")
    out = tmp_path / "eval"
    assert main(["--suite", str(cfg), "--data-root", str(shared_data), "--out", str(out), "--no-progress"]) == 0
    row = next(csv.DictReader(open(out / "results.csv")))
    assert row["status"] == "ok" and row["align"] == "7dof" and row["t_err_pct"] == ""
    assert "ground-truth path is" in row["note"]  # 40 frames are ~29 m: no 100 m segment, and it says so
    assert float(row["ate_rmse_m"]) < 1.0
    assert (out / "clip40_errors.png").is_file()
