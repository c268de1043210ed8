"""The synthetic world's ground truth checked against itself and against independent computations."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from vo_core.camera import Camera
from vo_core.errors import InputError
from vo_core.pose import invert, relative_pose, rotation_angle_deg
from vo_core.sources.base import SourceOptions
from vo_core.sources.synthetic import EXTRA_KEYS, SyntheticSource
from vo_core.synthetic import SyntheticConfig, SyntheticWorld

FRAMES = (3, 17, 31)  # frames checked in detail: start, mid-turn, later


@pytest.fixture(scope="module")
def world() -> SyntheticWorld:
    return SyntheticWorld(SyntheticConfig(num_frames=40))


@pytest.fixture(scope="module")
def frames(world):
    """Renders of FRAMES and their neighbours (index → SyntheticFrame)."""
    return {i: world.render(i) for i in sorted({j + d for j in FRAMES for d in (-1, 0, 1)})}


def gray(frame) -> np.ndarray:
    return cv2.cvtColor(frame.image, cv2.COLOR_BGR2GRAY).astype(np.float32)


def warp(image: np.ndarray, flow: np.ndarray) -> np.ndarray:
    """Sample ``image`` at p + flow(p) (bilinear), i.e. pull the neighbour frame back onto this one."""
    H, W = flow.shape[:2]
    u, v = np.meshgrid(np.arange(W, dtype=np.float32), np.arange(H, dtype=np.float32))
    return cv2.remap(image, u + flow[..., 0], v + flow[..., 1], cv2.INTER_LINEAR)


def flow_from_depth(frame, T_world_other: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rigid flow of every pixel from depth, pose and K (back-project, transform, project), and
    the depth of each point in the other camera."""
    H, W = frame.depth.shape
    u, v = np.meshgrid(np.arange(W, dtype=np.float64), np.arange(H, dtype=np.float64))
    pix = np.stack([u.ravel(), v.ravel(), np.ones(H * W)])
    X = np.linalg.inv(frame.K) @ pix * frame.depth.ravel().astype(np.float64)
    T_other_this = relative_pose(T_world_other, frame.T_world_cam)
    Xo = T_other_this[:3, :3] @ X + T_other_this[:3, 3:]
    q = frame.K @ Xo
    flow = (q[:2] / q[2] - pix[:2]).T.reshape(H, W, 2)
    return flow, Xo[2].reshape(H, W)


# --- configuration ----------------------------------------------------------------------------
def test_yaml_preset_mirrors_the_dataclass_defaults(repo_root):
    assert SyntheticConfig.from_yaml(repo_root / "configs" / "run" / "synthetic.yaml") == SyntheticConfig()


def test_config_from_dict_types_and_nested_yaml(tmp_path):
    cfg = SyntheticConfig.from_dict({"seed": 3, "num_frames": 12, "fov_deg": 70})
    assert (cfg.seed, cfg.num_frames, cfg.fov_deg) == (3, 12, 70.0) and type(cfg.fov_deg) is float
    path = tmp_path / "scene.yaml"
    path.write_text("synthetic:\n  seed: 5\n  width: 320\n")
    assert SyntheticConfig.from_yaml(path) == SyntheticConfig(seed=5, width=320)


@pytest.mark.parametrize("values, words", [
    ({"colour": 1}, "unknown synthetic scene parameter"),
    ({"fov_deg": 200}, "fov_deg"),
    ({"num_frames": 1}, "num_frames"),
    ({"num_frames": 2.5}, "num_frames"),
    ({"num_frames": "12"}, "num_frames"),  # a quoted number in a YAML is a string, not a number
    ({"speed": "fast"}, "speed"),
    ({"curvature": 0.5}, "curvature"),
    ({"width": 4}, "too small"),
])
def test_bad_scene_parameters_raise_one_line_input_errors(values, words):
    with pytest.raises(InputError) as err:
        SyntheticConfig.from_dict(values)
    assert words in str(err.value) and "\n" not in str(err.value)


def test_bad_scene_files_raise_input_errors(tmp_path):
    with pytest.raises(InputError, match="not found"):
        SyntheticConfig.from_yaml(tmp_path / "missing.yaml")
    (tmp_path / "list.yaml").write_text("- 1\n- 2\n")
    with pytest.raises(InputError, match="mapping"):
        SyntheticConfig.from_yaml(tmp_path / "list.yaml")


def test_bad_frame_index_and_size_raise_input_errors(world):
    with pytest.raises(InputError, match="outside the synthetic drive"):
        world.render(world.num_frames)
    with pytest.raises(InputError, match="outside the synthetic drive"):
        world.pose(-1)
    with pytest.raises(InputError, match="too small"):
        world.render(0, 4, 4)


# --- poses and determinism --------------------------------------------------------------------
def test_same_seed_same_pixels_other_seed_other_world():
    cfg = SyntheticConfig(num_frames=6, width=160, height=48)
    a, b = SyntheticWorld(cfg).render(4), SyntheticWorld(cfg).render(4)
    for key in ("image", "depth", "flow_fwd", "flow_bwd", "occlusion_fwd", "dynamic"):
        np.testing.assert_array_equal(a[key], b[key])
    np.testing.assert_array_equal(SyntheticWorld(cfg).poses(), SyntheticWorld(cfg).poses())
    c = SyntheticWorld(cfg.replace(seed=1)).render(4)
    assert np.mean(a.image != c.image) > 0.3


def test_trajectory_starts_at_identity_and_drives_about_a_metre_per_frame(world):
    P = world.poses()
    assert P.shape == (world.num_frames, 4, 4)
    np.testing.assert_array_equal(P[0], np.eye(4))
    R = P[:, :3, :3]
    np.testing.assert_allclose(R @ np.swapaxes(R, 1, 2), np.broadcast_to(np.eye(3), R.shape), atol=1e-12)
    steps = np.linalg.norm(np.diff(P[:, :3, 3], axis=0), axis=1)
    assert np.all(np.abs(steps - 1.0) < 0.03), steps
    for i in range(world.num_frames - 1):
        T = relative_pose(P[i], P[i + 1])
        assert rotation_angle_deg(T[:3, :3]) < 2.0  # gentle turns
        direction = T[:3, 3] / np.linalg.norm(T[:3, 3])
        assert direction[2] > np.cos(np.radians(5.0))  # camera looks along its motion
    # The camera stays 1.6 m above a flat road: world y (down) of the camera centre barely changes
    # (the first camera's pitch/roll tilt the world frame a little).
    assert np.ptp(P[:, 1, 3]) < 0.02 * np.ptp(P[:, 2, 3]) + 0.05
    total_yaw = rotation_angle_deg(relative_pose(P[0], P[-1])[:3, :3])
    assert total_yaw > 1.0  # the road does curve


def test_timestamps_follow_the_frame_rate(world):
    np.testing.assert_allclose(world.timestamps(), np.arange(world.num_frames) / world.config.fps)


# --- ground truth against itself --------------------------------------------------------------
@pytest.mark.parametrize("i", FRAMES)
def test_warping_the_next_frame_with_gt_flow_reproduces_this_frame(frames, i):
    f, g = frames[i], frames[i + 1]
    visible = ~f.occlusion_fwd & ~f.dynamic
    err = np.abs(warp(gray(g), f.flow_fwd) - gray(f))[visible]
    assert visible.mean() > 0.6
    assert err.mean() < 2.0, err.mean()
    # The flow carries the information: without it (zero flow) the error is several times larger.
    still = np.abs(gray(g) - gray(f))[visible].mean()
    assert still > 4.0 * err.mean(), (still, err.mean())


@pytest.mark.parametrize("i", FRAMES)
def test_warping_the_previous_frame_with_gt_backward_flow_reproduces_this_frame(frames, i):
    f, p = frames[i], frames[i - 1]
    visible = ~f.occlusion_bwd & ~f.dynamic
    assert np.abs(warp(gray(p), f.flow_bwd) - gray(f))[visible].mean() < 2.0


@pytest.mark.parametrize("i", FRAMES)
def test_gt_flow_equals_flow_from_gt_depth_pose_and_K(frames, i):
    f = frames[i]
    for flow, other in ((f.flow_fwd, frames[i + 1]), (f.flow_bwd, frames[i - 1])):
        rigid, z_other = flow_from_depth(f, other.T_world_cam)
        static = ~f.dynamic & ~f.sky & (z_other > 0.1)
        assert static.mean() > 0.5
        assert np.abs(rigid - flow)[static].max() < 1e-3
        if f.dynamic.any():  # a moving object's flow is not the camera's rigid flow
            assert np.linalg.norm(rigid - flow, axis=-1)[f.dynamic & (z_other > 0.1)].mean() > 0.2


def test_dynamic_mask_is_exactly_where_the_moving_objects_are(world, frames):
    # Independent computation: the same drive without its moving cars. Static objects draw from
    # their own random streams, so the rest of the scene is bit-identical.
    static_world = SyntheticWorld(world.config.replace(num_moving_objects=0))
    seen = 0
    for i in FRAMES:
        f, s = frames[i], static_world.render(i, flow=False)
        changed = f.depth != s.depth
        np.testing.assert_array_equal(changed, f.dynamic)
        assert not np.any((f.image != s.image).any(-1) & ~f.dynamic)
        ids = np.unique(f.object_id[f.dynamic])
        assert set(ids) <= {car.object_id for car in world.scene.moving_cars}
        seen += f.dynamic.sum()
    assert seen > 100  # the moving cars are actually in view


def test_moving_objects_move_independently_of_the_scene(world):
    poses_a, poses_b = world.object_poses(0), world.object_poses(10)
    assert len(poses_a) == world.config.num_moving_objects
    for oid in poses_a:
        distance = np.linalg.norm(poses_b[oid][:3, 3] - poses_a[oid][:3, 3])
        assert abs(distance - 10 * world.config.speed) > 2.0  # not riding along with the camera


def distance_to_object_boundary(object_id: np.ndarray) -> np.ndarray:
    """Per pixel, the distance (px) to the nearest pixel next to another object."""
    edge = np.zeros(object_id.shape, bool)
    for a, b in ((np.s_[:, :-1], np.s_[:, 1:]), (np.s_[:-1], np.s_[1:])):
        differs = object_id[a] != object_id[b]
        edge[a] |= differs
        edge[b] |= differs
    return cv2.distanceTransform((~edge).astype(np.uint8), cv2.DIST_L2, 3)


def landing(frame, other):
    """Where each pixel's point lands in ``other`` (qx, qy; px), its depth there, and whether it
    is in front of that camera and inside its image, from depth, pose and K."""
    H, W = frame.depth.shape
    rigid, z = flow_from_depth(frame, other.T_world_cam)
    u, v = np.meshgrid(np.arange(W), np.arange(H))
    qx, qy = u + rigid[..., 0], v + rigid[..., 1]
    inside = (z > 0.05) & (qx >= 0) & (qx <= W - 1) & (qy >= 0) & (qy <= H - 1)
    return qx, qy, z, inside


@pytest.mark.parametrize("i", FRAMES)
def test_occlusion_masks_flag_the_image_border_and_object_edges(frames, i):
    f, g = frames[i], frames[i + 1]
    H, W = f.depth.shape
    occ = f.occlusion_fwd
    # Driving forward, the border leaves the view: the bottom rows (near road) and the side columns.
    assert occ[-2:].mean() > 0.9 and occ[:, :2].mean() > 0.5 and occ[:, -2:].mean() > 0.5
    qx, qy, _, inside = landing(f, g)
    static = ~f.dynamic
    np.testing.assert_array_equal(occ[~inside & static], True)  # out of view is occluded
    # Inside the image, occlusions are disocclusions at object silhouettes: a small but non-trivial
    # set, next to an object boundary of frame t or of frame t+1 where the point lands.
    inner = np.zeros_like(occ)
    inner[8:H - 30, 20:W - 20] = True
    occluded = occ & inner & inside & static
    assert 50 < occluded.sum() < 0.1 * inner.sum()
    qxi, qyi = np.rint(qx).astype(int).clip(0, W - 1), np.rint(qy).astype(int).clip(0, H - 1)
    near_edge = np.minimum(distance_to_object_boundary(f.object_id),
                           distance_to_object_boundary(g.object_id)[qyi, qxi]) < 3.0
    assert near_edge[occluded].mean() > 0.6
    assert f.occlusion_bwd[inner].any() and f.occlusion_bwd.mean() < 0.3 and occ.mean() < 0.35


def test_occlusion_agrees_with_a_finer_render_of_the_next_frame(world, frames):
    # Independent check of "hidden": cast the next view at 3x resolution and compare each landing
    # point's depth with what the fine view sees at its nearest fine pixel.
    i, S = FRAMES[1], 3
    f, g = frames[i], frames[i + 1]
    H, W = f.depth.shape
    fine = world.geometry(i + 1, S * W, S * H).depth
    qx, qy, z, inside = landing(f, g)
    fx = np.rint((qx + 0.5) * S - 0.5).astype(int).clip(0, S * W - 1)
    fy = np.rint((qy + 0.5) * S - 0.5).astype(int).clip(0, S * H - 1)
    occluded_fine = ~inside | (z > 1.02 * fine[fy, fx])
    static, occ = ~f.dynamic, f.occlusion_fwd
    visible = ~occ & static
    assert (occluded_fine & visible).sum() < 0.005 * visible.sum()
    # The mask is conservative only in a band of about a pixel where the landing point's bilinear
    # footprint in frame t+1 touches a nearer object.
    extra = occ & ~occluded_fine & static
    qxi, qyi = np.rint(qx).astype(int).clip(0, W - 1), np.rint(qy).astype(int).clip(0, H - 1)
    assert extra.sum() < 0.03 * H * W
    assert (distance_to_object_boundary(g.object_id)[qyi, qxi][extra] < 1.5).mean() > 0.95


@pytest.mark.parametrize("i", [0, 12, 28, 31])  # 28, 31: a car / building straddles the near plane
def test_culled_ray_casting_equals_brute_force_against_every_box(world, i):
    # Reference: every pixel ray against every box of the scene (slab test), no culling at all.
    W, H = 104, 32
    geometry = world.geometry(i, W, H)
    K = world.camera_at(W, H).K
    T_scene_cam = invert(world.T_world_scene) @ world.pose(i)
    u, v = np.meshgrid(np.arange(W), np.arange(H))
    rays = T_scene_cam[:3, :3] @ np.linalg.inv(K) @ np.stack([u.ravel(), v.ravel(), np.ones(H * W)])
    C = T_scene_cam[:3, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        t_ground = -C[1] / rays[1]
    best = np.where((rays[1] > 0) & (t_ground < world.config.far), t_ground, world.config.far)
    hit_box = np.full(H * W, -1)
    centre, yaw = world.scene.boxes_at(i)
    for k in range(len(world.scene)):
        c, s = np.cos(yaw[k]), np.sin(yaw[k])
        R_box = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
        d, o = R_box.T @ rays, R_box.T @ (C - centre[k])
        with np.errstate(divide="ignore", invalid="ignore"):
            t1 = (-world.scene.half[k][:, None] - o[:, None]) / d
            t2 = (world.scene.half[k][:, None] - o[:, None]) / d
        t_in, t_out = np.minimum(t1, t2).max(0), np.maximum(t1, t2).min(0)
        hit = (t_in > 0.05) & (t_in <= t_out) & (t_in < best)
        best[hit], hit_box[hit] = t_in[hit], k
    on_box = geometry.box.ravel() >= 0
    np.testing.assert_array_equal(np.where(on_box, geometry.box.ravel(), -1), hit_box)
    np.testing.assert_allclose(geometry.depth.ravel(), best, rtol=1e-9)


def test_flows_are_none_at_the_ends_of_the_drive(world):
    first, last = world.render(0), world.render(world.num_frames - 1)
    assert first.flow_bwd is None and first.occlusion_bwd is None and first.flow_fwd is not None
    assert last.flow_fwd is None and last.occlusion_fwd is None and last.flow_bwd is not None


def test_sky_has_the_far_depth_and_the_rest_is_finite(frames):
    f = frames[FRAMES[0]]
    assert f.sky.any() and f.sky[0].mean() > 0.2 and not f.sky[-1].any()
    np.testing.assert_array_equal(f.depth[f.sky], np.float32(1000.0))
    assert np.all(f.depth[~f.sky] < 1000.0) and f.depth.min() > 0.5
    np.testing.assert_array_equal(f.sky, f.object_id == 0)


def test_texture_gives_trackers_plenty_of_corners_and_klt_agrees_with_gt_flow(frames):
    f, g = frames[FRAMES[1]], frames[FRAMES[1] + 1]
    orb = cv2.ORB_create(nfeatures=2000)
    assert len(orb.detect(f.image, None)) > 300  # ORB keeps 31 px off the border of a 128 px image
    corners = cv2.goodFeaturesToTrack(gray(f).astype(np.uint8), 1000, 0.01, 4)
    assert len(corners) > 300
    pts = corners.reshape(-1, 2)
    tracked, status, _ = cv2.calcOpticalFlowPyrLK(gray(f).astype(np.uint8), gray(g).astype(np.uint8),
                                                  corners, None, winSize=(15, 15), maxLevel=3)
    xs, ys = np.rint(pts).astype(int).T
    good = status.ravel().astype(bool) & ~f.occlusion_fwd[ys, xs] & ~f.dynamic[ys, xs]
    gt = f.flow_fwd[ys, xs]
    err = np.linalg.norm(tracked.reshape(-1, 2) - pts - gt, axis=1)[good]
    # KLT's own accuracy is a few tenths of a pixel; the motions are several times larger.
    assert good.sum() > 200 and np.median(err) < 0.5, (good.sum(), np.median(err))
    assert np.median(np.linalg.norm(gt[good], axis=1)) > 4 * np.median(err)


# --- resolution and intrinsics ----------------------------------------------------------------
def test_resized_render_uses_the_rescaled_camera_and_sees_the_same_scene(world, frames):
    i = FRAMES[1]
    small = world.render(i, 208, 64, flow=False)
    assert small.image.shape == (64, 208, 3) and small.depth.shape == (64, 208)
    expected = world.camera.rescaled(208, 64)
    np.testing.assert_allclose(small.K, expected.K, rtol=0, atol=1e-12)
    assert isinstance(small.camera, Camera) and not small.camera.guessed
    # Pixel (u, v) at half size sees the ray of (2u + 0.5, 2v + 0.5) at full size (pixel-centre
    # convention of Camera.rescaled): compare inverse depths there on smooth regions.
    full = frames[i]
    u, v = np.meshgrid(np.arange(208) * 2 + 0.5, np.arange(64) * 2 + 0.5)
    inv_full = cv2.remap((1.0 / full.depth).astype(np.float32), u.astype(np.float32), v.astype(np.float32),
                         cv2.INTER_LINEAR)
    inv_small = 1.0 / small.depth
    smooth = (cv2.erode((~full.sky).astype(np.uint8), np.ones((3, 3)))[::2, ::2] > 0) & ~small.sky
    rel = np.abs(inv_small - inv_full)[smooth] / inv_small[smooth]
    assert np.median(rel) < 2e-3, np.median(rel)
    # A non-square resize keeps the contract too (K from Camera.rescaled, flows at that size).
    odd = world.render(i, 300, 128)
    np.testing.assert_allclose(odd.K, world.camera.rescaled(300, 128).K, atol=1e-12)
    assert odd.flow_fwd.shape == (128, 300, 2)


# --- the frame source -------------------------------------------------------------------------
def test_source_yields_frames_with_ground_truth_extras():
    source = SyntheticSource(SyntheticConfig(num_frames=8, width=160, height=48))
    frames = list(source)
    assert len(source) == len(frames) == 8 and [f.index for f in frames] == list(range(8))
    gt = source.ground_truth()
    np.testing.assert_array_equal(gt[0], np.eye(4))
    np.testing.assert_allclose(gt, source.world.poses(), atol=1e-12)
    for f in frames:
        assert f.image.shape == (48, 160, 3) and f.image.dtype == np.uint8
        assert set(f.extras) == set(EXTRA_KEYS)
        assert f.extras["depth"].shape == (48, 160) and f.extras["depth"].dtype == np.float32
        np.testing.assert_allclose(f.T_world_cam, gt[f.index], atol=1e-12)
        assert f.timestamp == pytest.approx(f.index / source.config.fps)
    assert frames[0].extras["flow_bwd"] is None and frames[-1].extras["flow_fwd"] is None
    assert frames[3].extras["flow_fwd"].shape == (48, 160, 2)


def test_source_stride_keeps_flows_to_full_sequence_neighbours_and_resize_rescales_k():
    cfg = SyntheticConfig(num_frames=12, width=320, height=96)
    source = SyntheticSource(cfg, SourceOptions(stride=3, max_frames=3, resize=(160, 48)))
    frames = list(source)
    assert [f.index for f in frames] == [0, 3, 6]
    np.testing.assert_allclose(source.camera.K, Camera.from_fov(320, 96, cfg.fov_deg).rescaled(160, 48).K)
    world = SyntheticWorld(cfg)
    reference = world.render(3, 160, 48)
    f = frames[1]
    assert f.image.shape == (48, 160, 3)
    np.testing.assert_array_equal(f.image, reference.image)
    np.testing.assert_array_equal(f.extras["flow_fwd"], reference.flow_fwd)  # 3 -> 4, not 3 -> 6
    np.testing.assert_allclose(f.camera.K, reference.K)
    gt = source.ground_truth()
    np.testing.assert_allclose(gt[1], invert(world.pose(0)) @ world.pose(3), atol=1e-12)


def test_source_without_flow_is_cheaper_and_says_so(tmp_path):
    path = tmp_path / "drive.yaml"
    path.write_text("num_frames: 3\nwidth: 64\nheight: 32\n")
    source = SyntheticSource.from_yaml(path, with_flow=False)
    assert len(source) == 3 and source.camera.size == (64, 32)
    f = next(iter(source))
    assert f.extras["flow_fwd"] is None and f.extras["depth"].shape == (32, 64)
    assert source.describe()["source"] == "synthetic"


def test_a_bare_flat_road_has_the_analytic_ground_depth():
    cfg = SyntheticConfig(num_frames=4, width=96, height=32, buildings_per_100m=0, poles_per_100m=0,
                          parked_cars_per_100m=0, hedges_per_100m=0, num_moving_objects=0,
                          pitch_amplitude_deg=0.0, roll_amplitude_deg=0.0)
    f = SyntheticWorld(cfg).render(2)
    assert set(np.unique(f.object_id)) == {0, 1} and not f.dynamic.any()
    # Without pitch and roll the ground is the world plane y = +1.6 m (y down): a pixel ray r
    # (camera frame, z = 1) meets it at depth 1.6 / (R_world_cam r)_y.
    H, W = f.depth.shape
    u, v = np.meshgrid(np.arange(W), np.arange(H))
    rays = np.linalg.inv(f.K) @ np.stack([u.ravel(), v.ravel(), np.ones(H * W)])
    down = (f.T_world_cam[:3, :3] @ rays)[1].reshape(H, W)
    ground = f.object_id == 1
    assert ground.mean() > 0.3 and np.all(down[ground] > 0)
    np.testing.assert_allclose(f.depth[ground], (cfg.camera_height - f.T_world_cam[1, 3]) / down[ground],
                               rtol=1e-5)
    assert np.all(f.sky == (f.object_id == 0)) and f.sky[0].all()
