"""vo-eval --seq 00 --kitti ROOT on a KITTI layout built from the shared real frames (runs ORB VO, ~20 s)."""

import csv

from vo_app.cli.evaluate import main


def _kitti_root(shared_data, tmp_path):
    """A KITTI odometry layout with symlinks to the shared 151 frames of sequence 00."""
    clip = shared_data / "kitti00_f000-150_gray"
    seq = tmp_path / "kitti" / "sequences" / "00"
    seq.mkdir(parents=True)
    (seq / "image_0").symlink_to(clip / "image_0")
    (seq / "times.txt").symlink_to(clip / "times.txt")
    p0, p1 = (clip / "calib_P0P1.txt").read_text().split("\n")[:2]
    (seq / "calib.txt").write_text(f"P0: {p0}\nP1: {p1}\n")
    (tmp_path / "kitti" / "poses").mkdir()
    (tmp_path / "kitti" / "poses" / "00.txt").symlink_to(clip / "poses.txt")
    return tmp_path / "kitti"


def test_kitti_suite_runs_orb_on_real_frames(shared_data, tmp_path, capsys):
    root = _kitti_root(shared_data, tmp_path)
    out = tmp_path / "eval"
    assert main(["--seq", "00", "--kitti", str(root), "--methods", "orb,learned", "--backend", "none",
                 "--out", str(out), "--no-progress"]) == 0
    rows = {r["method"]: r for r in csv.DictReader(open(out / "results.csv"))}
    orb = rows["orb"]
    assert orb["status"] == "ok" and int(orb["frames_evaluated"]) == 151 and float(orb["fps"]) > 0
    # 110 m with a right turn: a working ORB VO stays within a few metres / percent (7dof-aligned)
    assert float(orb["ate_rmse_m"]) < 3.0 and float(orb["t_err_pct"]) < 10.0
    assert float(orb["snippet_ate_5_mean"]) < 0.1
    assert (out / "orb" / "00.txt").is_file()
    assert (out / "00_trajectories.png").stat().st_size > 20000 and (out / "00_errors.png").stat().st_size > 20000
    assert "| orb |" in capsys.readouterr().out
