"""Calibration parsers (vo_core.calib) against the real files in shared/data and known values."""

import cv2
import numpy as np
import pytest

from vo_core.calib import (Undistorter, camera_spec, fit_to_image, fov_warning,
                          k_from_projection, load_camera, read_calibration)
from vo_core.camera import Camera
from vo_core.errors import InputError
from vo_core.pose import so3_exp
from support import deny

# KITTI odometry seqs 00-02 (2011_10_03), documented in the shared folders' PROVENANCE.md.
KITTI00_K = np.array([[718.856, 0.0, 607.1928], [0.0, 718.856, 185.2157], [0.0, 0.0, 1.0]])

# A calib_cam_to_cam.txt in the layout of the KITTI raw archives, with the rectified values of
# camera 02 on 2011_09_26 (P_rect_02 / S_rect_02 as published in the raw data calibration).
CAM_TO_CAM = """calib_time: 09-Jan-2012 13:57:47
corner_dist: 9.950000e-02
S_00: 1.392000e+03 5.120000e+02
P_rect_00: 7.215377e+02 0.000000e+00 6.095593e+02 0.000000e+00 0.000000e+00 7.215377e+02 1.728540e+02 0.000000e+00 0.000000e+00 0.000000e+00 1.000000e+00 0.000000e+00
S_rect_00: 1.242000e+03 3.750000e+02
S_02: 1.392000e+03 5.120000e+02
P_rect_02: 7.215377e+02 0.000000e+00 6.095593e+02 4.485728e+01 0.000000e+00 7.215377e+02 1.728540e+02 2.163791e-01 0.000000e+00 0.000000e+00 1.000000e+00 2.745884e-03
S_rect_02: 1.242000e+03 3.750000e+02
"""


def one_line(err: pytest.ExceptionInfo) -> str:
    msg = str(err.value)
    assert "\n" not in msg and " — " in msg, msg  # problem — fix, on one line
    return msg


@pytest.mark.parametrize("folder", ["kitti00_f000-150_gray", "kitti01_f000-050_gray"])
def test_bare_kitti_projection_lines(shared_data, folder):
    path = shared_data / folder / "calib_P0P1.txt"
    cam = load_camera(path, 0, (1241, 376))
    np.testing.assert_allclose(cam.K, KITTI00_K, atol=1e-9)
    assert cam.size == (1241, 376) and not cam.guessed and np.all(cam.dist == 0)
    # Line 2 is P1 (right camera): same K, the baseline lives in the 4th column only.
    np.testing.assert_allclose(load_camera(path, 1, (1241, 376)).K, KITTI00_K, atol=1e-9)
    with pytest.raises(InputError) as err:
        load_camera(path, 2, (1241, 376))
    assert "2 projection lines" in one_line(err)


def test_keyed_kitti_calib_picks_camera(shared_data):
    # KITTI object calib: P0..P3 plus R0_rect/Tr_* lines; frame 000000 is 1224×370.
    path = shared_data / "kitti_object_lidar_depth_3frames/training/calib/000000.txt"
    rows = {ln.split(":")[0]: np.array(ln.split(":")[1].split(), float).reshape(3, 4)
            for ln in path.read_text().splitlines() if ln.startswith("P")}
    for n in range(4):
        cam = load_camera(path, n, (1224, 370))
        np.testing.assert_allclose(cam.K, rows[f"P{n}"][:, :3], atol=1e-9)
    assert load_camera(path, 2, (1224, 370)).fx == pytest.approx(707.0493)
    assert load_camera(path, 2, (1224, 370)).cx == pytest.approx(604.0814)
    with pytest.raises(InputError) as err:
        load_camera(path, 5, (1224, 370))
    assert "P5" in one_line(err) and "P0, P1, P2, P3" in str(err.value)


def test_kitti_raw_cam_to_cam(tmp_path):
    path = tmp_path / "calib_cam_to_cam.txt"
    path.write_text(CAM_TO_CAM)
    cam = load_camera(path, 2)
    assert cam.size == (1242, 375)
    np.testing.assert_allclose(cam.K, [[721.5377, 0, 609.5593], [0, 721.5377, 172.854], [0, 0, 1]], atol=1e-9)
    half = load_camera(path, 2, (621, 187))  # same aspect within 0.3 %: rescaled
    assert half.fx == pytest.approx(721.5377 * 621 / 1242)
    assert half.cy == pytest.approx((172.854 + 0.5) * 187 / 375 - 0.5)
    with pytest.raises(InputError) as err:
        load_camera(path, 3)
    assert "P_rect_03" in one_line(err)


def test_k_text_formats(tmp_path):
    K = np.array([[500.0, 0.0, 320.0], [0.0, 505.0, 240.0], [0.0, 0.0, 1.0]])
    p3 = tmp_path / "K.txt"
    np.savetxt(p3, K)
    p9 = tmp_path / "K9.txt"
    p9.write_text(" ".join(map(str, K.ravel())) + "\n")
    for p in (p3, p9):
        cam = load_camera(p, image_size=(640, 480))
        np.testing.assert_array_equal(cam.K, K)
        assert cam.size == (640, 480)
    with pytest.raises(InputError) as err:
        load_camera(p3, 1, (640, 480))
    assert "one camera matrix" in one_line(err)


def test_opencv_filestorage_yaml_written_by_opencv(tmp_path):
    K = np.array([[612.5, 0.0, 318.25], [0.0, 611.75, 241.5], [0.0, 0.0, 1.0]])
    dist = np.array([[0.11, -0.23, 0.001, -0.002, 0.05]])
    path = tmp_path / "cam.yaml"
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write("image_width", 640)
    fs.write("image_height", 480)
    fs.write("camera_matrix", K)
    fs.write("distortion_coefficients", dist)
    fs.release()
    cam = load_camera(path)
    np.testing.assert_allclose(cam.K, K)
    np.testing.assert_allclose(cam.dist, dist.ravel())
    assert cam.size == (640, 480)
    # Used on a 320×240 video of the same camera: rescaled.
    assert load_camera(path, image_size=(320, 240)).fx == pytest.approx(612.5 / 2)
    with pytest.raises(InputError) as err:
        load_camera(path, image_size=(640, 360))
    assert "aspect ratio" in one_line(err)


def test_ros_camera_info_yaml(tmp_path):
    path = tmp_path / "ost.yaml"
    path.write_text("image_width: 752\nimage_height: 480\ncamera_name: narrow\n"
                    "camera_matrix:\n  rows: 3\n  cols: 3\n  data: [458.6, 0, 367.2, 0, 457.3, 248.4, 0, 0, 1]\n"
                    "distortion_model: plumb_bob\n"
                    "distortion_coefficients:\n  rows: 1\n  cols: 5\n  data: [-0.28, 0.07, 0.0002, 0.00002, 0]\n")
    cam = load_camera(path)
    assert (cam.fx, cam.fy, cam.cx, cam.cy) == (458.6, 457.3, 367.2, 248.4)
    np.testing.assert_allclose(cam.dist, [-0.28, 0.07, 0.0002, 0.00002, 0])


def test_euroc_sensor_yaml(shared_data):
    cam = load_camera(shared_data / "euroc_v101_micro95/mav0/cam0/sensor.yaml")
    assert cam.size == (752, 480)
    assert (cam.fx, cam.fy, cam.cx, cam.cy) == (458.654, 457.296, 367.215, 248.375)
    np.testing.assert_allclose(cam.dist, [-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05, 0.0])


def test_projection_with_rotation_is_decomposed():
    K = np.array([[700.0, 0.0, 600.0], [0.0, 710.0, 180.0], [0.0, 0.0, 1.0]])
    R = so3_exp([0.1, -0.2, 0.05])
    P = 3.0 * K @ np.hstack([R, [[0.5], [0.1], [-0.2]]])  # arbitrary projective scale
    np.testing.assert_allclose(k_from_projection(P), K, atol=1e-6)


@pytest.mark.parametrize("content, needle", [
    ("this is not a calibration\n", "cannot parse"),
    ("1 2 3\n4 5\n", "cannot parse"),
    ("0 0 0\n0 0 0\n0 0 1\n", "singular"),
    ("-500 0 320\n0 500 240\n0 0 1\n", "focal lengths must be positive"),
    ("500 0 320\n0 -500 240\n0 0 1\n", "focal lengths must be positive"),
    # K[2,2] != 1 is refused (not silently used, not normalised): the file says which entry.
    ("500 0 320\n0 500 240\n0 0 2\n", "bottom row [0 0 2]"),
    ("500 0 320\n0 500 240\n0.1 0 1\n", "bottom row [0.1 0 1]"),
    # A principal point far outside the 640x480 image: another camera's or a typo.
    ("500 0 3200\n0 500 240\n0 0 1\n", "principal point (3200, 240) lies far outside"),
    ("500 0 320\n0 500 -400\n0 0 1\n", "principal point (320, -400) lies far outside"),
    ("P0: " + " ".join(["0"] * 12) + "\n", "singular"),
    ("P0: 1 2 3\n", "expected 12"),
])
def test_bad_calibration_files(tmp_path, content, needle):
    path = tmp_path / "bad.txt"
    path.write_text(content)
    with pytest.raises(InputError) as err:
        load_camera(path, 0, (640, 480))
    msg = one_line(err)
    assert needle in msg and str(path) in msg
    if "principal point" in needle:  # needs the image size: checked when the source knows it
        with pytest.raises(InputError, match="far outside"):
            camera_spec(calib=path)(640, 480)
        return
    with pytest.raises(InputError):  # camera_spec validates before any frame is read
        camera_spec(calib=path)


def test_bad_yaml_and_missing_file(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("camera_matrix: [1, 2\n")
    with pytest.raises(InputError) as err:
        load_camera(path)
    assert "not valid YAML" in one_line(err)
    path.write_text("foo: 1\n")
    with pytest.raises(InputError) as err:
        load_camera(path)
    assert "neither camera_matrix nor intrinsics" in one_line(err)
    with pytest.raises(InputError) as err:
        load_camera(tmp_path / "nope.txt")
    assert "not found" in one_line(err)
    with pytest.raises(InputError) as err:
        camera_spec(calib=tmp_path / "nope.txt")
    assert "not found" in one_line(err)


def test_fov_spec_and_warning():
    spec = camera_spec(fov=90.0)
    cam = spec(1240, 376)
    assert cam.guessed and cam.fx == pytest.approx(620.0) and cam.cx == pytest.approx(619.5)
    for bad in (10.0, 5.0, 170.0, 200.0):
        with pytest.raises(InputError) as err:
            camera_spec(fov=bad)
        assert "outside (10, 170)" in one_line(err)
    with pytest.raises(InputError) as err:
        camera_spec(calib="x.txt", fov=60)
    assert "both --calib and --fov" in one_line(err)
    text = fov_warning(70)
    assert "metric accuracy needs a real calibration" in text and "--fov 70" in text and "\n" not in text
    assert "metric accuracy needs a real calibration" in fov_warning()
    assert camera_spec() is None


def test_read_calibration_keeps_own_size(shared_data):
    K, dist, size = read_calibration(shared_data / "euroc_v101_micro95/mav0/cam0/sensor.yaml")
    assert size == (752, 480) and K[0, 0] == 458.654 and dist[0] == -0.28340811
    assert read_calibration(shared_data / "kitti00_f000-150_gray/calib_P0P1.txt")[2] is None


def test_fit_to_image():
    cam = Camera(K=KITTI00_K, width=1241, height=376)
    assert fit_to_image(cam, 1241, 376) is cam
    small = fit_to_image(cam, 620, 188)
    assert small.fx == pytest.approx(718.856 * 620 / 1241)
    with pytest.raises(InputError) as err:
        fit_to_image(cam, 640, 480)
    assert "another aspect ratio" in one_line(err)


def _distort(K, dist, uv):
    """Raw pixel of an undistorted pixel, radial-tangential model written out independently."""
    k1, k2, p1, p2, k3 = dist
    x = (uv[0] - K[0, 2]) / K[0, 0]
    y = (uv[1] - K[1, 2]) / K[1, 1]
    r2 = x * x + y * y
    radial = 1 + k1 * r2 + k2 * r2 ** 2 + k3 * r2 ** 3
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    return K[0, 0] * xd + K[0, 2], K[1, 1] * yd + K[1, 2]


def test_undistorter_moves_pixels_to_the_pinhole_position(shared_data):
    cam = load_camera(shared_data / "euroc_v101_micro95/mav0/cam0/sensor.yaml")
    undistort = Undistorter(cam)
    for target in [(120.0, 90.0), (640.0, 400.0), (367.0, 248.0)]:
        ud, vd = _distort(cam.K, cam.dist, target)
        raw = np.zeros((cam.height, cam.width), np.uint8)
        cv2.circle(raw, (int(round(ud * 16)), int(round(vd * 16))), 3 * 16, 255, -1, cv2.LINE_AA, shift=4)
        out = undistort(raw).astype(np.float64)
        v, u = np.mgrid[: out.shape[0], : out.shape[1]]
        centre = (np.sum(u * out) / out.sum(), np.sum(v * out) / out.sum())
        # Near the corners the raw pixel is ~30 px from its undistorted place; the dot lands there.
        assert np.hypot(centre[0] - target[0], centre[1] - target[1]) < 0.5, (target, centre, (ud, vd))
    assert np.hypot(*np.subtract(_distort(cam.K, cam.dist, (120.0, 90.0)), (120.0, 90.0))) > 20
    assert not Undistorter(cam.undistorted()).active


# --- issue 12: distortion models, non-numeric entries, unreadable files ----------------------------

FISHEYE_YAML = """%YAML:1.0
image_width: 640
image_height: 480
camera_matrix: !!opencv-matrix
  rows: 3
  cols: 3
  dt: d
  data: [280.0, 0.0, 320.0, 0.0, 280.0, 240.0, 0.0, 0.0, 1.0]
distortion_model: equidistant
distortion_coefficients: [-0.01, 0.02, -0.005, 0.001]
"""


def _distort_equidistant(K, dist, uv):
    """Raw pixel of an undistorted pixel, equidistant (Kannala-Brandt / OpenCV fisheye) written out."""
    k1, k2, k3, k4 = dist
    x = (uv[0] - K[0, 2]) / K[0, 0]
    y = (uv[1] - K[1, 2]) / K[1, 1]
    r = np.hypot(x, y)
    th = np.arctan(r)
    th_d = th * (1 + k1 * th ** 2 + k2 * th ** 4 + k3 * th ** 6 + k4 * th ** 8)
    s = th_d / r
    return K[0, 0] * x * s + K[0, 2], K[1, 1] * y * s + K[1, 2]


def _dot_centre(undistort, shape, raw_uv):
    raw = np.zeros(shape, np.uint8)
    cv2.circle(raw, (int(round(raw_uv[0] * 16)), int(round(raw_uv[1] * 16))), 3 * 16, 255, -1, cv2.LINE_AA, shift=4)
    out = undistort(raw).astype(np.float64)
    v, u = np.mgrid[: out.shape[0], : out.shape[1]]
    return np.sum(u * out) / out.sum(), np.sum(v * out) / out.sum()


@pytest.mark.parametrize("key", ["equidistant", "fisheye"])
def test_fisheye_yaml_is_undistorted_with_the_fisheye_model(tmp_path, key):
    path = tmp_path / "fisheye.yaml"
    path.write_text(FISHEYE_YAML.replace("equidistant", key))
    cam = load_camera(path)
    assert cam.dist_model == "equidistant" and cam.dist.tolist() == [-0.01, 0.02, -0.005, 0.001]
    undistort = Undistorter(cam)
    assert undistort.describe() == {"model": "equidistant", "coefficients": [-0.01, 0.02, -0.005, 0.001],
                                    "undistorted": True}
    for target in [(60.0, 50.0), (500.0, 400.0), (330.0, 250.0)]:
        raw_uv = _distort_equidistant(cam.K, cam.dist, target)
        centre = _dot_centre(undistort, (480, 640), raw_uv)
        assert np.hypot(centre[0] - target[0], centre[1] - target[1]) < 0.5, (target, centre)
    # Applied as radial-tangential (the old behaviour) the same corner dot lands tens of pixels off.
    raw_uv = _distort_equidistant(cam.K, cam.dist, (60.0, 50.0))
    assert np.hypot(raw_uv[0] - 60.0, raw_uv[1] - 50.0) > 20


@pytest.mark.parametrize("model", ["omni", "fov", "double_sphere"])
def test_unsupported_distortion_model_is_refused(tmp_path, model):
    path = tmp_path / "cam.yaml"
    path.write_text(FISHEYE_YAML.replace("equidistant", model))
    with pytest.raises(InputError) as err:
        load_camera(path)
    msg = one_line(err)
    assert f"distortion model {model!r} is not supported" in msg and str(path) in msg
    with pytest.raises(InputError):  # before any frame
        camera_spec(calib=path)


def test_euroc_style_equidistant_yaml(tmp_path):
    path = tmp_path / "sensor.yaml"
    path.write_text("camera_model: pinhole\nintrinsics: [190.0, 190.0, 254.0, 256.0]\n"
                    "distortion_model: equidistant\ndistortion_coefficients: [0.003, 0.002, -0.001, 0.0004]\n"
                    "resolution: [512, 512]\n")
    cam = load_camera(path)
    assert cam.dist_model == "equidistant" and cam.size == (512, 512)
    path.write_text(path.read_text().replace("[0.003, 0.002, -0.001, 0.0004]", "[0.003, 0.002, -0.001]"))
    with pytest.raises(InputError, match="takes 4 coefficients"):
        load_camera(path)


@pytest.mark.parametrize("old, new, key", [
    ("data: [280.0, 0.0, 320.0", "data: [280.0, 0.0, abc", "camera_matrix"),
    ("[-0.01, 0.02, -0.005, 0.001]", "[-0.01, x2, -0.005, 0.001]", "distortion_coefficients"),
    ("image_width: 640", "image_width: wide", "image_width"),
    ("rows: 3", "rows: three", None),  # the tag's own fields are not used; data decides
])
def test_non_numeric_yaml_entry_names_file_and_key(tmp_path, old, new, key):
    path = tmp_path / "cam.yaml"
    path.write_text(FISHEYE_YAML.replace(old, new))
    if key is None:
        assert load_camera(path).fx == 280.0
        return
    for call in (lambda: load_camera(path), lambda: camera_spec(calib=path)):
        with pytest.raises(InputError) as err:
            call()
        msg = one_line(err)
        assert str(path) in msg and key in msg and "non-numeric" in msg


def test_non_numeric_euroc_intrinsics(tmp_path):
    path = tmp_path / "sensor.yaml"
    path.write_text("intrinsics: [458.6, 457.3, cu, 248.4]\nresolution: [752, 480]\n")
    with pytest.raises(InputError) as err:
        load_camera(path)
    msg = one_line(err)
    assert "intrinsics" in msg and "'cu'" in msg and str(path) in msg


@pytest.mark.parametrize("name, text", [("K.txt", "500 0 320\n0 500 240\n0 0 1\n"), ("cam.yaml", FISHEYE_YAML)])
def test_unreadable_calibration_is_one_line(tmp_path, monkeypatch, name, text):
    path = tmp_path / name
    path.write_text(text)
    deny(monkeypatch, "read_text", path)
    with pytest.raises(InputError) as err:
        camera_spec(calib=path)
    msg = one_line(err)
    assert "permission denied" in msg and str(path) in msg and "chmod" in msg


def test_kalibr_orbslam_and_colmap_calibrations_are_read(tmp_path):
    """The files people have: a Kalibr camchain (cam0/cam1 nested), ORB-SLAM2 and ORB-SLAM3 settings,
    COLMAP cameras.txt; each gives the K, distortion model and size written in it."""
    from vo_core.calib import load_camera

    kalibr = tmp_path / "camchain.yaml"
    kalibr.write_text(
        "cam0:\n  camera_model: pinhole\n  intrinsics: [458.6, 457.3, 367.2, 248.4]\n"
        "  distortion_model: radtan\n  distortion_coeffs: [-0.28, 0.07, 0.0002, 0.00002]\n  resolution: [752, 480]\n"
        "cam1:\n  camera_model: pinhole\n  intrinsics: [457.6, 456.1, 379.9, 255.2]\n"
        "  distortion_model: equidistant\n  distortion_coeffs: [0.01, -0.002, 0.0003, -0.0001]\n  resolution: [752, 480]\n")
    c0, c1 = load_camera(kalibr, 0), load_camera(kalibr, 1)
    assert (c0.fx, c0.fy, c0.cx, c0.cy, c0.size) == (458.6, 457.3, 367.2, 248.4, (752, 480))
    assert c0.dist_model == "radtan" and c0.dist[0] == -0.28 and c0.dist[3] == 0.00002
    assert c1.dist_model == "equidistant" and c1.cx == 379.9 and list(c1.dist) == [0.01, -0.002, 0.0003, -0.0001]
    with pytest.raises(InputError, match="no cam2"):
        load_camera(kalibr, 2)

    orb3 = tmp_path / "orbslam3.yaml"
    orb3.write_text('%YAML:1.0\nCamera.type: "PinHole"\nCamera1.fx: 718.856\nCamera1.fy: 718.856\n'
                    "Camera1.cx: 607.1928\nCamera1.cy: 185.2157\nCamera1.k1: 0.0\nCamera1.k2: 0.0\n"
                    "Camera1.p1: 0.0\nCamera1.p2: 0.0\nCamera.width: 1241\nCamera.height: 376\nCamera.fps: 10\n")
    c = load_camera(orb3)
    assert (c.fx, c.cx, c.cy, c.size) == (718.856, 607.1928, 185.2157, (1241, 376)) and not c.distorted
    orb2 = tmp_path / "orbslam2.yaml"
    orb2.write_text("%YAML:1.0\nCamera.fx: 500.0\nCamera.fy: 501.0\nCamera.cx: 320.0\nCamera.cy: 240.0\n"
                    "Camera.k1: -0.1\nCamera.k2: 0.01\nCamera.p1: 0.0\nCamera.p2: 0.0\n"
                    "Camera.width: 640\nCamera.height: 480\n")
    c = load_camera(orb2)
    assert (c.fy, c.size, c.dist_model, c.dist[0]) == (501.0, (640, 480), "radtan", -0.1)
    kb = tmp_path / "orbslam3_fisheye.yaml"
    kb.write_text(orb3.read_text().replace('"PinHole"', '"KannalaBrandt8"').replace("Camera1.p1: 0.0\nCamera1.p2: 0.0\n",
                                                                                 "Camera1.k3: 0.001\nCamera1.k4: 0.0002\n"))
    assert load_camera(kb).dist_model == "equidistant"
    (tmp_path / "rect.yaml").write_text('%YAML:1.0\nCamera.type: "Rectified"\nCamera1.fx: 1\n')
    with pytest.raises(InputError, match="Camera.type"):
        load_camera(tmp_path / "rect.yaml")

    colmap = tmp_path / "cameras.txt"
    colmap.write_text("# Camera list with one line of data per camera:\n#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n"
                      "1 PINHOLE 1241 376 718.856 718.856 607.1928 185.2157\n"
                      "2 OPENCV_FISHEYE 1280 720 400.0 401.0 640.0 360.0 0.1 0.01 0.001 0.0001\n"
                      "3 SIMPLE_RADIAL 640 480 500.0 320.0 240.0 -0.05\n")
    c = load_camera(colmap, 0)
    assert (c.fx, c.fy, c.cx, c.cy, c.size, c.distorted) == (718.856, 718.856, 607.1928, 185.2157, (1241, 376), False)
    f = load_camera(colmap, 1)
    assert f.dist_model == "equidistant" and (f.fy, f.size) == (401.0, (1280, 720))
    r = load_camera(colmap, 2)
    assert (r.fx, r.fy, r.dist[0]) == (500.0, 500.0, -0.05)
    (tmp_path / "full.txt").write_text("1 FULL_OPENCV 640 480 1 1 1 1 0 0 0 0 0 0 0 0\n")
    with pytest.raises(InputError, match="FULL_OPENCV is not supported"):
        load_camera(tmp_path / "full.txt")
