"""Issue 12, the vo-run side: nothing lost on Ctrl-C, an unwritable --out found before the first frame,
unreadable and malformed inputs as one line, honest console and summary (threads, distortion,
truncated video, what was written, still ground truth)."""

import json
import os
import signal
from pathlib import Path

import cv2
import numpy as np
import pytest

import vo_app.run_outputs as ro
import vo_core.trajectory as tr
from vo_app.cli.run import main
from vo_core.sources.base import FrameSource
from vo_core.threads import default_threads
from support import deny

KITTI = "kitti00_f000-150_gray"


def _run(argv, capsys):
    code = main([str(a) for a in argv])
    out = capsys.readouterr()
    return code, out.out, out.err


def _one_error_line(err: str) -> str:
    lines = [ln for ln in err.strip().splitlines() if ln.startswith("vo-run: error:")]
    assert len(lines) == 1, err
    assert "Traceback" not in err and " — " in lines[0]
    return lines[0]


@pytest.fixture()
def no_frames(monkeypatch):
    """Any frame read fails the test: errors must come before the first frame."""
    def forbidden(self):
        raise AssertionError("a frame was read before the error")
    monkeypatch.setattr(FrameSource, "__iter__", forbidden)


@pytest.fixture()
def clip(shared_data, tmp_path):
    """Three real KITTI frames (posable by orb in well under a second each) and their K."""
    d = tmp_path / "clip"
    d.mkdir()
    src = shared_data / KITTI / "image_0"
    for i in range(3):
        (d / f"{i:06d}.png").write_bytes((src / f"{i:06d}.png").read_bytes())
    return d, shared_data / KITTI / "calib_P0P1.txt", shared_data / KITTI / "poses.txt"


def _snapshot(folder: Path) -> dict:
    return {p.name: p.read_bytes() for p in folder.iterdir() if p.is_file()}


def _no_staging_left(parent: Path):
    assert not [p for p in parent.iterdir() if ".partial-" in p.name or ".old-" in p.name]


# --- 1: Ctrl-C while the outputs are written -----------------------------------------------------

def test_ctrl_c_while_writing_keeps_the_previous_run(tmp_path, capsys, monkeypatch):
    out = tmp_path / "run"
    code, _, err = _run(["--max-frames", "6", "--out", out], capsys)
    assert code == 0, err
    (out / "notes.txt").write_text("mine")
    before = _snapshot(out)
    assert {"trajectory.kitti", "trajectory.tum", "trajectory.png", "summary.json"} <= set(before)

    def interrupted(*a, **k):  # the second output file: trajectory.kitti is already written
        raise KeyboardInterrupt
    monkeypatch.setattr(tr, "write_tum", interrupted)
    code, stdout, err = _run(["--max-frames", "8", "--out", out, "--overwrite"], capsys)
    assert code == 130
    assert "no new outputs written" in err and "outputs in" not in stdout
    assert _snapshot(out) == before  # every file of the previous run, byte for byte
    _no_staging_left(tmp_path)


def test_ctrl_c_during_the_final_rename_is_held_until_it_is_done(tmp_path, capsys, monkeypatch):
    out = tmp_path / "run"
    assert _run(["--max-frames", "6", "--out", out], capsys)[0] == 0
    (out / "notes.txt").write_text("mine")
    real_rename = os.rename
    calls = []

    def rename_with_ctrl_c(a, b):
        if not calls:
            os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C in the middle of the swap
        calls.append((a, b))
        return real_rename(a, b)
    monkeypatch.setattr(ro.os, "rename", rename_with_ctrl_c)
    code, _, err = _run(["--max-frames", "8", "--out", out, "--overwrite"], capsys)
    assert code == 130 and len(calls) >= 2
    assert "no new outputs written" not in err and "outputs were complete" in err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["frames"] == 8 and len((out / "trajectory.kitti").read_text().splitlines()) == 8
    assert (out / "notes.txt").read_text() == "mine"
    _no_staging_left(tmp_path)


def test_rerun_replaces_outputs_and_keeps_other_files(tmp_path, capsys):
    out = tmp_path / "run"
    assert _run(["--max-frames", "6", "--frontend", "klt", "--backend", "gtsam", "--out", out], capsys)[0] == 0
    assert (out / "trajectory_raw.kitti").is_file()
    (out / "notes.txt").write_text("mine")
    mode = out.stat().st_mode
    code, stdout, _ = _run(["--max-frames", "7", "--out", out, "--overwrite"], capsys)
    assert code == 0
    assert not (out / "trajectory_raw.kitti").exists()  # stale output of the earlier run is gone
    assert (out / "notes.txt").read_text() == "mine" and out.stat().st_mode == mode
    assert json.loads((out / "summary.json").read_text())["frames"] == 7
    assert "trajectory_raw.kitti" not in stdout
    _no_staging_left(tmp_path)


# --- 3: an unwritable --out, before the first frame -----------------------------------------------

def test_out_is_an_existing_file(tmp_path, capsys, no_frames):
    target = tmp_path / "taken"
    target.write_text("not a folder")
    code, _, err = _run(["--max-frames", "6", "--out", target], capsys)
    assert code == 2 and "is an existing file" in _one_error_line(err)
    assert target.read_text() == "not a folder"


def test_out_under_a_file(tmp_path, capsys, no_frames):
    (tmp_path / "f").write_text("x")
    code, _, err = _run(["--max-frames", "6", "--out", tmp_path / "f" / "run"], capsys)
    assert code == 2 and "is a file" in _one_error_line(err)


@pytest.mark.parametrize("which", ["out", "parent"])
def test_out_not_writable(tmp_path, capsys, monkeypatch, no_frames, which):
    parent = tmp_path / "ro"
    out = parent / "run"
    out.mkdir(parents=True)
    denied = out if which == "out" else parent
    real = os.access
    monkeypatch.setattr(ro.os, "access", lambda p, m, **k: False if Path(p) == denied and m & os.W_OK else real(p, m, **k))
    code, _, err = _run(["--max-frames", "6", "--out", out], capsys)
    assert code == 2 and "not writable" in _one_error_line(err) and str(denied) in err


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into a read-only folder; the monkeypatched test covers it")
def test_out_read_only_folder_for_real(tmp_path, capsys, no_frames):
    parent = tmp_path / "ro"
    parent.mkdir()
    parent.chmod(0o555)
    try:
        code, _, err = _run(["--max-frames", "6", "--out", parent / "run"], capsys)
        assert code == 2 and "not writable" in _one_error_line(err)
    finally:
        parent.chmod(0o755)


# --- 9: unreadable inputs ---------------------------------------------------------------------------

@pytest.mark.parametrize("flag", ["--calib", "--gt", "--weights", "--config", "--images"])
def test_unreadable_input_is_one_line(clip, tmp_path, capsys, monkeypatch, no_frames, flag):
    folder, calib, poses = clip
    weights = tmp_path / "w.pt"
    weights.write_bytes(b"x")
    config = tmp_path / "learned.yaml"
    config.write_text("frontend: learned\noptions: {}\n")
    gt = tmp_path / "gt.txt"
    gt.write_text("".join(poses.read_text().splitlines(keepends=True)[:3]))
    denied = {"--calib": calib, "--gt": gt, "--weights": weights, "--config": config, "--images": folder}[flag]
    real = os.access
    monkeypatch.setattr(os, "access", lambda p, m, **k: False if Path(p) == denied else real(p, m, **k))
    code, _, err = _run(["--images", folder, "--calib", calib, "--gt", gt, "--frontend", "learned",
                         "--weights", weights, "--config", config, "--out", tmp_path / "o"], capsys)
    line = _one_error_line(err)
    assert code == 2 and "permission denied" in line and flag in line and str(denied) in line and "chmod" in line
    assert not (tmp_path / "o").exists()


def test_permission_error_deep_in_a_reader_is_one_line(clip, tmp_path, capsys, monkeypatch):
    """A read that no up-front check foresaw (here: the front end's preset) still ends in one line."""
    folder, calib, _ = clip
    config = tmp_path / "orb.yaml"
    config.write_text("frontend: orb\noptions: {}\n")
    deny(monkeypatch, "read_text", config)
    code, _, err = _run(["--images", folder, "--calib", calib, "--config", config, "--out", tmp_path / "o"], capsys)
    assert code == 2 and str(config) in _one_error_line(err)


# --- 12, 7: malformed calibrations through vo-run ---------------------------------------------------

@pytest.mark.parametrize("text, words", [
    ("camera_matrix: [718.9, 0, six07, 0, 718.9, 185.2, 0, 0, 1]\n", ("camera_matrix", "'six07'")),
    ("camera_matrix: [718.9, 0, 607.2, 0, 718.9, 185.2, 0, 0, 1]\ndistortion_coefficients: [0.1, a, 0, 0, 0]\n",
     ("distortion_coefficients", "'a'")),
    ("camera_matrix: [718.9, 0, 607.2, 0, 718.9, 185.2, 0, 0, 2]\n", ("bottom row",)),
    ("camera_matrix: [718.9, 0, 6070.2, 0, 718.9, 185.2, 0, 0, 1]\n", ("principal point", "far outside")),
    ("camera_matrix: [-718.9, 0, 607.2, 0, 718.9, 185.2, 0, 0, 1]\n", ("focal lengths must be positive",)),
])
def test_bad_calibration_yaml_is_one_line(clip, tmp_path, capsys, no_frames, text, words):
    folder, _, _ = clip
    calib = tmp_path / "cam.yaml"
    calib.write_text(text)
    code, _, err = _run(["--images", folder, "--calib", calib, "--out", tmp_path / "o"], capsys)
    line = _one_error_line(err)
    assert code == 2 and str(calib) in line and all(w in line for w in words), line


# --- 2: distortion undistorted and recorded ---------------------------------------------------------

def test_distortion_is_recorded_in_the_summary(clip, tmp_path, capsys):
    folder, _, _ = clip
    calib = tmp_path / "cam.yaml"
    calib.write_text("image_width: 1241\nimage_height: 376\n"
                     "camera_matrix: [718.856, 0, 607.1928, 0, 718.856, 185.2157, 0, 0, 1]\n"
                     "distortion_model: plumb_bob\ndistortion_coefficients: [-0.01, 0.002, 0, 0, 0]\n")
    out = tmp_path / "o"
    code, _, err = _run(["--images", folder, "--calib", calib, "--out", out], capsys)
    assert code == 0, err
    d = json.loads((out / "summary.json").read_text())["camera"]["distortion"]
    assert d == {"model": "radtan", "coefficients": [-0.01, 0.002, 0.0, 0.0, 0.0], "undistorted": True}


# --- 6: truncated video -----------------------------------------------------------------------------

def _kitti_avi(shared_data, path: Path, n: int) -> Path:
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10, (620, 188))
    for i in range(n):
        img = cv2.imread(str(shared_data / KITTI / "image_0" / f"{i:06d}.png"))
        w.write(cv2.resize(img, (620, 188), interpolation=cv2.INTER_AREA))
    w.release()
    return path


def test_truncated_video_is_reported(shared_data, tmp_path, capsys):
    full, half = _kitti_avi(shared_data, tmp_path / "full.avi", 30), tmp_path / "half.avi"
    data = full.read_bytes()
    half.write_bytes(data[: len(data) // 2])  # AVI: the header with the frame count is at the front
    out = tmp_path / "o"
    code, _, err = _run(["--video", half, "--fov", "90", "--out", out], capsys)
    assert code == 0, err
    s = json.loads((out / "summary.json").read_text())
    n = s["frames"]
    assert 5 < n < 30
    assert s["input"]["container_frames"] == 30 and s["input"]["frames_decoded"] == n and s["input"]["truncated"]
    assert any("promised 30 frames but only" in w for w in s["warnings"])
    assert f"vo-run: warning: {half}: the container promised 30 frames but only {n} decoded" in err


# --- 13: what the console lists, still ground truth, NaN poses -------------------------------------

def test_two_frames_with_gt_write_and_list_only_real_files(clip, tmp_path, capsys):
    folder, calib, poses = clip
    (folder / "000002.png").unlink()
    gt = tmp_path / "gt.txt"
    gt.write_text("".join(poses.read_text().splitlines(keepends=True)[:2]))
    out = tmp_path / "o"
    code, stdout, err = _run(["--images", folder, "--calib", calib, "--gt", gt, "--out", out], capsys)
    assert code == 0, err
    listed = stdout.split("(")[-1].rstrip(")\n").split(", ")
    assert listed and all((out / name).is_file() for name in listed)
    assert "trajectory.png" in listed and cv2.imread(str(out / "trajectory.png")) is not None
    assert "no ATE" in err


def test_still_ground_truth_is_named_as_such(clip, tmp_path, capsys):
    folder, calib, poses = clip
    gt = tmp_path / "still.txt"
    gt.write_text(poses.read_text().splitlines(keepends=True)[0] * 3)
    out = tmp_path / "o"
    code, _, err = _run(["--images", folder, "--calib", calib, "--gt", gt, "--out", out], capsys)
    assert code == 0, err
    assert "ground truth (" in err and "does not move" in err and str(gt) in err
    assert "estimated positions" not in err
    s = json.loads((out / "summary.json").read_text())
    assert "does not move" in s["metrics_not_computed"] and "metrics" not in s
    assert (out / "trajectory.png").is_file()


@pytest.mark.parametrize("source", ["images", "video"])  # the source reads --gt / vo-run reads it
def test_nan_ground_truth_names_the_file(shared_data, clip, tmp_path, capsys, no_frames, source):
    folder, calib, poses = clip
    lines = poses.read_text().splitlines(keepends=True)[:3]
    lines[1] = " ".join(["nan"] * 12) + "\n"
    gt = tmp_path / "nan_poses.txt"
    gt.write_text("".join(lines))
    argv = (["--images", folder, "--calib", calib] if source == "images"
            else ["--video", _kitti_avi(shared_data, tmp_path / "v.avi", 3), "--fov", "90"])
    code, _, err = _run([*argv, "--gt", gt, "--out", tmp_path / "o"], capsys)
    line = _one_error_line(err)
    assert code == 2 and f"{gt}:2" in line and "NaN" in line


# --- 14: --threads ----------------------------------------------------------------------------------

def test_threads_flag_is_applied_and_recorded(clip, tmp_path, capsys, monkeypatch):
    import torch

    import vo_core.threads as threads
    folder, calib, _ = clip
    calls = []
    real = threads.configure_threads
    monkeypatch.setattr(threads, "configure_threads", lambda n=None: calls.append(n) or real(n))
    before = torch.get_num_threads(), cv2.getNumThreads()
    try:
        out = tmp_path / "o"
        code, _, err = _run(["--images", folder, "--calib", calib, "--threads", "2", "--out", out], capsys)
        assert code == 0, err
        assert calls == [2] and torch.get_num_threads() == 2 and cv2.getNumThreads() == 2
        assert json.loads((out / "summary.json").read_text())["threads"] == 2
        code, _, err = _run(["--images", folder, "--calib", calib, "--out", out, "--overwrite"], capsys)
        assert code == 0 and calls == [2, None]
        assert json.loads((out / "summary.json").read_text())["threads"] == default_threads()
    finally:
        torch.set_num_threads(before[0])
        cv2.setNumThreads(before[1])


def test_negative_threads_is_one_line(tmp_path, capsys, no_frames):
    code, _, err = _run(["--threads", "-1", "--out", tmp_path / "o"], capsys)
    assert code == 2 and "--threads" in _one_error_line(err)


def test_motion_flags_find_jumps_and_static_stretches():
    """A 1 m/frame drive with one 20 m jump and 5 held frames: both are named (summary.json 'motion')."""
    from vo_app.run_outputs import motion_flags

    z = np.concatenate([np.arange(10.0), np.full(5, 9.0), 29.0 + np.arange(10.0)])
    poses = np.repeat(np.eye(4)[None], len(z), axis=0)
    poses[:, 2, 3] = z
    flags = motion_flags(poses)
    assert flags["median_step"] == pytest.approx(1.0)
    assert flags["jumps"] == [15] and flags["static_frames"] == 5
    assert motion_flags(poses[:10]) == {"median_step": 1.0, "jumps": [], "static_frames": 0}
