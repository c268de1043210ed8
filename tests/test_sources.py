"""Frame sources on the real data in shared/data: sizes, counts, K, timestamps and ground truth.

Layouts that shared/data does not hold as such (KITTI odometry root, KITTI raw drive, EuRoC with an
ASL ground-truth csv) are built in tmp_path from symlinks to the real files.
"""

import argparse
import os
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml
from evo.core.transformations import quaternion_matrix
from evo.tools import file_interface

from vo_core.camera import Camera
from vo_core.errors import InputError
from vo_core.pose import invert, make_pose, so3_exp
from vo_core.sources import (EurocSource, ImageFolderSource, KittiOdometrySource, KittiRawSource,
                            SourceOptions, TumSource, VideoSource, add_source_arguments, open_source,
                            read_split, source_from_args)
from vo_core.sources.association import AssociationConfig, associate, load_association_config
from vo_core.sources.euroc import read_asl_groundtruth
from vo_core.sources.images import image_size, natural_key, read_times
from vo_core.sources.kitti_raw import parse_raw_timestamp

KITTI_FX, KITTI_CX, KITTI_CY = 718.856, 607.1928, 185.2157
# KITTI odometry seq 00-02 P2 (left colour camera), as in the official calib.txt of seq 00.
KITTI00_P2 = ("7.188560000000e+02 0.000000000000e+00 6.071928000000e+02 4.538225000000e+01 "
              "0.000000000000e+00 7.188560000000e+02 1.852157000000e+02 -1.130887000000e-01 "
              "0.000000000000e+00 0.000000000000e+00 1.000000000000e+00 3.779761000000e-03")
VIDEO = "kitti01_f000-050_gray/derived_kitti01_f000-050_10fps.mp4"


def one_line(err: pytest.ExceptionInfo) -> str:
    msg = str(err.value)
    assert "\n" not in msg and " — " in msg, msg
    return msg


def kitti_poses(path: Path) -> np.ndarray:
    """N×4×4 from a KITTI pose file, read independently of vo_app."""
    rows = np.loadtxt(path).reshape(-1, 3, 4)
    out = np.tile(np.eye(4), (len(rows), 1, 1))
    out[:, :3] = rows
    return out


def rebased(P: np.ndarray) -> np.ndarray:
    return invert(P[0])[None] @ P


# --- image folders --------------------------------------------------------------------------------

def test_kitti_clip_folder_uses_its_times_poses_and_calib(shared_data):
    clip = shared_data / "kitti00_f000-150_gray"
    src = ImageFolderSource(clip)
    assert len(src) == 151 and src.camera.size == (1241, 376)
    assert (src.camera.fx, src.camera.cx, src.camera.cy) == (KITTI_FX, KITTI_CX, KITTI_CY)
    ts = src.timestamps()
    assert ts[0] == 0.0 and ts[1] == pytest.approx(0.1037359) and ts[150] == pytest.approx(np.loadtxt(clip / "times.txt")[150])
    gt = src.ground_truth()
    np.testing.assert_allclose(gt, rebased(kitti_poses(clip / "poses.txt")), atol=1e-12)
    np.testing.assert_allclose(gt[0], np.eye(4), atol=1e-6)  # KITTI stores 7 digits: R is orthonormal to 1e-7
    path_len = np.linalg.norm(np.diff(gt[:, :3, 3], axis=0), axis=1).sum()
    assert 109.5 < path_len < 110.3  # PROVENANCE: 109.9 m in 151 frames
    frames = list(ImageFolderSource(clip, options=SourceOptions(stride=50)))
    assert [f.index for f in frames] == [0, 50, 100, 150]
    ref = cv2.imread(str(clip / "image_0/000100.png"), cv2.IMREAD_GRAYSCALE)
    assert frames[2].image.shape == (376, 1241) and np.array_equal(frames[2].image, ref)
    np.testing.assert_allclose(frames[2].T_world_cam, rebased(kitti_poses(clip / "poses.txt"))[100], atol=1e-12)


def test_image_folder_with_calib_times_gt_and_resize(shared_data, tmp_path):
    clip = shared_data / "kitti01_f000-050_gray"
    times = tmp_path / "times.txt"
    times.write_text("".join(f"{k:06d}.png {0.1 * k:.3f}\n" for k in range(51)))
    src = open_source(images=clip / "image_0", calib=clip / "calib_P0P1.txt", times=times,
                      gt=clip / "poses.txt", resize="416x128", max_frames=20, stride=2)
    assert len(src) == 20
    frames = list(src)
    assert [f.index for f in frames] == list(range(0, 40, 2))
    f = frames[5]
    assert f.image.shape == (128, 416) and f.timestamp == pytest.approx(1.0)
    assert f.camera.fx == pytest.approx(KITTI_FX * 416 / 1241)
    assert f.camera.cx == pytest.approx((KITTI_CX + 0.5) * 416 / 1241 - 0.5)
    gt = kitti_poses(clip / "poses.txt")
    np.testing.assert_allclose(f.T_world_cam, invert(gt[0]) @ gt[10], atol=1e-12)
    # Seq 01 starts on the highway at ~1 m/frame: frame 10 is 8-12 m ahead along +z.
    assert 8.0 < f.T_world_cam[2, 3] < 12.0


def test_natural_sort_and_times_forms(shared_data, tmp_path):
    src_dir = shared_data / "kitti00_f000-150_gray/image_0"
    folder = tmp_path / "imgs"
    folder.mkdir()
    for name, k in [("img10.png", 10), ("img2.png", 2), ("img1.png", 1)]:
        os.symlink(src_dir / f"{k:06d}.png", folder / name)
    assert sorted(["img10", "img2", "img1"], key=natural_key) == ["img1", "img2", "img10"]
    (tmp_path / "t.txt").write_text("0.5\n0.6\n0.9\n")
    src = ImageFolderSource(folder, camera=lambda w, h: Camera.from_fov(w, h, 80),
                            times=tmp_path / "t.txt")
    frames = list(src)
    ref = cv2.imread(str(src_dir / "000010.png"), cv2.IMREAD_GRAYSCALE)
    assert [f.timestamp for f in frames] == [0.5, 0.6, 0.9] and np.array_equal(frames[2].image, ref)
    names = ["img1.png", "img2.png", "img10.png"]
    (tmp_path / "named.txt").write_text("img10 3.0\n1.0 img1.png\nimg2.png 2.0\n")  # any order, either column
    np.testing.assert_array_equal(read_times(tmp_path / "named.txt", names), [1.0, 2.0, 3.0])
    bad = {"short.txt": ("0.1\n0.2\n", "2 timestamps but the folder has 3"),
           "order.txt": ("0.1\n0.3\n0.2\n", "not increasing at image img10.png"),
           "junk.txt": ("a b c\n", "neither a timestamp"),
           "miss.txt": ("img1 1\nimg2 2\n", "no timestamp for image img10.png")}
    for fname, (text, needle) in bad.items():
        (tmp_path / fname).write_text(text)
        with pytest.raises(InputError) as err:
            read_times(tmp_path / fname, names)
        assert needle in one_line(err)


def test_image_size_from_headers(shared_data, tmp_path):
    png = shared_data / "kitti00_f000-150_gray/image_0/000000.png"
    assert image_size(png) == (1241, 376)
    img = cv2.imread(str(shared_data / "tum_fr3_long_office_household_sparse/rgb_pyslam/1341847984.106759.png"))
    for ext in (".jpg", ".bmp"):
        cv2.imwrite(str(tmp_path / f"a{ext}"), img[:300, :500])
        assert image_size(tmp_path / f"a{ext}") == (500, 300)


def test_image_folder_bad_inputs(shared_data, tmp_path):
    with pytest.raises(InputError) as err:
        ImageFolderSource(tmp_path / "missing", camera=lambda w, h: None)
    assert "not found" in one_line(err)
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError) as err:
        open_source(images=tmp_path / "empty", fov=60)
    assert "no images" in one_line(err)
    mixed = tmp_path / "mixed"
    mixed.mkdir()
    os.symlink(shared_data / "kitti00_f000-150_gray/image_0/000000.png", mixed / "a_000.png")
    os.symlink(shared_data / "tum_fr3_long_office_household_sparse/rgb_pyslam/1341847984.106759.png", mixed / "b_001.png")
    os.symlink(shared_data / "kitti00_f000-150_gray/image_0/000001.png", mixed / "c_002.png")
    with pytest.raises(InputError) as err:
        open_source(images=mixed, fov=60)
    msg = one_line(err)
    assert "mixed sizes" in msg and "b_001.png is 640x480" in msg and "1241x376" in msg
    with pytest.raises(InputError) as err:  # a plain folder has no intrinsics
        open_source(images=shared_data / "kitti00_f000-150_gray/image_0")
    assert "--calib FILE" in one_line(err) and "--fov DEG" in str(err.value)
    with pytest.raises(InputError) as err:  # pose file of another clip (51 poses, 151 images)
        open_source(images=shared_data / "kitti00_f000-150_gray/image_0", fov=60,
                    gt=shared_data / "kitti01_f000-050_gray/poses.txt")
    assert "poses for 51 frames but the folder has 151 images" in one_line(err)


# --- KITTI odometry -------------------------------------------------------------------------------

@pytest.fixture
def kitti_root(shared_data, tmp_path):
    """ROOT/sequences/{00,01} + ROOT/poses/{00,01}.txt from symlinks to the shared clips."""
    root = tmp_path / "kitti"
    for seq, clip in (("00", "kitti00_f000-150_gray"), ("01", "kitti01_f000-050_gray")):
        d = root / "sequences" / seq
        d.mkdir(parents=True)
        os.symlink(shared_data / clip / "image_0", d / "image_0")
        p0, p1 = (shared_data / clip / "calib_P0P1.txt").read_text().split("\n")[:2]
        (d / "calib.txt").write_text(f"P0: {p0}\nP1: {p1}\nP2: {KITTI00_P2}\n")
        if (shared_data / clip / "times.txt").is_file():
            os.symlink(shared_data / clip / "times.txt", d / "times.txt")
        (root / "poses").mkdir(exist_ok=True)
        os.symlink(shared_data / clip / "poses.txt", root / "poses" / f"{seq}.txt")
    return root


def test_kitti_odometry_sequences(kitti_root, shared_data):
    s00 = open_source(kitti=kitti_root, seq="00")
    assert isinstance(s00, KittiOdometrySource) and len(s00) == 151
    assert s00.camera.size == (1241, 376) and s00.camera.fx == KITTI_FX and s00.camera.cy == KITTI_CY
    assert s00.timestamps()[100] == pytest.approx(np.loadtxt(shared_data / "kitti00_f000-150_gray/times.txt")[100])
    np.testing.assert_allclose(s00.ground_truth()[150][:3, 3], [18.15651, -3.696455, 89.92948], atol=1e-4)
    s01 = KittiOdometrySource(kitti_root, 1, options=SourceOptions(max_frames=5))
    frames = list(s01)
    assert len(s01) == 5 and [f.timestamp for f in frames] == [0.0, 1.0, 2.0, 3.0, 4.0]  # no times.txt
    assert frames[0].image.shape == (376, 1241)
    gt01 = kitti_poses(shared_data / "kitti01_f000-050_gray/poses.txt")
    np.testing.assert_allclose(frames[4].T_world_cam, invert(gt01[0]) @ gt01[4], atol=1e-12)
    assert s01.describe()["seq"] == "01"


def test_kitti_odometry_colour_camera_gt_has_the_lever_arm(kitti_root, shared_data):
    os.symlink(shared_data / "kitti00_f000-150_gray/image_0", kitti_root / "sequences/00/image_2")  # stand-in
    src = KittiOdometrySource(kitti_root, "00", cam=2)
    assert src.camera.fx == KITTI_FX
    gt0 = kitti_poses(shared_data / "kitti00_f000-150_gray/poses.txt")
    gt2 = src.ground_truth()
    np.testing.assert_allclose(gt2[0], np.eye(4), atol=1e-6)
    # cam2 sits ~6 cm left of cam0 (x = −t, t = K⁻¹·P2[:, 3]); its centre moves with cam0's rotation.
    t = np.linalg.solve(np.array(KITTI00_P2.split(), float).reshape(3, 4)[:, :3],
                        np.array(KITTI00_P2.split(), float).reshape(3, 4)[:, 3])
    assert 0.059 < t[0] < 0.061
    lever = np.array([-t[0], -t[1], -t[2], 1.0])
    for k in (50, 120, 150):
        centre_world = gt0[k] @ lever  # cam2 centre in the world (cam0 at frame 0)
        centre_in_cam2_0 = np.linalg.solve(gt0[0] @ make_pose(np.eye(3), -t), centre_world)
        # 7-digit KITTI rotations: a rigid and a general inverse of pose 0 differ by ~1e-5 m at 90 m.
        np.testing.assert_allclose(gt2[k][:3, 3], centre_in_cam2_0[:3], atol=3e-5)
        np.testing.assert_allclose(gt2[k][:3, :3], gt0[k][:3, :3], atol=1e-6)
    # The turn (frames 100-130, ~90°) makes the lever arm visible: cam2's path differs from cam0's.
    assert np.linalg.norm(gt2[150][:3, 3] - gt0[150][:3, 3]) > 0.05


def test_kitti_odometry_bad_inputs(kitti_root, tmp_path):
    with pytest.raises(InputError) as err:
        open_source(kitti=kitti_root, seq="07")
    assert "no sequence 07" in one_line(err) and "00, 01" in str(err.value)
    with pytest.raises(InputError) as err:
        open_source(kitti=kitti_root)
    assert "needs --seq" in one_line(err)
    with pytest.raises(InputError) as err:
        open_source(kitti=kitti_root, seq="00", cam=3)
    assert "image_3" in one_line(err)
    with pytest.raises(InputError) as err:
        open_source(kitti=tmp_path / "nowhere", seq="00")
    assert "not found" in one_line(err)
    with pytest.raises(InputError) as err:
        open_source(kitti=kitti_root, seq="00", calib="x.txt")
    assert "--calib is not used with --kitti" in one_line(err)
    (kitti_root / "poses/01.txt").unlink()
    assert KittiOdometrySource(kitti_root, "01").ground_truth() is None


# --- KITTI raw ------------------------------------------------------------------------------------

RAW_CALIB = """calib_time: 09-Jan-2012 13:57:47
corner_dist: 9.950000e-02
P_rect_00: 7.188560e+02 0.000000e+00 6.071928e+02 0.000000e+00 0.000000e+00 7.188560e+02 1.852157e+02 0.000000e+00 0.000000e+00 0.000000e+00 1.000000e+00 0.000000e+00
S_rect_02: 1.241000e+03 3.760000e+02
P_rect_02: 7.188560e+02 0.000000e+00 6.071928e+02 4.538225e+01 0.000000e+00 7.188560e+02 1.852157e+02 -1.130887e-01 0.000000e+00 0.000000e+00 1.000000e+00 3.779761e-03
"""


@pytest.fixture
def raw_drive(shared_data, tmp_path):
    """<root>/2011_10_03/2011_10_03_drive_0027_sync with 10 frames of seq 00 as image_02 (stand-in;
    seq 00 is that drive) and a calib_cam_to_cam.txt holding its rectified values."""
    date = tmp_path / "raw" / "2011_10_03"
    data = date / "2011_10_03_drive_0027_sync" / "image_02" / "data"
    data.mkdir(parents=True)
    for k in range(10):
        os.symlink(shared_data / f"kitti00_f000-150_gray/image_0/{k:06d}.png", data / f"{k:010d}.png")
    (date / "calib_cam_to_cam.txt").write_text(RAW_CALIB)
    (data.parent / "timestamps.txt").write_text(
        "".join(f"2011-10-03 12:55:{34 + k // 10:02d}.{(k % 10) * 103735900 + 1234:09d}\n" for k in range(10)))
    return data.parent.parent


def test_kitti_raw_drive(raw_drive):
    src = open_source(kitti_raw=raw_drive)
    assert isinstance(src, KittiRawSource) and len(src) == 10
    assert src.camera.size == (1241, 376) and src.camera.fx == KITTI_FX and src.camera.cx == KITTI_CX
    assert src.ground_truth() is None
    ts = src.timestamps()
    assert ts[0] == pytest.approx(parse_raw_timestamp("2011-10-03 12:55:34.000001234"), abs=1e-6)
    np.testing.assert_allclose(np.diff(ts), 0.1037359, atol=1e-6)
    f = next(iter(KittiRawSource(raw_drive, options=SourceOptions(resize=(621, 188)))))
    assert f.image.shape == (188, 621) and f.camera.fx == pytest.approx(KITTI_FX * 621 / 1241)
    assert parse_raw_timestamp("2011-09-26 13:02:25.964389445") == pytest.approx(1317042145.964389445, abs=1e-6)
    with pytest.raises(InputError) as err:
        KittiRawSource(raw_drive, cam=3)
    assert "image_03" in one_line(err)
    (raw_drive.parent / "calib_cam_to_cam.txt").unlink()
    with pytest.raises(InputError) as err:
        KittiRawSource(raw_drive)
    assert "calib_cam_to_cam.txt not found" in one_line(err)


def test_split_file(raw_drive, tmp_path):
    split = tmp_path / "train_files.txt"
    split.write_text("2011_10_03/2011_10_03_drive_0027_sync 0000000005 l\n"
                     "2011_10_03/2011_10_03_drive_0027_sync 9 r\n"
                     "2011_09_26/2011_09_26_drive_0001_sync 0000000003\n")
    entries = read_split(split)
    assert [(e.frame, e.side, e.cam) for e in entries] == [(5, "l", 2), (9, "r", 3), (3, "l", 2)]
    root = raw_drive.parent.parent
    p = entries[0].image_path(root)
    assert p == raw_drive / "image_02/data/0000000005.png" and p.is_file()
    assert entries[1].image_path(root, ".jpg").name == "0000000009.jpg"
    assert entries[0].calib_path(root) == raw_drive.parent / "calib_cam_to_cam.txt"
    split.write_text("2011_10_03/2011_10_03_drive_0027_sync five l\n")
    with pytest.raises(InputError) as err:
        read_split(split)
    assert ":1 is not a split line" in one_line(err)


# --- video ----------------------------------------------------------------------------------------

def test_video_frames_timestamps_and_k(shared_data):
    clip = shared_data / "kitti01_f000-050_gray"
    src = open_source(video=clip / VIDEO.split("/")[1], calib=clip / "calib_P0P1.txt")
    assert isinstance(src, VideoSource) and len(src) == 51 and src.fps == 10.0
    # mp4v needs an even width: the encoder dropped KITTI's last column (1241 → 1240).
    assert src.camera.size == (1240, 376) and src.camera.fx == KITTI_FX and src.camera.cx == KITTI_CX
    frames = list(src)
    assert len(frames) == 51 and [f.index for f in frames] == list(range(51))
    np.testing.assert_allclose([f.timestamp for f in frames], np.arange(51) * 0.1, atol=1e-9)
    for k in (0, 25, 50):
        png = cv2.imread(str(clip / f"image_0/{k:06d}.png"), cv2.IMREAD_GRAYSCALE)[:, :1240].astype(float)
        assert np.abs(frames[k].gray.astype(float) - png).mean() < 4.0  # lossy mp4v
        other = cv2.imread(str(clip / f"image_0/{(k + 5) % 51:06d}.png"), cv2.IMREAD_GRAYSCALE)[:, :1240]
        assert np.abs(frames[k].gray.astype(float) - other).mean() > 10.0


def test_video_stride_max_frames_resize(shared_data):
    clip = shared_data / "kitti01_f000-050_gray"
    src = open_source(video=clip / VIDEO.split("/")[1], calib=clip / "calib_P0P1.txt",
                      stride=3, max_frames=10, resize="620x188")
    assert len(src) == 10
    frames = list(src)
    assert [f.index for f in frames] == list(range(0, 30, 3))
    assert frames[-1].timestamp == pytest.approx(2.7)
    assert frames[0].image.shape == (188, 620, 3)
    cam = frames[0].camera
    assert cam.fx == pytest.approx(KITTI_FX / 2) and cam.cx == pytest.approx((KITTI_CX + 0.5) / 2 - 0.5)
    png = cv2.resize(cv2.imread(str(clip / "image_0/000027.png"), 0)[:, :1240], (620, 188), interpolation=cv2.INTER_AREA)
    assert np.abs(frames[-1].gray.astype(float) - png).mean() < 4.0
    fov = open_source(video=clip / VIDEO.split("/")[1], fov=90)
    assert fov.camera.guessed and fov.camera.fx == pytest.approx(620.0)


def test_video_reads_its_ground_truth(shared_data, tmp_path):
    """``--video X --gt poses.txt``: each frame carries its line's pose, re-based on the first yielded
    frame, exactly as the image folder of the same clip gives them; a pose file of another length is
    refused in one line."""
    clip = shared_data / "kitti01_f000-050_gray"
    video = open_source(video=clip / VIDEO.split("/")[1], calib=clip / "calib_P0P1.txt", gt=clip / "poses.txt",
                        stride=2, max_frames=10)
    images = open_source(images=clip, calib=clip / "calib_P0P1.txt", stride=2, max_frames=10)
    np.testing.assert_allclose(video.ground_truth(), images.ground_truth(), atol=1e-12)
    frames = list(video)
    np.testing.assert_allclose(np.stack([f.T_world_cam for f in frames]), images.ground_truth(), atol=1e-12)
    short = tmp_path / "short.txt"
    short.write_text("\n".join((clip / "poses.txt").read_text().splitlines()[:20]) + "\n")
    with pytest.raises(InputError) as err:
        open_source(video=clip / VIDEO.split("/")[1], calib=clip / "calib_P0P1.txt", gt=short)
    assert "poses for 20 frames" in one_line(err) and "51" in one_line(err)


def test_video_bad_inputs(shared_data, tmp_path):
    with pytest.raises(InputError) as err:
        open_source(video=tmp_path / "none.mp4", fov=60)
    assert "video not found" in one_line(err)
    (tmp_path / "empty.mp4").write_bytes(b"")
    (tmp_path / "junk.mp4").write_bytes(os.urandom(4096))
    for name in ("empty.mp4", "junk.mp4"):
        with pytest.raises(InputError) as err:
            open_source(video=tmp_path / name, fov=60)
        assert name in one_line(err)
    # A valid container with no frame in it.
    w = cv2.VideoWriter(str(tmp_path / "noframes.avi"), cv2.VideoWriter_fourcc(*"MJPG"), 10, (64, 48))
    w.release()
    with pytest.raises(InputError) as err:
        open_source(video=tmp_path / "noframes.avi", fov=60)
    assert "noframes.avi" in one_line(err)
    video = shared_data / VIDEO
    with pytest.raises(InputError) as err:
        open_source(video=video)
    assert "needs camera intrinsics" in one_line(err) and "--calib FILE" in str(err.value)
    for bad in (5, 10, 170, 180):
        with pytest.raises(InputError) as err:
            open_source(video=video, fov=bad)
        assert "outside (10, 170)" in one_line(err)
    singular = tmp_path / "K.txt"
    singular.write_text("0 0 0\n0 0 0\n0 0 0\n")
    with pytest.raises(InputError) as err:
        open_source(video=video, calib=singular)
    assert "singular" in one_line(err)
    with pytest.raises(InputError) as err:
        open_source(video=video, fov=60, resize="640by192")
    assert "WIDTHxHEIGHT" in one_line(err)


# --- EuRoC ----------------------------------------------------------------------------------------

def euroc_T_BS(shared_data) -> np.ndarray:
    data = (shared_data / "euroc_v101_micro95/mav0/cam0/sensor.yaml").read_text().replace("%YAML:1.0", "")
    return np.array(yaml.safe_load(data)["T_BS"]["data"]).reshape(4, 4)


def test_euroc_frames_undistortion_and_gt(shared_data):
    root = shared_data / "euroc_v101_micro95"
    gt_file = root / "groundtruth_tum_body_from_evo_V101_gt.txt"
    src = open_source(euroc=root, gt=gt_file)
    assert isinstance(src, EurocSource) and len(src) == 20
    cam = src.camera
    assert cam.size == (752, 480) and np.all(cam.dist == 0)
    assert (cam.fx, cam.fy, cam.cx, cam.cy) == (458.654, 457.296, 367.215, 248.375)
    assert src.describe()["frames_without_gt"] == 0
    ts = src.timestamps()
    assert ts[0] == pytest.approx(1403715273.262142976) and np.allclose(np.diff(ts), 0.05, atol=1e-4)
    raw = EurocSource(root, undistort=False, gt=gt_file)
    assert raw.camera.dist[0] == pytest.approx(-0.28340811)
    f_und, f_raw = next(iter(src)), next(iter(raw))
    png = cv2.imread(str(root / "mav0/cam0/data/1403715273262142976.png"), cv2.IMREAD_GRAYSCALE)
    assert np.array_equal(f_raw.image, png)
    assert f_und.image.shape == png.shape and np.abs(f_und.image.astype(float) - png).mean() > 5.0
    # Undistorted pixel u shows the raw image at distort(u) (radtan written out here): compare on a grid.
    K, d = raw.camera.K, raw.camera.dist
    v, u = np.mgrid[40:440:20, 40:712:20].astype(np.float64)
    x, y = (u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1]
    r2 = x * x + y * y
    rad = 1 + d[0] * r2 + d[1] * r2 ** 2
    xd = x * rad + 2 * d[2] * x * y + d[3] * (r2 + 2 * x * x)
    yd = y * rad + d[2] * (r2 + 2 * y * y) + 2 * d[3] * x * y
    sampled = cv2.remap(png, (K[0, 0] * xd + K[0, 2]).astype(np.float32), (K[1, 1] * yd + K[1, 2]).astype(np.float32),
                        cv2.INTER_LINEAR)
    und = f_und.image[v.astype(int), u.astype(int)].astype(float)
    err_model = np.abs(und - sampled).mean()
    err_identity = np.abs(und - png[v.astype(int), u.astype(int)]).mean()
    assert err_model < 1.5 and err_identity > 3 * err_model + 3.0, (err_model, err_identity)
    # GT: body poses of evo's V101_gt read by evo, times T_BS, re-based on the first frame.
    gt = src.ground_truth()
    np.testing.assert_allclose(gt[0], np.eye(4), atol=1e-9)
    body = file_interface.read_tum_trajectory_file(str(gt_file))
    T_BS = euroc_T_BS(shared_data)
    expected = []
    for t in ts:
        k = int(np.argmin(np.abs(body.timestamps - t)))
        assert abs(body.timestamps[k] - t) < 1e-5  # PROVENANCE: max |dt| = 3 µs
        expected.append(body.poses_se3[k] @ T_BS)
    np.testing.assert_allclose(gt, rebased(np.array(expected)), atol=1e-6)
    # The MAV sits still: the camera moves < 5 mm and < 0.3° in these 20 frames.
    assert np.abs(gt[:, :3, 3]).max() < 0.005


def test_euroc_body_to_camera_with_known_motion(shared_data, tmp_path):
    """A made-up GT with a 90° yaw of the body: the camera's pose is T_world_body @ T_BS."""
    root = shared_data / "euroc_v101_micro95"
    stamps = [int(ln.split(",")[0]) for ln in (root / "mav0/cam0/data.csv").read_text().splitlines()[1:]]
    T_BS = euroc_T_BS(shared_data)
    lines = []
    for k, ns in enumerate(stamps):
        yaw = np.radians(90.0) * k / (len(stamps) - 1)
        q = (np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2))  # w x y z about the world z axis
        lines.append(f"{ns / 1e9:.6f} {0.1 * k} 0 1.0 {q[1]} {q[2]} {q[3]} {q[0]}")
    gt_file = tmp_path / "gt_tum.txt"
    gt_file.write_text("\n".join(lines) + "\n")
    gt = EurocSource(root, gt=gt_file).ground_truth()
    body_last = make_pose(so3_exp([0, 0, np.radians(90.0)]), [1.9, 0.0, 1.0])
    body_first = make_pose(np.eye(3), [0.0, 0.0, 1.0])
    expected = invert(body_first @ T_BS) @ body_last @ T_BS
    np.testing.assert_allclose(gt[-1], expected, atol=1e-6)
    # Ignoring T_BS would put the camera at the body's displacement; the lever arm changes it.
    assert np.linalg.norm(gt[-1][:3, 3] - (invert(body_first) @ body_last)[:3, 3]) > 0.05


def test_euroc_asl_groundtruth_csv(shared_data, tmp_path):
    # The ASL csv reader agrees with evo's on a full EuRoC state_groundtruth_estimate0 file.
    csv = shared_data / "evo_testdata/V102_groundtruth.csv"
    t, poses = read_asl_groundtruth(csv)
    ref = file_interface.read_euroc_csv_trajectory(str(csv))
    assert len(t) == ref.num_poses == 16702
    np.testing.assert_allclose(t, ref.timestamps, atol=1e-6)
    np.testing.assert_allclose(poses, np.array(ref.poses_se3), atol=1e-9)
    # A sequence folder with mav0/state_groundtruth_estimate0/data.csv is found without --gt.
    src_root = shared_data / "euroc_v101_micro95"
    mav0 = tmp_path / "V1_01" / "mav0"
    (mav0 / "state_groundtruth_estimate0").mkdir(parents=True)
    os.symlink(src_root / "mav0/cam0", mav0 / "cam0")
    os.symlink(src_root / "mav0/state_groundtruth_estimate0/sensor.yaml", mav0 / "state_groundtruth_estimate0/sensor.yaml")
    rows = ["#timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], q_RS_y [], q_RS_z []"]
    for ln in (src_root / "groundtruth_tum_body_from_evo_V101_gt.txt").read_text().splitlines()[1:]:
        t_s, x, y, z, qx, qy, qz, qw = ln.split()
        rows.append(f"{round(float(t_s) * 1e6) * 1000},{x},{y},{z},{qw},{qx},{qy},{qz}")
    (mav0 / "state_groundtruth_estimate0/data.csv").write_text("\n".join(rows) + "\n")
    asl = EurocSource(tmp_path / "V1_01")
    tum = EurocSource(src_root, gt=src_root / "groundtruth_tum_body_from_evo_V101_gt.txt")
    assert len(asl) == 20 and asl.describe()["ground_truth"].endswith("data.csv")
    np.testing.assert_allclose(asl.ground_truth(), tum.ground_truth(), atol=1e-9)
    assert EurocSource(mav0, options=SourceOptions(max_frames=3)).ground_truth().shape == (3, 4, 4)


def test_euroc_association_tolerance_and_bad_inputs(shared_data, tmp_path):
    root = shared_data / "euroc_v101_micro95"
    assert EurocSource(root).ground_truth() is None  # no ASL csv in this copy, no --gt
    lines = (root / "groundtruth_tum_body_from_evo_V101_gt.txt").read_text().splitlines()[1:]
    shifted = tmp_path / "shifted.txt"
    # Shift GT by 0.03 s: nothing within the 0.01 s tolerance (frames are 0.05 s apart).
    shifted.write_text("\n".join(f"{float(ln.split()[0]) + 0.03:.6f} " + " ".join(ln.split()[1:]) for ln in lines))
    with pytest.raises(InputError) as err:
        EurocSource(root, gt=shifted)
    assert "within 0.01 s" in one_line(err)
    # With 0.04 s every frame k is 0.02 s from GT row k−1 and 0.03 s from row k: frame 1 takes row 0
    # (closer), so frame 0 has none left and is dropped (one-to-one, as TUM's associate.py).
    wide = EurocSource(root, gt=shifted, config=AssociationConfig(euroc_max_dt_s=0.04))
    assert len(wide) == 19 and wide.timestamps()[0] == pytest.approx(1403715273.312143104)
    half = tmp_path / "half.txt"  # GT for the first 10 frames only: the others are dropped
    half.write_text("\n".join(lines[:10]) + "\n")
    src = EurocSource(root, gt=half)
    assert len(src) == 10 and src.describe()["frames_without_gt"] == 10
    with pytest.raises(InputError) as err:
        open_source(euroc=tmp_path)
    assert "not a EuRoC sequence" in one_line(err)
    with pytest.raises(InputError) as err:
        open_source(euroc=root, fov=60)
    assert "--fov is not used with --euroc" in one_line(err)


# --- TUM RGB-D ------------------------------------------------------------------------------------

def test_tum_sparse_folder(shared_data):
    root = shared_data / "tum_fr3_long_office_household_sparse"
    src = open_source(tum=root)
    assert isinstance(src, TumSource) and src.sensor == "fr3"
    d = src.describe()
    # 20 of rgb.txt's 2585 images are staged; the first (980.723) is 67 ms before GT starts.
    assert (d["frames_listed"], d["frames_without_image"], d["frames_without_gt"], len(src)) == (2585, 2565, 1, 19)
    cam = src.camera
    assert (cam.fx, cam.fy, cam.cx, cam.cy, cam.size) == (535.4, 539.2, 320.1, 247.6, (640, 480))
    frames = list(src)
    assert frames[0].image.shape == (480, 640, 3) and frames[0].timestamp == pytest.approx(1341847981.726650)
    # GT: the curated nearest-row file (independent of the association code) for the same frames.
    derived = {}
    for ln in (root / "derived_gt_for_staged_sparse_frames.txt").read_text().splitlines():
        if ln.startswith("#"):
            continue
        tok = ln.split()
        derived[round(float(tok[0]), 6)] = (float(tok[2]), [float(v) for v in tok[3:]])
    expected = []
    for f in frames:
        t_gt, (x, y, z, qx, qy, qz, qw) = derived[round(f.timestamp, 6)]
        assert abs(t_gt - f.timestamp) <= 0.02
        T = quaternion_matrix([qw, qx, qy, qz])
        T[:3, 3] = (x, y, z)
        expected.append(T)
    np.testing.assert_allclose(src.ground_truth(), rebased(np.array(expected)), atol=1e-6)
    assert np.allclose(frames[0].T_world_cam, np.eye(4))
    ref = cv2.imread(str(root / "rgb_superglue_1hz/1341847996.874766.png"))
    assert np.array_equal(frames[-1].image, ref)


def test_tum_standard_layout_and_calib_override(shared_data, tmp_path):
    src_root = shared_data / "tum_fr3_long_office_household_sparse"
    seq = tmp_path / "rgbd_dataset_freiburg1_xyz"  # folder name picks the fr1 calibration
    (seq / "rgb").mkdir(parents=True)
    stamps = ["1341847984.106759", "1341847987.458620", "1341847990.710795"]
    for s in stamps:
        os.symlink(src_root / f"rgb_pyslam/{s}.png", seq / f"rgb/{s}.png")
    (seq / "rgb.txt").write_text("# color images\n" + "".join(f"{s} rgb/{s}.png\n" for s in stamps))
    src = TumSource(seq)
    assert src.sensor == "fr1" and src.ground_truth() is None and len(src) == 3
    assert src.camera.fx == 517.3 and np.all(src.camera.dist == 0) and src.undistort
    raw = cv2.imread(str(seq / f"rgb/{stamps[0]}.png"))
    assert np.abs(next(iter(src)).image.astype(float) - raw).mean() > 1.0  # fr1 images get undistorted
    K = tmp_path / "K.txt"
    K.write_text("535.4 0 320.1\n0 539.2 247.6\n0 0 1\n")
    plain = open_source(tum=seq, calib=K)
    assert plain.camera.fx == 535.4 and not plain.undistort
    assert np.array_equal(next(iter(plain)).image, raw)
    os.symlink(src_root / "groundtruth.txt", seq / "groundtruth.txt")
    with_gt = TumSource(seq)
    assert len(with_gt) == 3 and with_gt.ground_truth().shape == (3, 4, 4)
    with pytest.raises(InputError) as err:
        open_source(tum=tmp_path)
    assert "no rgb.txt" in one_line(err)


@pytest.mark.parametrize("kind, extra", [
    ("video", {"fov": 60}), ("images", {"fov": 60}), ("kitti", {"seq": "00"}), ("kitti_raw", {}),
    ("euroc", {}), ("tum", {}),
])
def test_missing_path_fails_for_every_input(tmp_path, kind, extra):
    missing = tmp_path / "does-not-exist"
    with pytest.raises(InputError) as err:
        open_source(**{kind: missing}, **extra)
    msg = one_line(err)
    assert "not found" in msg and str(missing) in msg


# --- association, factory, config -----------------------------------------------------------------

def test_associate_one_to_one_within_tolerance():
    t_img = np.array([0.00, 0.033, 0.066, 0.50, 0.90])
    t_gt = np.array([0.005, 0.030, 0.040, 0.51, 0.70])
    qi, ri = associate(t_img, t_gt, 0.02)
    # 0.066 is closest to 0.040 (26 ms, too far); 0.90 has no GT near; 0.033↔0.030 wins over 0.040.
    assert qi.tolist() == [0, 1, 3] and ri.tolist() == [0, 1, 3]
    qi, ri = associate([0.0, 0.004], [0.002], 0.02)  # two images, one pose: the pose is used once
    assert len(qi) == 1
    with pytest.raises(InputError):
        associate([0.0], [1.0, 0.5], 0.1)


def test_config_yaml_mirrors_dataclass(repo_root):
    path = repo_root / "configs/sources/default.yaml"
    assert load_association_config(path) == AssociationConfig()
    assert yaml.safe_load(path.read_text())["association"] == {"tum_max_dt_s": 0.02, "euroc_max_dt_s": 0.01}


def _parse(argv, with_gt=True):
    p = argparse.ArgumentParser()
    add_source_arguments(p, with_gt=with_gt)
    return p.parse_args(argv)


def test_factory_from_command_lines(shared_data, kitti_root):
    clip = shared_data / "kitti01_f000-050_gray"
    src = source_from_args(_parse(["--video", str(clip / VIDEO.split("/")[1]), "--calib", str(clip / "calib_P0P1.txt"),
                                   "--stride", "2", "--max-frames", "7", "--resize", "620x188"]))
    assert isinstance(src, VideoSource) and len(src) == 7 and src.camera.size == (620, 188)
    src = source_from_args(_parse(["--kitti", str(kitti_root), "--seq", "1", "--max-frames", "4"]))
    assert isinstance(src, KittiOdometrySource) and src.seq == "01" and len(src) == 4
    src = source_from_args(_parse(["--images", str(clip / "image_0"), "--fov", "80", "--gt", str(clip / "poses.txt")]))
    assert isinstance(src, ImageFolderSource) and src.camera.guessed and src.ground_truth().shape == (51, 4, 4)
    src = source_from_args(_parse(["--tum", str(shared_data / "tum_fr3_long_office_household_sparse")]))
    assert isinstance(src, TumSource) and len(src) == 19
    euroc = shared_data / "euroc_v101_micro95"
    src = source_from_args(_parse(["--euroc", str(euroc), "--gt", str(euroc / "groundtruth_tum_body_from_evo_V101_gt.txt")]))
    assert isinstance(src, EurocSource) and src.ground_truth().shape == (20, 4, 4)
    with pytest.raises(SystemExit):  # argparse: two inputs are mutually exclusive
        _parse(["--video", "a.mp4", "--images", "d"])
    with pytest.raises(InputError) as err:
        source_from_args(_parse(["--images", str(clip / "image_0"), "--fov", "60", "--stride", "0"]))
    assert "--stride" in str(err.value)
    with pytest.raises(InputError) as err:
        source_from_args(_parse(["--images", str(clip / "image_0"), "--fov", "200"]))
    assert "outside (10, 170)" in one_line(err)
    with pytest.raises(InputError) as err:
        open_source(video="a.mp4", images="d")
    assert "several inputs" in one_line(err)


def test_gt_flag_belongs_to_the_command(shared_data):
    """vo-run defines --gt itself; the sources that read GT in their own layout still get it."""
    p = argparse.ArgumentParser()
    add_source_arguments(p)
    p.add_argument("--gt")  # no conflict: the command owns --gt
    clip = shared_data / "kitti01_f000-050_gray"
    video = ["--video", str(clip / VIDEO.split("/")[1]), "--fov", "60"]
    src = source_from_args(p.parse_args([*video, "--gt", str(clip / "poses.txt")]))
    assert isinstance(src, VideoSource) and src.ground_truth().shape == (51, 4, 4)  # one pose per frame
    src = source_from_args(p.parse_args(["--images", str(clip / "image_0"), "--fov", "60", "--gt", str(clip / "poses.txt")]))
    assert src.ground_truth().shape == (51, 4, 4)
    with pytest.raises(InputError) as err:  # a source whose ground truth comes with its layout
        open_source(kitti=shared_data, seq="00", gt=clip / "poses.txt")
    assert "--gt is not used with --kitti" in one_line(err)


def test_factory_default_is_the_synthetic_drive():
    synthetic = pytest.importorskip("vo_core.sources.synthetic", reason="synthetic world not merged yet")
    src = open_source(max_frames=3)
    assert isinstance(src, synthetic.SyntheticSource) and len(src) == 3
    with pytest.raises(InputError) as err:
        open_source(fov=60)
    assert "--fov is not used with the synthetic drive" in one_line(err)


def test_random_access_image_is_the_iterated_image(shared_data):
    from vo_core.sources.factory import open_source

    folder = shared_data / "kitti00_f000-150_gray"
    src = open_source(images=folder, calib=folder / "calib_P0P1.txt", stride=3, max_frames=4, resize=(208, 64))
    frames = list(src)
    assert [f.index for f in frames] == [0, 3, 6, 9]
    for f in frames:
        assert np.array_equal(src.image(f.index), f.image)
    assert src.image(9).shape[:2] == (64, 208)
