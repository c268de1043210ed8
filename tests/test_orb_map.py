"""The map-based ``orb`` front end (:mod:`baselines.orb_map`): scale, recovery, loss reasons, observations.

Metrics: ATE is the RMSE of camera positions after Sim(3) Umeyama alignment (``tests/vo_accuracy``);
the scale test compares path lengths after fixing the unit with the first baseline only (no
alignment), which is what a monocular map must keep.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import yaml

from baselines.opencv_vo import OrbFrontEnd, detect_orb_bucketed
from baselines.local_map import MapPoints
from baselines.orb_map import LOSS_REASONS, OrbMapConfig, OrbMapFrontEnd, load_config
from vo_core.errors import InputError
from vo_core.frontend import TrackObservations
from vo_core.pose import relative_pose, rotation_angle_deg
from vo_app.registry import build_frontend, frontend_class
from vo_core.frontend import loss_reason_counts
from vo_core.sources.images import ImageFolderSource
from vo_accuracy import ate_sim3_m, path_length_m


@pytest.fixture(scope="module")
def kitti00(shared_data):
    return list(ImageFolderSource(shared_data / "kitti00_f000-150_gray"))


@pytest.fixture(scope="module")
def kitti00_run(kitti00):
    return OrbMapFrontEnd().run(kitti00[:50])


def _renumber(frames):
    return [dataclasses.replace(f, index=k, timestamp=0.1 * k) for k, f in enumerate(frames)]


def _first_baseline_scale(result, gt) -> tuple[float, int]:
    """GT length / estimated length of the first posed motion (the map's unit): (scale, frame)."""
    for s in result.steps[1:]:
        if not s.tracking_lost:
            k = result.posed_indices.index(s.index)
            est = np.linalg.norm(result.poses[k, :3, 3] - result.poses[0, :3, 3])
            return float(np.linalg.norm(gt[k, :3, 3] - gt[0, :3, 3]) / est), k
    raise AssertionError("nothing was posed")


# --- the scale is carried by the map -----------------------------------------------------------------

@pytest.fixture(scope="module")
def synthetic_300():
    synthetic = pytest.importorskip("vo_core.sources.synthetic")
    from vo_core.synthetic import SyntheticConfig

    return list(synthetic.SyntheticSource(SyntheticConfig(num_frames=300, seed=7), with_flow=False))


@pytest.mark.slow
def test_map_holds_the_scale_where_the_frame_to_frame_chain_does_not(synthetic_300):
    """300 frames (≈ 300 m, exact ground truth). The unit is the first baseline's (the first posed
    motion); the drift is the change of the estimate/GT speed ratio from the first to the last 100 frames.

    Measured when written (seed 7): map path −3.4 % with the first baseline's unit, speed ratio
    0.507 → 0.472 (−7 %, most of it in the first 30 frames); frame-to-frame chain 0.375 → 0.216
    (−42 %), whose path length happened to land within 0.2 % with its first baseline — the path length
    alone does not tell a held scale from a wandering one, so the drift is what is asserted. With the
    focal length self-calibrated (the default since): path −5.4 % here (−4.4 % with one OpenCV thread),
    drift −2.8 % (held, one thread: −0.9 %, −2.8 %): the young map's BA re-poses the first keyframe pair,
    so the first baseline's unit moves by a few per cent; the speed drift is what holds. Other worlds
    (``benchmarks/bench_map_scale.py``, seeds 0 / 1): path −3.5 / −9.0 %, drift −4.5 / −13.8 %, against orb's
    −19.5 / −29.8 % and klt's −24.0 / −40.6 % path: the map shrinks slowly on every seed, the chains fast.
    """
    gt = np.stack([f.T_world_cam for f in synthetic_300])
    v_gt = np.linalg.norm(np.diff(gt[:, :3, 3], axis=0), axis=1)
    path_err, drift = {}, {}
    for name, frontend in (("map", OrbMapFrontEnd()), ("f2f", OrbFrontEnd())):
        result = frontend.run(synthetic_300)
        scale, _ = _first_baseline_scale(result, gt)
        path_err[name] = path_length_m(result.poses) * scale / path_length_m(gt) - 1.0
        ratio = np.linalg.norm(np.diff(result.poses[:, :3, 3], axis=0), axis=1) / v_gt
        drift[name] = np.median(ratio[-100:]) / np.median(ratio[:100]) - 1.0
    assert abs(path_err["map"]) < 0.07, path_err
    assert abs(drift["map"]) < 0.05 and abs(drift["f2f"]) > 0.20, drift


def test_initialisation_waits_while_a_homography_explains_the_motion():
    """The embedded drive as a 25 fps camera sees it (416×128, 0.4 m a frame): the first pair's matches fit a
    homography nearly as well as an essential matrix (ratio 0.80), whose translation is then far off.
    With the gate the map waits 3 frames (low_parallax, the ratio in the reason) and the per-frame rotation
    error stays at 0.07 deg; initialised at once it was 0.61 deg (measured when written). The parallax gate
    alone (two_view.initial_parallax: the derotated parallax capped at 1.5 x the raw displacement, 1.04 px at
    frame 1) waits too."""
    synthetic = pytest.importorskip("vo_core.sources.synthetic")
    from vo_core.synthetic import SyntheticConfig
    from vo_accuracy import mean_rotation_error_deg

    source = synthetic.SyntheticSource(SyntheticConfig(seed=2024, num_frames=150, fps=25.0, speed=0.4), with_flow=False)
    frames = [f for _, f in zip(range(40), source)]
    gt = np.stack([f.T_world_cam for f in frames])
    gated = OrbMapFrontEnd().run(frames)
    parallax_only = OrbMapFrontEnd(init_max_homography_ratio=1.0).run(frames)
    at_once = OrbMapFrontEnd(init_max_homography_ratio=1.0, init_min_parallax_px=1e-6).run(frames)
    first = gated.steps[1].diagnostics
    assert first["reason"] == "low_parallax" and "homography" in first["reason_detail"]
    assert first["homography_ratio"] > 0.7
    assert 1 <= len(gated.tracking_lost_frames) <= 4 and not at_once.tracking_lost_frames
    assert mean_rotation_error_deg(gated.poses, gt) < 0.15 < 0.4 < mean_rotation_error_deg(at_once.poses, gt)
    assert parallax_only.tracking_lost_frames and mean_rotation_error_deg(parallax_only.poses, gt) < 0.15


def test_map_points_keep_their_widest_triangulation_angle():
    """A point 10 m ahead, created from a pair under 2 deg: a keyframe 10 m to the side sees it under
    45 deg and widens it; a nearer keyframe (a narrower angle) leaves it; culling keeps rows aligned."""
    m = MapPoints()
    m.add(np.array([[0.0, 0.0, 10.0], [5.0, 0.0, 10.0]]), np.zeros((2, 32), np.uint8), 1, angle_deg=2.0,
          ref_centre=np.zeros(3))
    m.widen_angles(np.array([0]), np.array([10.0, 0.0, 0.0]))
    np.testing.assert_allclose(m.angle_deg, [45.0, 2.0])
    m.widen_angles(np.array([0, 1]), np.array([0.1, 0.0, 0.0]))
    np.testing.assert_allclose(m.angle_deg, [45.0, 2.0])  # 0.3 and 0.46 deg from there: narrower
    m.widen_angles(np.array([1]), np.array([15.0, 0.0, 0.0]))
    np.testing.assert_allclose(m.angle_deg, [45.0, np.degrees(np.arctan2(5.0, 10.0) + np.arctan2(10.0, 10.0))])
    m.cull(np.array([False, True]))
    assert len(m.angle_deg) == len(m.ref_centre) == len(m) == 1


def test_pose_uses_only_points_with_a_wide_enough_angle(kitti00):
    """The angle gate decides which points pose a frame: at an impossible 179 deg no point qualifies and
    every frame is posed as when no point is seen by enough keyframes; a 1.5 deg gate changes poses."""
    frames = kitti00[:15]
    runs = {key: OrbMapFrontEnd(**opts).run(frames).poses for key, opts in (
        ("none", {"pose_min_angle_deg": 179.0}), ("unconfirmed", {"pose_min_observations": 10 ** 6}),
        ("off", {"pose_min_angle_deg": 0.0}), ("gate", {"pose_min_angle_deg": 1.5}))}
    np.testing.assert_array_equal(runs["none"], runs["unconfirmed"])
    assert not np.array_equal(runs["off"], runs["gate"])


def test_depth_information_discounts_a_low_angle_point_along_its_projected_ray():
    """pose_depth_sigma_deg: a point triangulated under 0.5 deg at 80 m keeps its full information across
    its projected creation ray and loses it along the ray by the pixel shift of a one-sigma depth error
    (checked by projecting the moved point); a 30 deg point is barely touched; off, the scalar weights
    come back unchanged."""
    K = np.array([[718.0, 0.0, 607.0], [0.0, 718.0, 185.0], [0.0, 0.0, 1.0]])
    front = OrbMapFrontEnd(pose_depth_sigma_deg=0.02)
    m = MapPoints()
    centre = np.array([0.0, 0.0, 0.0])
    X = np.array([[12.0, 1.0, 80.0], [3.0, 0.5, 20.0]])
    m.add(X, np.zeros((2, 32), np.uint8), 0, angle_deg=np.array([0.5, 30.0]), ref_centre=centre)
    front._map = m
    T = np.eye(4)
    T[:3, 3] = [4.0, 0.0, 10.0]  # the frame, 10 m further along and 4 m aside (T_world_cam)
    w = np.array([1.0, 1.0 / 1.44])
    info = front._depth_information(np.arange(2), T, K, w)

    def pixel(P):
        Pc = P - T[:3, 3]
        return K[:2, :2] @ (Pc[:2] / Pc[2]) + K[:2, 2]

    ray = (X[0] - centre) / np.linalg.norm(X[0] - centre)
    step = np.linalg.norm(X[0]) * np.radians(0.02) / np.radians(0.5)  # 3.2 m
    delta = (pixel(X[0] + step * ray) - pixel(X[0] - step * ray)) / 2  # ~1.2 px, central difference
    along = delta / np.linalg.norm(delta)
    across = np.array([-along[1], along[0]])
    assert across @ info[0] @ across == pytest.approx(w[0], rel=1e-6)
    assert along @ info[0] @ along == pytest.approx(w[0] / (1 + w[0] * delta @ delta), rel=0.05)
    assert along @ info[0] @ along < 0.5 * w[0]
    np.testing.assert_allclose(info[1], w[1] * np.eye(2), rtol=0.05, atol=0.01)
    off = OrbMapFrontEnd()
    off._map = m
    assert off._depth_information(np.arange(2), T, K, w) is w


def test_keypoints_carry_their_octave_and_weigh_by_it(kitti00):
    """Every keyframe keeps the pyramid level of each keypoint (ORB's 8 levels, most above 0 on KITTI);
    with octave_weights off the poses differ (the weights are used); the detector gives one octave
    per keypoint."""
    frames = kitti00[:15]
    front = OrbMapFrontEnd()
    weighted = front.run(frames).poses
    cfg = front.config
    for kf in front._keyframes:
        assert kf.octaves is not None and len(kf.octaves) == len(kf.pts)
        assert kf.octaves.min() >= 0 and kf.octaves.max() < cfg.n_levels
    assert np.mean(np.concatenate([kf.octaves for kf in front._keyframes]) > 0) > 0.3
    plain = OrbMapFrontEnd(octave_weights=False).run(frames).poses
    assert not np.array_equal(weighted, plain)
    pts, desc, octaves = detect_orb_bucketed(frames[0].gray, front._orb, cfg.n_features, cfg.grid_cols,
                                             cfg.grid_rows)
    assert len(octaves) == len(pts) == len(desc) and octaves.max() < cfg.n_levels
    # ORB-SLAM's chi-square test: the inlier threshold grows with the octave's sigma (1.2^octave).
    front._octaves = np.array([0, 1, 4])
    weights = front._weights(np.arange(3))
    np.testing.assert_allclose(front._threshold(weights), cfg.pnp_threshold_px * 1.2 ** np.array([0, 1, 4]))
    np.testing.assert_allclose(weights, 1.2 ** (-2.0 * np.array([0, 1, 4])))
    off = OrbMapFrontEnd(octave_weights=False)
    assert off._weights(np.arange(3)) is None and off._threshold(off._weights(np.arange(3))) == cfg.pnp_threshold_px


# --- KITTI 00: accuracy, measurements, observations --------------------------------------------------

def test_kitti00_tracks_with_the_map(kitti00_run, kitti00):
    result = kitti00_run
    gt = np.stack([f.T_world_cam for f in kitti00[:50]])
    assert result.tracking_lost_frames == [] and len(result.steps) == 50
    # Measured when written: 0.21 m over 40 m (klt 0.23 m on the same frames).
    assert ate_sim3_m(result.poses, gt) < 0.5
    np.testing.assert_allclose(result.poses[0], np.eye(4), atol=1e-12)
    assert np.all(np.diff(result.poses[:, 2, 3]) > 0)  # forward is +z (a T_i_j / T_j_i mix-up goes back)
    sources = {s.diagnostics["pose_source"] for s in result.steps[2:]}
    assert sources == {"map"}  # the essential matrix only initialised the map
    kf = {s.index for s in result.steps if s.keyframe}
    for s in result.steps[1:]:
        m = s.measurements[0]
        assert m.j == s.index and m.i < m.j and m.i == s.diagnostics["reference_keyframe"] and m.i in kf
        # T_i_j (camera j in camera i): its rotation is the ground truth's relative rotation.
        R_gt = relative_pose(gt[m.i], gt[m.j])[:3, :3]
        assert rotation_angle_deg(R_gt.T @ m.T_i_j[:3, :3]) < 0.5
        assert np.all(m.sigmas > 0) and not m.scale_known


def test_keyframes_carry_observations_with_run_unique_ids(kitti00_run):
    kfs = [s for s in kitti00_run.steps if s.keyframe]
    assert kfs[0].index == 0 and kfs[0].observations is None  # the origin: no map yet
    assert 10 <= len(kfs) <= 60
    seen: dict[int, int] = {}
    for s in kfs[1:]:
        obs = s.observations
        assert isinstance(obs, TrackObservations) and len(obs.track_ids) >= 100
        assert len(np.unique(obs.track_ids)) == len(obs.track_ids)  # one pixel per point per keyframe
        assert np.all(np.isfinite(obs.pixels_uv)) and np.all(obs.depths > 0)
        assert np.all((obs.pixels_uv >= 0) & (obs.pixels_uv <= [1241, 376]))
        for i in obs.track_ids:
            seen[int(i)] = seen.get(int(i), 0) + 1
    # Tracks live over several keyframes: most ids of a keyframe were already seen in the one before.
    shared = [len(np.intersect1d(a.observations.track_ids, b.observations.track_ids)) / len(b.observations.track_ids)
              for a, b in zip(kfs[1:], kfs[2:])]
    assert np.median(shared) > 0.4
    assert max(seen.values()) >= 5


def test_observations_agree_with_the_poses(kitti00_run):
    """An id seen in two keyframes is one scene point: the depth one keyframe reports carries its pixel
    onto the other keyframe's pixel (within a few pixels)."""
    kfs = [s for s in kitti00_run.steps if s.keyframe][1:]
    errs = []
    for a, b in zip(kfs, kfs[1:]):
        ids, ia, ib = np.intersect1d(a.observations.track_ids, b.observations.track_ids, return_indices=True)
        K = a.observations.K
        ray = np.c_[a.observations.pixels_uv[ia], np.ones(len(ia))] @ np.linalg.inv(K).T
        X_a = ray * a.observations.depths[ia, None]
        T_b_a = relative_pose(b.T_world_cam, a.T_world_cam)
        X_b = X_a @ T_b_a[:3, :3].T + T_b_a[:3, 3]
        uv = X_b[:, :2] / X_b[:, 2:] * np.diag(K)[:2] + K[:2, 2]
        errs.append(np.median(np.linalg.norm(uv - b.observations.pixels_uv[ib], axis=1)))
    # Keyframe poses were refined by local BA after they were reported, so allow a few pixels.
    assert np.median(errs) < 3.0


# --- loss, recovery, reasons -----------------------------------------------------------------------

def test_blank_stretch_is_bridged_by_the_map_without_reinitialising(kitti00):
    """Five black frames: lost with a reason, pose held; then the map (the keyframes before the gap)
    poses the next frame again, no new map, and the path continues with the same scale."""
    frames = _renumber(kitti00[:20] + [dataclasses.replace(kitti00[19], image=np.zeros_like(kitti00[19].image))] * 5
                       + kitti00[20:35])
    result = OrbMapFrontEnd().run(frames)
    assert result.tracking_lost_frames == [20, 21, 22, 23, 24]
    for s in result.steps[20:25]:
        assert s.diagnostics["reason"] == "no_features" and s.measurements == []
        np.testing.assert_array_equal(s.T_world_cam, result.steps[19].T_world_cam)
    assert result.notes["reinitialised"] == 0 and result.lost_by_reason == {"no_features": 5}
    after = result.steps[25]
    assert not after.tracking_lost and after.measurements[0].i < 20
    real = [k for k in range(len(frames)) if not 20 <= k < 25]
    gt = np.stack([frames[k].T_world_cam for k in real])
    assert ate_sim3_m(result.poses[real], gt) < 0.3  # 35 frames, 28 m


def test_jump_back_is_found_again_without_reinitialising(kitti00):
    """After a gap the camera is shown where it was 6 frames earlier (the motion model predicts ~10 m
    ahead): the frame is posed against the existing map, not a new one, where it really was."""
    frames = _renumber(kitti00[:40] + [dataclasses.replace(kitti00[39], image=np.zeros_like(kitti00[39].image))] * 3
                       + kitti00[34:45])
    result = OrbMapFrontEnd().run(frames)
    assert result.tracking_lost_frames == [40, 41, 42] and result.notes["reinitialised"] == 0
    assert result.steps[43].diagnostics["pose_source"] in ("map", "relocalised")
    gt = np.stack([f.T_world_cam for f in frames])
    real = [k for k in range(len(frames)) if not 40 <= k < 43]
    assert ate_sim3_m(result.poses[real], gt[real]) < 0.3


def test_relocalisation_poses_a_frame_from_the_previous_keyframes_alone(kitti00):
    """_relocalise (descriptor matches to the keyframes' map points, PnP-RANSAC without a prior, then
    the local-map search) finds a keyframe's frame again from the state after frame 39, where the map
    has it now (the young map's BA moved its keyframes after they were reported)."""
    frontend = OrbMapFrontEnd()
    frontend.run(kitti00[:40])
    kf = [k for k in frontend._keyframes if k.index <= 34][-1]
    pts, desc, frontend._octaves = frontend._detect(kitti00[kf.index].gray, frontend._orb)
    from scipy.spatial import cKDTree

    trk = frontend._relocalise(kitti00[kf.index], pts, desc, cKDTree(pts))
    assert trk.ok and trk.pose_source == "relocalised" and trk.reference_keyframe is not None
    dist = np.linalg.norm(trk.T_world_cam[:3, 3] - kf.T_world_cam[:3, 3])
    nxt = [k for k in frontend._keyframes if k.index > kf.index][0]
    step = np.linalg.norm(nxt.T_world_cam[:3, 3] - kf.T_world_cam[:3, 3]) / (nxt.index - kf.index)
    assert dist < 0.2 * step  # the same place as the map's keyframe, within a fifth of a frame's motion
    # A frame from elsewhere (noise) is not relocalised, and says why.
    noise = np.random.default_rng(1).integers(0, 256, kitti00[0].image.shape, dtype=np.uint8)
    npts, ndesc, frontend._octaves = frontend._detect(noise, frontend._orb)
    bad = frontend._relocalise(kitti00[34], npts, ndesc, cKDTree(npts))
    assert not bad.ok and "relocalisation" in bad.detail


def test_lost_frames_carry_reasons_and_the_summary_counts_them(kitti00):
    noise = np.random.default_rng(0).integers(0, 256, kitti00[0].image.shape, dtype=np.uint8)
    seq = _renumber(kitti00[:8] + [dataclasses.replace(kitti00[8], image=noise),
                                   dataclasses.replace(kitti00[8], image=np.zeros_like(noise))] + kitti00[8:14])
    result = OrbMapFrontEnd().run(seq)
    assert result.tracking_lost_frames == [8, 9]
    reasons = [result.steps[k].diagnostics["reason"] for k in (8, 9)]
    assert reasons == ["few_matches", "no_features"] and set(reasons) <= set(LOSS_REASONS)
    assert all(result.steps[k].diagnostics["reason_detail"] for k in (8, 9))
    assert result.lost_by_reason == loss_reason_counts(result.steps) == {"few_matches": 1, "no_features": 1}
    assert not any(s.tracking_lost for s in result.steps[10:])


def test_loss_reason_counts_of_sentences():
    from vo_core.frontend import StepResult

    steps = [StepResult(k, 0.0, np.eye(4), tracking_lost=True, diagnostics={"reason": r})
             for k, r in enumerate(["too few matches to keyframe 3 (20 < 60)", "too few matches to keyframe 9 (2 < 60)",
                                    "static frame: median flow 0.1 px", None])]
    steps.append(StepResult(9, 0.0, np.eye(4)))
    assert loss_reason_counts(steps) == {"too few matches to keyframe #": 2, "static frame": 1, "unknown": 1}


@pytest.mark.parametrize("image", ["black", "flat", "tiny", "one_corner"])
def test_bad_input_is_a_lost_frame_never_an_exception(kitti00, image):
    f = kitti00[0]
    h, w = f.image.shape
    bad = {"black": np.zeros((h, w), np.uint8), "flat": np.full((h, w), 128, np.uint8),
           "tiny": f.image, "one_corner": np.zeros((h, w), np.uint8)}[image]
    if image == "one_corner":
        bad[100:140, 300:340] = 255
    frames = [f, kitti00[1]] + [dataclasses.replace(f, image=bad)] * 3 + kitti00[2:6]
    if image == "tiny":
        frames = [dataclasses.replace(g, image=g.image[:40, :60], camera=g.camera) for g in frames]
    result = OrbMapFrontEnd(max_lost_frames=1).run(_renumber(frames))
    assert len(result.steps) == len(frames) and np.all(np.isfinite(result.poses))
    for s in result.steps:
        if s.tracking_lost:
            assert s.diagnostics["reason"] in LOSS_REASONS


def test_all_frames_blank_and_a_first_frame_blank(kitti00):
    blank = [dataclasses.replace(kitti00[0], image=np.zeros_like(kitti00[0].image))] * 4
    result = OrbMapFrontEnd().run(_renumber(blank))
    assert result.tracking_lost_frames == [0, 1, 2, 3]
    result = OrbMapFrontEnd().run(_renumber(blank[:1] + kitti00[:6]))
    assert result.tracking_lost_frames == [0]
    np.testing.assert_allclose(result.poses[1], np.eye(4))  # the world starts at the first usable frame


def test_run_resets_state_and_is_deterministic(kitti00):
    frontend = OrbMapFrontEnd()
    first, second = frontend.run(kitti00[:10]), frontend.run(kitti00[:10])
    np.testing.assert_array_equal(first.poses, second.poses)
    ids = [s.observations.track_ids for s in second.steps if s.observations is not None]
    assert min(ids[0]) == 0  # a new run numbers its points from 0 again


def test_mapping_in_its_thread_builds_the_same_map_and_poses(kitti00):
    """async_mapping runs each keyframe's mapping while the next frame is detected; the next frame is
    tracked against the finished map, so every non-keyframe pose, the keyframes and the final map are
    the same as with the mapping in line. A keyframe reports its tracked pose (the BA's refinement of it
    stays internal); in both, its track observations are the points it tracked."""
    frames = kitti00[:30]
    runs = {}
    for threaded in (True, False):
        front = OrbMapFrontEnd(async_mapping=threaded)
        runs[threaded] = (front.run(frames), front._map.X.copy(), [kf.T_world_cam for kf in front._keyframes])
    (a, map_a, kf_a), (b, map_b, kf_b) = runs[True], runs[False]
    is_kf = [s.keyframe for s in b.steps]
    assert [s.keyframe for s in a.steps] == is_kf and 5 < sum(is_kf) < len(frames)
    plain = ~np.array(is_kf)
    np.testing.assert_array_equal(a.poses[plain], b.poses[plain])
    np.testing.assert_array_equal(map_a, map_b)
    np.testing.assert_array_equal(np.stack(kf_a), np.stack(kf_b))
    moved = [np.linalg.norm(pa[:3, 3] - pb[:3, 3]) for pa, pb, k in zip(a.poses, b.poses, is_kf) if k]
    assert max(moved) > 0  # the keyframes' reported poses are the tracked ones
    # Both report the points each keyframe tracked, not those it then triangulated (ids above them).
    for sa, sb in zip(a.steps, b.steps):
        if sa.observations is not None:
            np.testing.assert_array_equal(sa.observations.track_ids, sb.observations.track_ids)
            np.testing.assert_array_equal(sa.observations.depths, sb.observations.depths)
    # A keyframe's new points reach the back end through the next keyframes that track them.
    tracked = [s.observations.track_ids for s in b.steps[2:] if s.observations is not None]
    assert all(len(ids) >= 30 for ids in tracked)
    assert all(a.max() < b_.max() for a, b_ in zip(tracked, tracked[1:]))


# --- configuration and registry ----------------------------------------------------------------------

def test_preset_mirrors_the_dataclass_and_the_registry_names(repo_root):
    data = yaml.safe_load((repo_root / "configs/run/orb-map.yaml").read_text())
    assert data["frontend"] == "orb-map" and data["options"] == dataclasses.asdict(OrbMapConfig())
    assert load_config(OrbMapConfig, repo_root / "configs/run/orb-map.yaml") == OrbMapConfig()
    # `orb` stays the frame-to-frame tracker until the map-based one is better on every clip.
    assert frontend_class("orb-map") is OrbMapFrontEnd and frontend_class("orb") is OrbFrontEnd
    assert build_frontend("orb-map", min_features=50).config.min_features == 50
    with pytest.raises(InputError, match="unknown option"):
        OrbMapFrontEnd(search_radius=3)
    with pytest.raises(InputError, match="must be > 0"):
        OrbMapFrontEnd(search_radius_px=0.0)
    with pytest.raises(InputError, match="preset for front end 'orb'"):
        OrbMapFrontEnd(config=repo_root / "configs/run/orb.yaml")


def test_self_calibration_moves_a_wrong_focal_length_towards_the_truth():
    """The synthetic drive as a 960×540, 60° dashcam sees it, given a K 10 % too short (a --fov guess):
    the self-calibrated focal length moves towards the truth and the trajectory is better than with
    the guess held (measured when written: estimate 0.900 → 0.923 × the true fx in 150 frames, straight
    roads tell the focal length apart slowly; ATE 0.251 m against 0.346 m held)."""
    synthetic = pytest.importorskip("vo_core.sources.synthetic")
    from vo_core.synthetic import SyntheticConfig
    from baselines.local_ba import scale_focal

    source = synthetic.SyntheticSource(SyntheticConfig(seed=11, num_frames=150, width=960, height=540, fov_deg=60.0,
                                                       fps=25.0, speed=1.0), with_flow=False)
    frames = list(source)
    gt = np.stack([f.T_world_cam for f in frames])
    short_camera = dataclasses.replace(frames[0].camera, K=scale_focal(frames[0].camera.K, 0.9))
    frames = [dataclasses.replace(f, camera=short_camera) for f in frames]
    refined = OrbMapFrontEnd().run(frames)
    held = OrbMapFrontEnd(focal_sigma=0.0).run(frames)
    assert 0.91 < 0.9 * refined.notes["focal_scale"] < 1.0, refined.notes["focal_scale"]
    assert not refined.notes["focal_at_bound"]  # moved, within its +-20 %
    assert "focal_scale" not in held.notes
    assert not refined.tracking_lost_frames
    assert ate_sim3_m(refined.poses, gt) < 0.85 * ate_sim3_m(held.poses, gt)


def _score(errors: dict, key: str, frames, ref_index: int, ref_uv, target: int, u_det, u_new) -> None:
    """Both errors against the true projection of frame ``ref_index``'s ``ref_uv`` into ``target``: the detected
    keypoint's under "detected", the new one's under ``key``; only where the detection is within 2 px of it
    (not a mismatch)."""
    truth = _true_projection(frames, ref_index, ref_uv, target)
    if truth is not None and np.linalg.norm(u_det - truth) < 2.0:
        errors["detected"].append(np.linalg.norm(u_det - truth))
        errors[key].append(np.linalg.norm(u_new - truth))


def _assert_closer_than_detected(errors: dict, key: str) -> None:
    assert len(errors["detected"]) > 500
    assert np.median(errors[key]) < 0.8 * np.median(errors["detected"]), \
        (np.median(errors[key]), np.median(errors["detected"]))


def _true_projection(frames, index: int, uv: np.ndarray, target: int) -> np.ndarray | None:
    """The synthetic frame ``index``'s pixel ``uv`` on its true depth, projected into frame ``target``'s true
    camera (None off the image)."""
    d = frames[index].extras["depth"]
    x, y = int(round(uv[0])), int(round(uv[1]))
    if not (0 <= x < d.shape[1] and 0 <= y < d.shape[0]):
        return None
    K = frames[index].camera.K
    X = np.linalg.inv(K) @ np.r_[uv, 1.0] * d[y, x]
    T = np.linalg.inv(frames[target].T_world_cam) @ frames[index].T_world_cam
    q = K @ (T[:3, :3] @ X + T[:3, 3])
    return q[:2] / q[2]


def test_relocalised_observations_follow_the_true_flow_closer_than_detections():
    """obs_lk_window_px: a keyframe's observations of map points are moved by Lucas-Kanade (≤ 1 px) from each
    point's previous observation. On the synthetic drive (exact depth and poses) the moved observations sit
    nearer the true projection of the point seen in the previous observation than the detections do
    (ORB's detected flow reads long at coarse octaves: benchmarks/bench_keypoint_bias.py). Measured when
    written: median 0.667 px detected, 0.424 px moved."""
    synthetic = pytest.importorskip("vo_core.sources.synthetic")
    from vo_core.synthetic import SyntheticConfig

    frames = list(synthetic.SyntheticSource(SyntheticConfig(num_frames=40, seed=1), with_flow=False))
    front = OrbMapFrontEnd(obs_lk_window_px=7)
    moved, errors = [], {"detected": [], "relocalised": []}
    relocalised = front._relocalised

    def spy(kf, pids, uv):
        out = relocalised(kf, pids, uv)
        moved.append(np.linalg.norm(out - np.asarray(uv, np.float64).reshape(-1, 2), axis=1))
        obs = front._obs
        for pid, u_det, u_lk in zip(pids, np.asarray(uv, np.float64).reshape(-1, 2), out):
            rows = np.flatnonzero((obs.pid == pid) & (obs.kf != kf.counter))
            if not len(rows):
                continue
            prev = next((k for k in front._keyframes if k.counter == obs.kf[rows[-1]]), None)
            if prev is None:
                continue
            _score(errors, "relocalised", frames, prev.index, obs.uv[rows[-1]], kf.index, u_det, u_lk)
        return out

    front._relocalised = spy
    front.run(frames)
    moved = np.concatenate(moved)
    assert moved.max() <= 1.0 + 1e-6 and (moved > 0.01).mean() > 0.3
    _assert_closer_than_detected(errors, "relocalised")


def test_aligned_observations_are_the_same_surface_point_as_the_first_view():
    """obs_align_half_px: a keyframe's observations of map points are aligned against each point's first kept
    observation, its patch warped by the affine map of the poses and the point's depth
    (baselines.patch_align). On the synthetic drive (exact depth and poses) they sit nearer the true projection
    of that first observation than the re-detected keypoints do, which slide as the image expands. Measured
    when written: median 0.79 px detected, 0.57 px aligned (3532 observations; the warp comes from the map's
    own poses and depths, and a failed alignment keeps the detection)."""
    synthetic = pytest.importorskip("vo_core.sources.synthetic")
    from vo_core.synthetic import SyntheticConfig

    frames = list(synthetic.SyntheticSource(SyntheticConfig(num_frames=40, seed=1), with_flow=False))
    front = OrbMapFrontEnd(obs_align_half_px=4)
    errors = {"detected": [], "aligned": []}
    aligned = front._aligned

    def spy(kf, pids, uv, K):
        out = aligned(kf, pids, uv, K)
        obs = front._obs
        for pid, u_det, u_al in zip(pids, np.asarray(uv, np.float64).reshape(-1, 2), out):
            rows = np.flatnonzero((obs.pid == pid) & (obs.kf != kf.counter) & np.isin(obs.kf, list(front._align_refs)))
            if not len(rows):
                continue
            ref = front._align_refs[int(obs.kf[rows[0]])][0]
            _score(errors, "aligned", frames, ref.index, obs.uv[rows[0]], kf.index, u_det, u_al)
        return out

    front._aligned = spy
    front.run(frames)
    _assert_closer_than_detected(errors, "aligned")
