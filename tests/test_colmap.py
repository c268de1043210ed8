"""COLMAP baseline (pycolmap) on the synthetic drive and on real KITTI 00 frames.

Protocol: ATE = RMSE of camera positions after evo's Sim(3) Umeyama alignment of the registered
frames onto ground truth (COLMAP's scale is arbitrary), compared with the GT path length.
Images are kept small and SIFT features few so that each COLMAP run takes seconds on 2 cores.
"""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from baselines.colmap_vo import (DEFAULT_COLMAP_YAML, ColmapConfig, ColmapFrontEnd, colmap_camera,
                                 load_colmap_config, trajectory_from_reconstruction)
from vo_core.camera import Camera
from vo_core.errors import InputError
from vo_core.frame import Frame
from vo_core.pose import invert, make_pose, so3_exp
from vo_app.registry import build_frontend
from vo_core.sources import SourceOptions
from vo_core.trajectory import from_poses


def ate_sim3(poses: np.ndarray, gt: np.ndarray) -> float:
    est, ref = from_poses(poses), from_poses(gt)
    est.align(ref, correct_scale=True)
    return float(np.sqrt(np.mean(np.sum((est.positions_xyz - ref.positions_xyz) ** 2, axis=1))))


def path_length(gt: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(gt[:, :3, 3], axis=0), axis=1).sum())


def travel_angle_deg(poses: np.ndarray, gt: np.ndarray) -> float:
    """Angle between estimated and true displacement first → last frame, in the first camera."""
    a, b = poses[-1][:3, 3], gt[-1][:3, 3]
    return float(np.degrees(np.arccos(np.clip(a @ b / np.linalg.norm(a) / np.linalg.norm(b), -1, 1))))


def gt_of_posed(result, source_indices: list[int], gt: np.ndarray) -> np.ndarray:
    return gt[[source_indices.index(i) for i in result.posed_indices]]


# ---------------------------------------------------------------------------------------------
# Real frames: KITTI 00, frames 0-59 at half size
# ---------------------------------------------------------------------------------------------
def test_kitti00_registered_frames_ate_and_cache(shared_data, tmp_path):
    from vo_core.sources.images import ImageFolderSource

    source = ImageFolderSource(shared_data / "kitti00_f000-150_gray",
                               options=SourceOptions(max_frames=60, resize=(620, 188)))
    frames = list(source)
    gt = source.ground_truth()
    work = tmp_path / "colmap_work"
    colmap = build_frontend("colmap", work_dir=work, max_num_features=1024, num_threads=2)
    result = colmap.run(frames)
    notes = result.notes["colmap"]
    assert result.frame_indices == list(range(60))
    assert len(result.steps) >= 55, notes  # measured: all 60
    assert len(result.missing_frames) == 60 - len(result.steps)
    assert notes["camera_model"] == "PINHOLE" and not notes["camera_refined"]
    assert notes["cache"] == "computed"
    np.testing.assert_allclose(result.poses[0], np.eye(4), atol=1e-9)  # first registered = identity

    ref = gt_of_posed(result, source.indices, gt)
    err = ate_sim3(result.poses, ref)
    length = path_length(ref)
    # Measured: 0.22 m over 55.5 m (0.4 %).
    assert err < 0.01 * length
    # Sim(3) alignment cannot tell a mirrored straight drive: inverting every pose (cam_from_world
    # taken as T_world_cam, the classic conversion bug) scores 0.23 m here. The direction of travel
    # in the first camera's frame can: the car drives along +z.
    assert travel_angle_deg(result.poses, ref) < 3.0  # measured 1.4°
    inverted = invert(result.poses)
    assert travel_angle_deg(invert(inverted[0])[None] @ inverted, ref) > 90.0

    # Same frames and options again: the finished reconstruction is reused, not recomputed.
    again = ColmapFrontEnd(work_dir=work, max_num_features=1024, num_threads=2, clean=True).run(frames)
    assert again.notes["colmap"]["cache"] == "reused"
    np.testing.assert_allclose(again.poses, result.poses, atol=1e-9)
    assert again.posed_indices == result.posed_indices
    assert not work.exists()  # clean=True removed the work folder (and the then empty root)


@pytest.mark.slow
def test_kitti00_guessed_focal_is_refined(shared_data, tmp_path):
    from vo_core.sources.images import ImageFolderSource

    # --fov 70 guesses f = 443 px at 620×188; the calibrated focal length is 359 px.
    clip = shared_data / "kitti00_f000-150_gray"
    source = ImageFolderSource(clip / "image_0", camera=lambda w, h: Camera.from_fov(w, h, 70.0),
                               options=SourceOptions(max_frames=40, resize=(620, 188)), gt=clip / "poses.txt")
    # One thread: COLMAP's two-thread runs order their work by scheduling and refined the focal length to
    # 392-394 px on a quiet machine, 421 px (over the bound) beside a training job; one thread gives 408 every time.
    result = ColmapFrontEnd(work_dir=tmp_path, max_num_features=1024, num_threads=1).run(source)
    notes = result.notes["colmap"]
    assert notes["camera_model"] == "SIMPLE_PINHOLE" and notes["camera_refined"]
    guess, true_f = source.camera.fx, 718.856 * 620 / 1241
    assert abs(notes["camera_params"][0] - true_f) < 0.7 * abs(guess - true_f)  # measured 443 → 408
    assert len(result.steps) == 40
    ref = gt_of_posed(result, source.indices, source.ground_truth())
    assert ate_sim3(result.poses, ref) < 0.01 * path_length(ref)  # measured 0.21 m over 35.4 m


# ---------------------------------------------------------------------------------------------
# Synthetic drive at 640×480: every frame registered, error below 1 % of the path
# ---------------------------------------------------------------------------------------------
def test_synthetic_drive_all_frames_registered(tmp_path):
    from vo_core.sources.synthetic import SyntheticSource
    from vo_core.synthetic import SyntheticConfig

    source = SyntheticSource(SyntheticConfig().replace(width=640, height=480, num_frames=32), with_flow=False)
    frames = list(source)
    gt = source.ground_truth()
    steps_seen = []
    result = ColmapFrontEnd(work_dir=tmp_path / "w", max_num_features=1024, num_threads=2).run(
        frames, progress=steps_seen.append)
    assert result.posed_indices == source.indices, result.notes
    assert [s.index for s in steps_seen] == source.indices
    err = ate_sim3(result.poses, gt)
    assert err < 0.01 * path_length(gt), (err, path_length(gt))


# ---------------------------------------------------------------------------------------------
# Bad input
# ---------------------------------------------------------------------------------------------
def _blank_frames(n: int, value: int = 128) -> list[Frame]:
    cam = Camera.from_params(300.0, 300.0, 159.5, 119.5, 320, 240)
    return [Frame(i, float(i), np.full((240, 320), value, np.uint8), cam) for i in range(n)]


def test_registering_nothing_is_a_one_line_input_error(tmp_path):
    with pytest.raises(InputError, match="COLMAP registered none of the 4 frames") as err:
        ColmapFrontEnd(work_dir=tmp_path / "w", num_threads=1).run(_blank_frames(4))
    assert "\n" not in str(err.value)


def test_offline_contract(tmp_path):
    colmap = ColmapFrontEnd(work_dir=tmp_path)
    assert colmap.online is False and colmap.name == "colmap"
    with pytest.raises(InputError, match="offline"):
        colmap.step(_blank_frames(1)[0])
    with pytest.raises(InputError, match="at least 2 frames"):
        colmap.run(_blank_frames(1))
    assert list(tmp_path.iterdir()) == []  # nothing left behind by the failed run


# ---------------------------------------------------------------------------------------------
# Pure parts: camera model, pose conversion, configuration
# ---------------------------------------------------------------------------------------------
def test_colmap_camera_shifts_the_principal_point_to_colmap_pixel_corners():
    cam = Camera.from_params(500.0, 490.0, 319.5, 239.5, 640, 480)
    assert colmap_camera(cam) == ("PINHOLE", [500.0, 490.0, 320.0, 240.0])
    radtan = Camera.from_params(500.0, 490.0, 319.5, 239.5, 640, 480, dist=[0.1, -0.05, 0.001, 0.002])
    assert colmap_camera(radtan) == ("OPENCV", [500.0, 490.0, 320.0, 240.0, 0.1, -0.05, 0.001, 0.002])
    k3 = Camera.from_params(500.0, 490.0, 319.5, 239.5, 640, 480, dist=[0.1, -0.05, 0.0, 0.0, 0.01])
    model, params = colmap_camera(k3)
    assert model == "FULL_OPENCV" and params[8] == 0.01 and len(params) == 12
    guessed = Camera.from_fov(640, 480, 90.0)  # one focal length for bundle adjustment to refine
    model, params = colmap_camera(guessed)
    assert model == "SIMPLE_PINHOLE"
    np.testing.assert_allclose(params, [320.0, 320.0, 240.0], rtol=1e-12)


def test_focal_refinement_follows_the_mode_and_keeps_one_focal_length():
    from baselines.colmap_vo import refines_focal

    calibrated = Camera.from_params(718.856, 718.856, 607.1928, 185.2157, 1241, 376)
    guessed = Camera.from_fov(640, 480, 90.0)
    assert [refines_focal(calibrated, m) for m in ("guessed", "always", "never")] == [False, True, False]
    assert [refines_focal(guessed, m) for m in ("guessed", "always", "never")] == [True, True, False]
    # fx = fy refined: one focal length (PINHOLE would let bundle adjustment pull fx and fy apart).
    assert colmap_camera(calibrated, refine_focal=True) == ("SIMPLE_PINHOLE", [718.856, 607.6928, 185.7157])
    assert colmap_camera(calibrated)[0] == "PINHOLE"
    assert colmap_camera(Camera.from_params(500.0, 490.0, 319.5, 239.5, 640, 480), refine_focal=True)[0] == "PINHOLE"
    with pytest.raises(InputError):
        ColmapConfig(refine_focal_length="sometimes")


class _FakeImage:
    def __init__(self, name, T_world_cam):
        self.name = name
        self._cfw = invert(T_world_cam)[:3, :4]

    def cam_from_world(self):
        return self

    def matrix(self):
        return self._cfw


class _FakeReconstruction:
    def __init__(self, images: dict):
        self._images = images

    def reg_image_ids(self):
        return list(self._images)

    def image(self, image_id):
        return self._images[image_id]


def test_trajectory_from_reconstruction_inverts_and_rebases():
    rng = np.random.default_rng(0)
    world = [make_pose(so3_exp(rng.normal(0, 0.3, 3)), rng.normal(0, 5, 3)) for _ in range(4)]
    names = {f"frame_{k:08d}.png": k * 2 for k in range(4)}
    # Image ids in another order than the frames: the trajectory is sorted by frame index.
    rec = _FakeReconstruction({9 - k: _FakeImage(f"frame_{k:08d}.png", world[k]) for k in range(4)})
    indices, poses = trajectory_from_reconstruction(rec, names)
    assert indices == [0, 2, 4, 6]
    for k in range(4):
        np.testing.assert_allclose(poses[k], invert(world[0]) @ world[k], atol=1e-12)


def test_yaml_preset_mirrors_the_dataclass_defaults():
    data = yaml.safe_load(DEFAULT_COLMAP_YAML.read_text())
    assert data["frontend"] == "colmap"
    assert set(data["options"]) == set(ColmapConfig.__dataclass_fields__)
    assert load_colmap_config(DEFAULT_COLMAP_YAML) == ColmapConfig()


@pytest.mark.parametrize("options, match", [
    ({"mapper": "hierarchical"}, "unknown COLMAP mapper"),
    ({"overlapp": 5}, "unknown option 'overlapp' for ColmapConfig"),
    ({"overlap": 2.5}, "wrong type"),
    ({"max_num_features": 10}, "max_num_features must be >= 64"),
])
def test_bad_options_raise_input_errors(options, match):
    with pytest.raises(InputError, match=match):
        load_colmap_config(options)
