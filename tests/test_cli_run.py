"""vo-run end to end: outputs on the synthetic drive and on real frames, and each bad input."""

import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from vo_core import trajectory as tr
from vo_app.cli.run import main
from vo_app.run_outputs import OUTPUT_FILES


def _run(argv, capsys):
    code = main([str(a) for a in argv])
    out = capsys.readouterr()
    return code, out.out, out.err


def _assert_input_error(argv, out_dir: Path, capsys, *words):
    code, _, err = _run([*argv, "--out", out_dir], capsys)
    assert code == 2
    lines = [ln for ln in err.strip().splitlines() if ln.startswith("vo-run: error:")]
    assert len(lines) == 1, err
    for w in words:
        assert w.lower() in lines[0].lower(), lines[0]
    for name in OUTPUT_FILES:
        assert not (out_dir / name).exists(), f"{name} written despite the error"


def test_synthetic_default_writes_complete_outputs(tmp_path, capsys):
    out = tmp_path / "run"
    code, stdout, err = _run(["--max-frames", "25", "--frontend", "orb", "--out", out], capsys)
    assert code == 0, err
    assert str(out) in stdout
    lines = (out / "trajectory.kitti").read_text().splitlines()
    assert len(lines) == 25 and all(len(ln.split()) == 12 for ln in lines)
    est = tr.read_kitti(out / "trajectory.kitti")
    np.testing.assert_allclose(tr.poses_of(est)[0], np.eye(4), atol=1e-12)
    tum = tr.read_tum(out / "trajectory.tum")
    assert tum.num_poses == 25
    summary = json.loads((out / "summary.json").read_text())
    assert summary["frames"] == 25 and summary["frames_posed"] == 25 and summary["frames_missing"] == 0
    assert summary["frontend"] == "orb" and summary["fps"] > 0
    assert sum(summary["tracking_lost_by_reason"].values()) == summary["tracking_lost_frames"]
    # ~1 m/frame drive: a working pipeline is within a few metres after Sim(3) alignment.
    assert 20.0 < summary["gt_path_length_m"] < 30.0
    assert summary["align"] == "7dof" and "Sim(3) Umeyama" in summary["metrics"]["orb"]["protocol"]
    assert summary["ate_rmse_m"] == summary["metrics"]["orb"]["ate_rmse_m"]
    assert summary["ate_rmse_m"] < 0.15 * summary["gt_path_length_m"]
    img = cv2.imread(str(out / "trajectory.png"))
    assert img is not None and img.shape[0] > 300 and img.std() > 5


def test_real_kitti_clip_with_ground_truth(shared_data, tmp_path, capsys):
    out = tmp_path / "k00"
    code, _, err = _run(["--images", shared_data / "kitti00_f000-150_gray", "--max-frames", "30",
                         "--frontend", "klt", "--out", out], capsys)
    assert code == 0, err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["frames"] == 30
    assert summary["ate_rmse_m"] < 2.0  # 26 m of straight road; a broken run drifts far more


def test_console_script_runs(tmp_path):
    exe = Path(sys.executable).with_name("vo-run")
    res = subprocess.run([str(exe), "--frontend", "nope", "--out", str(tmp_path / "x")],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 2
    assert "unknown front end" in res.stderr and "choose one of" in res.stderr


def test_missing_path(tmp_path, capsys):
    _assert_input_error(["--images", tmp_path / "nope", "--fov", "90"], tmp_path / "o", capsys, "nope")


def test_unreadable_video(tmp_path, capsys):
    bad = tmp_path / "broken.mp4"
    bad.write_bytes(b"this is not a video" * 100)
    _assert_input_error(["--video", bad, "--fov", "90"], tmp_path / "o", capsys, "video")


def test_empty_video(tmp_path, capsys):
    empty = tmp_path / "empty.mp4"
    empty.write_bytes(b"")
    _assert_input_error(["--video", empty, "--fov", "90"], tmp_path / "o", capsys, "video")


def test_mixed_size_image_folder(tmp_path, capsys):
    d = tmp_path / "imgs"
    d.mkdir()
    rng = np.random.default_rng(0)
    for i, (w, h) in enumerate([(64, 48), (64, 48), (80, 48)]):
        cv2.imwrite(str(d / f"{i:06d}.png"), rng.integers(0, 255, (h, w), dtype=np.uint8))
    _assert_input_error(["--images", d, "--fov", "90"], tmp_path / "o", capsys, "000002.png")


def test_singular_calibration(tmp_path, capsys, shared_data):
    calib = tmp_path / "K.txt"
    calib.write_text("0 0 0\n0 0 0\n0 0 1\n")
    _assert_input_error(["--images", shared_data / "kitti00_f000-150_gray" / "image_0", "--calib", calib],
                        tmp_path / "o", capsys, "singular")


@pytest.mark.parametrize("fov", ["5", "170", "200"])
def test_fov_out_of_range(tmp_path, capsys, fov, shared_data):
    _assert_input_error(["--video", shared_data / "kitti01_f000-050_gray" / "derived_kitti01_f000-050_10fps.mp4",
                         "--fov", fov], tmp_path / "o", capsys, "fov")


def test_unknown_frontend(tmp_path, capsys):
    _assert_input_error(["--frontend", "deepvo"], tmp_path / "o", capsys, "unknown front end", "orb")


def test_backend_writes_raw_and_refined(tmp_path, capsys):
    out = tmp_path / "bk"
    code, _, err = _run(["--max-frames", "20", "--frontend", "klt", "--backend", "gtsam", "--out", out], capsys)
    assert code == 0, err
    raw = tr.read_kitti(out / "trajectory_raw.kitti")
    refined = tr.read_kitti(out / "trajectory.kitti")
    assert raw.num_poses == refined.num_poses == 20
    summary = json.loads((out / "summary.json").read_text())
    assert summary["backend"] == "gtsam"
    assert set(summary["metrics"]) == {"klt (raw)", "klt+gtsam"}
    assert summary["ate_rmse_m"] == summary["metrics"]["klt+gtsam"]["ate_rmse_m"]
    assert summary["ate_rmse_m"] < 0.15 * summary["gt_path_length_m"]


def test_stride_run_keeps_true_frame_indices_and_vo_eval_scores_it_as_written(tmp_path, capsys, shared_data):
    """vo-run --stride/--max-frames writes the 13-column form with the source's frame indices and the
    ground truth of exactly its frames; vo-eval against the clip's full poses.txt gives the ATE
    vo-run reported, with no hand edits."""
    from vo_app.cli.evaluate import main as vo_eval

    clip = shared_data / "kitti00_f000-150_gray"
    out = tmp_path / "run"
    code, _, err = _run(["--images", clip, "--calib", clip / "calib_P0P1.txt", "--stride", "3", "--max-frames", "15",
                         "--frontend", "klt", "--out", out], capsys)
    assert code == 0, err
    rows = [ln.split() for ln in (out / "trajectory.kitti").read_text().splitlines()]
    assert [int(float(r[0])) for r in rows] == list(range(0, 45, 3)) and all(len(r) == 13 for r in rows)
    gt_rows = [ln.split() for ln in (out / "ground_truth.kitti").read_text().splitlines()]
    assert [int(float(r[0])) for r in gt_rows] == list(range(0, 45, 3))
    summary = json.loads((out / "summary.json").read_text())
    assert vo_eval(["--gt", str(clip / "poses.txt"), "--est", str(out / "trajectory.kitti"), "--align", "7dof",
                    "--json", str(tmp_path / "eval.json")]) == 0
    capsys.readouterr()
    scored = json.loads((tmp_path / "eval.json").read_text())
    assert scored["ate_rmse_m"] == pytest.approx(summary["ate_rmse_m"], rel=1e-6)
    assert scored["frames_evaluated"] == 15


def test_a_run_is_never_overwritten_silently(tmp_path, capsys, monkeypatch):
    """An explicit --out holding a run is refused without --overwrite (and left as it was); the
    default folder, when taken, gives way to a timestamped one beside it."""
    out = tmp_path / "run"
    assert _run(["--max-frames", "5", "--out", out], capsys)[0] == 0
    before = (out / "summary.json").read_bytes()
    code, _, err = _run(["--max-frames", "6", "--out", out], capsys)
    assert code == 2 and "already holds a run" in err and "--overwrite" in err
    assert (out / "summary.json").read_bytes() == before
    assert _run(["--max-frames", "6", "--out", out, "--overwrite"], capsys)[0] == 0
    assert json.loads((out / "summary.json").read_text())["frames"] == 6
    monkeypatch.chdir(tmp_path)
    assert _run(["--max-frames", "5"], capsys)[0] == 0
    code, stdout, err = _run(["--max-frames", "5"], capsys)
    assert code == 0 and "holds a run; writing to" in err
    runs = sorted(p.name for p in (tmp_path / "runs").iterdir())
    assert len(runs) == 2 and runs[1].startswith(runs[0] + "_")


def test_the_default_front_end_is_klt(tmp_path, capsys):
    """Without --frontend, vo-run runs klt: no networks, ahead of orb on every clip the README measures."""
    out = tmp_path / "run"
    assert _run(["--max-frames", "8", "--out", out], capsys)[0] == 0
    assert json.loads((out / "summary.json").read_text())["frontend"] == "klt"


def test_gtsam_ba_drops_its_road_prior_for_a_camera_not_on_a_car(shared_data):
    """EuRoC (a MAV) and TUM (a hand): no road under the camera at one height, so the pipeline gives
    gtsam-ba its preset without the road prior; a car's source, another back end or a named config keep
    what they name."""
    from vo_app.backend import GtsamBAConfig
    from vo_app.pipeline import build_backend, road_prior_dropped
    from vo_app.registry import build_frontend
    from vo_core.sources.euroc import EurocSource
    from vo_core.sources.synthetic import SyntheticSource
    from vo_core.sources.tum import TumSource
    from vo_core.synthetic import SyntheticConfig

    klt = build_frontend("klt")
    euroc = EurocSource(shared_data / "euroc_v101_micro95")
    assert not euroc.vehicle_camera and not TumSource.vehicle_camera
    assert build_backend("gtsam-ba", klt, source=euroc).config == GtsamBAConfig(ground_sigma_rel=0.0)
    car = SyntheticSource(SyntheticConfig(num_frames=5))
    assert build_backend("gtsam-ba", klt, source=car).config == GtsamBAConfig()
    assert GtsamBAConfig().ground_sigma_rel > 0
    assert not road_prior_dropped("gtsam", None, euroc)
    assert not road_prior_dropped("gtsam-ba", "mine.yaml", euroc)
