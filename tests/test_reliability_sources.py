"""Issue 12, the source side: distorted calibrations are undistorted for --images and --video, a
truncated video says what it promised and what decoded, unreadable inputs are one-line errors."""

import builtins
from pathlib import Path

import cv2
import numpy as np
import pytest

from vo_core.calib import Undistorter, load_camera
from vo_core.camera import Camera
from vo_core.errors import InputError
from vo_core.sources import open_source
from vo_core.sources.base import SourceOptions
from vo_core.sources.video import VideoSource

W, H = 160, 120

RADTAN_YAML = f"""image_width: {W}
image_height: {H}
camera_matrix: {{rows: 3, cols: 3, data: [100.0, 0.0, 80.0, 0.0, 100.0, 60.0, 0.0, 0.0, 1.0]}}
distortion_model: plumb_bob
distortion_coefficients: {{rows: 1, cols: 5, data: [-0.3, 0.1, 0.001, -0.001, 0.0]}}
"""
FISHEYE_YAML = f"""image_width: {W}
image_height: {H}
camera_matrix: {{rows: 3, cols: 3, data: [70.0, 0.0, 80.0, 0.0, 70.0, 60.0, 0.0, 0.0, 1.0]}}
distortion_model: equidistant
distortion_coefficients: [0.05, -0.02, 0.01, -0.002]
"""


def _grid_image(seed: int) -> np.ndarray:
    img = np.full((H, W), 40, np.uint8)
    for x in range(0, W, 16):
        cv2.line(img, (x, 0), (x, H - 1), 220, 1)
    for y in range(0, H, 16):
        cv2.line(img, (0, y), (W - 1, y), 220, 1)
    cv2.circle(img, (20 + seed, 20), 5, 255, -1)
    return img


@pytest.fixture()
def image_folder(tmp_path):
    d = tmp_path / "imgs"
    d.mkdir()
    for i in range(3):
        cv2.imwrite(str(d / f"{i:06d}.png"), _grid_image(i))
    return d


@pytest.mark.parametrize("text, model", [(RADTAN_YAML, "radtan"), (FISHEYE_YAML, "equidistant")])
def test_image_folder_frames_are_undistorted(image_folder, tmp_path, text, model):
    calib = tmp_path / "cam.yaml"
    calib.write_text(text)
    src = open_source(images=image_folder, calib=calib)
    raw_cam = load_camera(calib, 0, (W, H))
    assert raw_cam.dist_model == model
    assert not src.camera.distorted  # the yielded camera is the undistorted pinhole one
    np.testing.assert_allclose(src.camera.K, raw_cam.K)
    expected = Undistorter(raw_cam)(cv2.imread(str(image_folder / "000001.png"), cv2.IMREAD_UNCHANGED))
    frames = list(src)
    np.testing.assert_array_equal(frames[1].image, expected)
    raw = cv2.imread(str(image_folder / "000001.png"), cv2.IMREAD_UNCHANGED)
    assert np.mean(np.abs(frames[1].image.astype(int) - raw)) > 5  # really remapped
    np.testing.assert_array_equal(src.image(1), expected)  # random access agrees
    d = src.distortion()
    assert d["model"] == model and d["undistorted"] and d["coefficients"] == raw_cam.dist.tolist()


def test_undistorted_frames_with_resize(image_folder, tmp_path):
    calib = tmp_path / "cam.yaml"
    calib.write_text(FISHEYE_YAML)
    src = open_source(images=image_folder, calib=calib, resize=(80, 60))
    raw_cam = load_camera(calib, 0, (W, H))
    expected = cv2.resize(Undistorter(raw_cam)(_read(image_folder / "000000.png")), (80, 60),
                          interpolation=cv2.INTER_AREA)
    np.testing.assert_array_equal(next(iter(src)).image, expected)
    assert src.camera.size == (80, 60) and not src.camera.distorted


def _read(p):
    return cv2.imread(str(p), cv2.IMREAD_UNCHANGED)


def _write_avi(path: Path, n: int, size=(W, H)) -> None:
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10, size)
    assert w.isOpened()
    for i in range(n):
        w.write(cv2.cvtColor(cv2.resize(_grid_image(i % 40), size), cv2.COLOR_GRAY2BGR))
    w.release()


def test_video_frames_are_undistorted(tmp_path):
    video = tmp_path / "v.avi"
    _write_avi(video, 4)
    calib = tmp_path / "cam.yaml"
    calib.write_text(RADTAN_YAML)
    src = open_source(video=video, calib=calib)
    frames = list(src)
    assert len(frames) == 4 and not src.camera.distorted
    cap = cv2.VideoCapture(str(video))
    ok, raw = cap.read()
    cap.release()
    expected = Undistorter(load_camera(calib, 0, (W, H)))(raw)
    np.testing.assert_array_equal(frames[0].image, expected)
    assert src.distortion()["model"] == "radtan" and src.distortion()["undistorted"]


def test_video_without_distortion_is_untouched(tmp_path):
    video = tmp_path / "v.avi"
    _write_avi(video, 2)
    src = open_source(video=video, fov=90)
    assert src.distortion() == {"model": "none", "coefficients": [0.0] * 5, "undistorted": False}


def test_truncated_video_says_promised_and_decoded(tmp_path):
    full = tmp_path / "full.avi"
    _write_avi(full, 40)
    half = tmp_path / "half.avi"  # AVI keeps its header (frame count) at the front: cut it in half
    data = full.read_bytes()
    half.write_bytes(data[: len(data) // 2])
    src = VideoSource(half, _fov)
    assert len(src) == 40  # what the container promises, before decoding
    frames = list(src)
    assert 5 < len(frames) < 40
    assert src.truncated and src.frames_decoded == len(frames)
    (warning,) = src.warnings()
    assert "promised 40 frames" in warning and f"only {len(frames)} decoded" in warning and "truncated" in warning
    d = src.describe()
    assert d["container_frames"] == 40 and d["frames_decoded"] == len(frames) and d["truncated"] is True
    # The complete file: no warning, and the counts agree.
    whole = VideoSource(full, _fov)
    assert len(list(whole)) == 40 and whole.warnings() == [] and whole.describe()["frames_decoded"] == 40
    # A run that stops early by --max-frames is not a truncated file.
    short = VideoSource(full, _fov, options=SourceOptions(max_frames=5))
    assert len(list(short)) == 5 and short.warnings() == [] and not short.truncated


def _fov(w, h):
    return Camera.from_fov(w, h, 90.0)


def _deny_open(monkeypatch, denied: Path):
    real = builtins.open

    def fake(file, *a, **k):
        if Path(str(file)) == denied:
            raise PermissionError(13, "Permission denied", str(file))
        return real(file, *a, **k)

    monkeypatch.setattr(builtins, "open", fake)


def _one_line(err) -> str:
    msg = str(err.value)
    assert "\n" not in msg and " — " in msg
    return msg


def test_unreadable_image_is_one_line_before_the_first_frame(image_folder, monkeypatch):
    _deny_open(monkeypatch, image_folder / "000002.png")
    with pytest.raises(InputError) as err:
        open_source(images=image_folder, fov=90)
    msg = _one_line(err)
    assert "permission denied" in msg and "000002.png" in msg and "chmod u+r" in msg


def test_image_made_unreadable_during_the_run(image_folder, monkeypatch):
    src = open_source(images=image_folder, fov=90)
    _deny_open(monkeypatch, image_folder / "000001.png")
    with pytest.raises(InputError) as err:
        list(src)
    assert "permission denied reading image" in _one_line(err) and "000001.png" in str(err.value)


def test_unreadable_image_folder(image_folder, monkeypatch):
    real = Path.iterdir

    def denied(self):
        if self == image_folder:
            raise PermissionError(13, "Permission denied", str(self))
        return real(self)

    monkeypatch.setattr(Path, "iterdir", denied)
    with pytest.raises(InputError) as err:
        open_source(images=image_folder, fov=90)
    msg = _one_line(err)
    assert "permission denied reading image folder" in msg and "chmod u+rx" in msg


def test_unreadable_video(tmp_path, monkeypatch):
    video = tmp_path / "v.avi"
    _write_avi(video, 2)
    _deny_open(monkeypatch, video)
    with pytest.raises(InputError) as err:
        open_source(video=video, fov=90)
    assert "permission denied reading video" in _one_line(err)


def test_text_file_is_refused_as_a_video(tmp_path, shared_data):
    """FFmpeg's tty demuxer would decode a text file as frames of rendered text."""
    from vo_core.errors import InputError
    from vo_core.sources.factory import open_source

    text = tmp_path / "notes.mp4"
    text.write_text("frame list\n" * 300 + "héllo\n")
    with pytest.raises(InputError, match="is a text file, not a video") as err:
        open_source(video=text, fov=60)
    assert "\n" not in str(err.value)
    # A real video still opens.
    video = shared_data / "kitti01_f000-050_gray" / "derived_kitti01_f000-050_10fps.mp4"
    assert len(open_source(video=video, fov=60)) == 51
