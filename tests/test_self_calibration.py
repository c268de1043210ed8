"""Focal-length self-calibration before a run (:mod:`vo_app.self_calibration`, ``vo-run --self-calibrate``)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from vo_app.cli.run import main
from vo_app.self_calibration import FocalScaledSource, estimate_focal_scale
from vo_core.errors import InputError

KITTI = "kitti00_f000-150_gray"
#: fx of the KITTI 00 calibration file, and what COLMAP's own self-calibration makes of these frames
#: (``refine_focal_length: always``, measured: 698.8 px).
FX_FILE, FX_COLMAP = 718.856, 698.8


def test_scaled_source_scales_fx_and_fy_only():
    synthetic = pytest.importorskip("vo_core.sources.synthetic")
    from vo_core.synthetic import SyntheticConfig

    source = synthetic.SyntheticSource(SyntheticConfig(num_frames=4), with_flow=False)
    scaled = FocalScaledSource(source, 0.9)
    K, K9 = source.camera.K, scaled.camera.K
    np.testing.assert_allclose(K9[[0, 1], [0, 1]], 0.9 * K[[0, 1], [0, 1]])
    np.testing.assert_array_equal(K9[:2, 2], K[:2, 2])
    frames, originals = list(scaled), list(source)
    assert len(frames) == len(scaled) == len(source) == 4 and scaled.name == source.name
    for f, o in zip(frames, originals):
        np.testing.assert_array_equal(f.camera.K, K9)
        np.testing.assert_array_equal(f.image, o.image)
        np.testing.assert_array_equal(f.T_world_cam, o.T_world_cam)
    np.testing.assert_array_equal(scaled.ground_truth(), source.ground_truth())
    with pytest.raises(InputError):
        FocalScaledSource(source, 0.0)


def test_too_few_frames_is_one_error_line(shared_data, tmp_path, capsys):
    code = main(["--images", str(shared_data / KITTI), "--calib", str(shared_data / KITTI / "calib_P0P1.txt"),
                 "--self-calibrate", "--self-calibrate-frames", "5", "--out", str(tmp_path / "run")])
    err = capsys.readouterr().err
    assert code == 2 and "vo-run: error: self-calibration needs at least 20 frames" in err and "Traceback" not in err
    assert not (tmp_path / "run" / "summary.json").exists()
    with pytest.raises(InputError, match="no focal length"):
        estimate_focal_scale(_blank_frames(shared_data), 30)


def _blank_frames(shared_data):
    """30 black KITTI-sized frames: no keypoints, no map, no estimate."""
    import dataclasses

    from vo_core.sources.images import ImageFolderSource

    first = next(iter(ImageFolderSource(shared_data / KITTI)))
    return [dataclasses.replace(first, index=k, timestamp=0.1 * k, image=np.zeros_like(first.image))
            for k in range(30)]


def test_a_wrong_field_of_view_guess_is_recovered(shared_data, tmp_path, capsys):
    """KITTI 00 (151 real frames) with ``--fov 75``: the guess puts fx at 808.7 px, 12.5 % above the
    calibration file's 718.9. Self-calibration brings it within 3 % of COLMAP's self-calibrated 698.8 and
    klt's ATE falls by more than half (measured when written: fx 685.6 px, ATE 2.485 -> 0.414 m)."""
    base = ["--images", str(shared_data / KITTI), "--fov", "75", "--gt", str(shared_data / KITTI / "poses.txt"),
            "--threads", "1"]
    assert main(base + ["--out", str(tmp_path / "guess")]) == 0
    assert main(base + ["--self-calibrate", "--out", str(tmp_path / "selfcal")]) == 0
    guess = json.loads((tmp_path / "guess" / "summary.json").read_text())
    selfcal = json.loads((tmp_path / "selfcal" / "summary.json").read_text())
    est = selfcal["self_calibration"]
    assert est["fx_given"] == pytest.approx(guess["camera"]["K"][0][0])
    assert est["fx_used"] == pytest.approx(est["fx_given"] * est["scale"])
    assert est["fx_used"] == pytest.approx(FX_COLMAP, rel=0.03)
    assert selfcal["camera"]["K"][0][0] == pytest.approx(est["fx_used"])  # the run used it, and says so
    assert selfcal["ate_rmse_m"] < 0.5 * guess["ate_rmse_m"]
    assert "self_calibration" not in guess


def test_an_estimate_held_at_its_bound_is_refused_and_a_run_there_warns(shared_data, tmp_path, capsys):
    """KITTI 00 with ``--fov 75`` (fx 12.5 % above the calibration file's), 100 frames, and the estimate allowed
    to move 2 % only: it ends at the bound (x0.980; with the preset's 20 % x0.995 at 60 frames, x0.848 at 151),
    which is no calibration. Self-calibration refuses to hand it on (one error
    line), and an orb-map run that ends there says so in its warnings and notes."""
    from vo_core.sources.factory import open_source

    source = open_source(images=shared_data / KITTI, fov=75, max_frames=100)
    with pytest.raises(InputError, match="ended at its bound"):
        estimate_focal_scale(source, 100, focal_max_change=0.02)
    config = tmp_path / "orb-map.yaml"
    config.write_text("frontend: orb-map\noptions:\n  focal_max_change: 0.02\n")
    out = tmp_path / "run"
    assert main(["--images", str(shared_data / KITTI), "--fov", "75", "--max-frames", "100", "--frontend", "orb-map",
                 "--config", str(config), "--threads", "1", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["notes"]["focal_at_bound"] and summary["notes"]["focal_scale"] == pytest.approx(0.98)
    assert any("ended at its bound" in w for w in summary["warnings"])
    assert "ended at its bound" in capsys.readouterr().err
