"""The OpenCV front ends ``orb`` and ``klt`` against ground truth on real and synthetic drives.

Metrics (ATE after Sim(3) alignment, mean rotation error per frame pair) and thresholds follow the
protocol in ``vo_accuracy``'s docstring.
"""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
import pytest
import yaml

from baselines.opencv_vo import KltConfig, KltFrontEnd, OrbConfig, OrbFrontEnd, load_config, tracks_return
from vo_core.errors import InputError
from vo_core.frontend import FrontEnd
from vo_core.pose import relative_pose, rotation_angle_deg
from vo_app.registry import build_frontend, frontend_class
from vo_core.sources.images import ImageFolderSource
from vo_accuracy import FRONT_ENDS, ate_sim3_m, mean_rotation_error_deg, path_length_m, run_on


@pytest.fixture(scope="module")
def kitti00(shared_data):
    return list(ImageFolderSource(shared_data / "kitti00_f000-150_gray"))


@pytest.fixture(scope="module")
def kitti00_runs(kitti00):
    return {name: run_on(name, kitti00) for name in FRONT_ENDS}


# --- KITTI 00: 151 frames, 110 m with a right turn ------------------------------------------------

# Measured when written (default configs): orb ATE 0.58 m, rot 0.120°/frame; klt 0.49 m, 0.055°/frame.
KITTI00_LIMITS = {"orb": (1.2, 0.22), "klt": (1.0, 0.11)}


@pytest.mark.parametrize("name", list(FRONT_ENDS))
def test_kitti00_trajectory_against_ground_truth(kitti00_runs, name):
    result, gt = kitti00_runs[name]
    assert len(result.steps) == len(gt) == 151 and result.posed_indices == list(range(151))
    assert 109.5 < path_length_m(gt) < 110.3
    ate, rot = ate_sim3_m(result.poses, gt), mean_rotation_error_deg(result.poses, gt)
    max_ate, max_rot = KITTI00_LIMITS[name]
    assert ate < max_ate, f"{name}: ATE {ate:.3f} m over 110 m"
    assert rot < max_rot, f"{name}: rotation error {rot:.4f} deg/frame"
    # Clear road, good texture: no frame is lost, and the scale comes from triangulation.
    assert result.tracking_lost_frames == []
    sources = [s.diagnostics["scale_source"] for s in result.steps[1:]]
    assert sources.count("triangulation") >= 140


@pytest.mark.parametrize("name", list(FRONT_ENDS))
def test_kitti00_pose_convention_and_scale_chain(kitti00_runs, name):
    result, gt = kitti00_runs[name]
    P = result.poses
    np.testing.assert_allclose(P[0], np.eye(4), atol=1e-12)
    # The car drives forward: camera z grows in the first camera's frame (a T_j_i/T_i_j mix-up
    # sends it backwards).
    assert np.all(np.diff(P[:60, 2, 3]) > 0)
    # The right turn (frames 100-130) yaws the camera by about +y in T_world_cam, as ground truth.
    yaw_est = np.degrees(np.arctan2(P[140, 0, 2], P[140, 2, 2]))
    yaw_gt = np.degrees(np.arctan2(gt[140, 0, 2], gt[140, 2, 2]))
    assert abs(yaw_est - yaw_gt) < 3.0 and abs(yaw_gt) > 30.0
    # The relative scale is consistent: per-frame speed ratio (estimate / GT) varies little
    # along the drive (unit gauge aside), far less than a chain without scale propagation.
    v_est = np.linalg.norm(np.diff(P[:, :3, 3], axis=0), axis=1)
    v_gt = np.linalg.norm(np.diff(gt[:, :3, 3], axis=0), axis=1)
    ratio = v_est[10:] / v_gt[10:]
    assert np.median(ratio[-30:]) / np.median(ratio[:30]) == pytest.approx(1.0, abs=0.25)


@pytest.mark.parametrize("name", list(FRONT_ENDS))
def test_kitti00_measurements_and_diagnostics(kitti00_runs, name):
    result, gt = kitti00_runs[name]
    keys = {"n_features", "n_matches", "n_inliers", "parallax_px", "keyframe", "scale_ratio", "scale_source",
            "reprojection_px", "time_s"}
    for s in result.steps:
        assert keys <= set(s.diagnostics)
    kf = [s.index for s in result.steps if s.diagnostics["keyframe"]]
    assert kf[0] == 0 and 20 <= len(kf) <= 151
    skip_rot_err = []
    for s in result.steps[1:]:
        main = s.measurements[0]
        assert main.j == s.index and main.i in kf and main.i < main.j and main.scale_known is False
        assert main.i == s.diagnostics["reference_keyframe"]
        # Each measurement is T_i_j (camera j in camera i), chained from the keyframe's pose.
        T_kf = result.steps[main.i].T_world_cam
        np.testing.assert_allclose(T_kf @ main.T_i_j, s.T_world_cam, atol=1e-9)
        assert np.all(main.sigmas > 0) and main.sigmas.shape == (6,)
        for m in s.measurements[1:]:
            # Keyframes also measure against the keyframe before the last (pose-graph skips).
            assert s.diagnostics["keyframe"] and m.j == s.index and m.i in kf and m.i < main.i
            R_gt = relative_pose(gt[m.i], gt[m.j])[:3, :3]
            skip_rot_err.append(rotation_angle_deg(R_gt.T @ m.T_i_j[:3, :3]))
        d = s.diagnostics
        assert d["n_features"] >= d["n_matches"] >= d["n_inliers"] > 0
        assert 0.0 < d["reprojection_px"] < 2.0 and d["time_s"] > 0
    # Independent and accurate: measured when written, median 0.11° (orb) / 0.06° (klt), max < 1°.
    assert len(skip_rot_err) > 0.8 * (len(kf) - 2)
    assert np.median(skip_rot_err) < 0.25 and max(skip_rot_err) < 2.0


# --- tracking loss ----------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def with_black_and_repeated_frame(kitti00):
    """KITTI 00 frames 0-29 with a black frame after frame 10 and frame 20 shown twice."""
    frames = []
    for f in kitti00[:30]:
        frames.append(f)
        if f.index == 10:
            frames.append(dataclasses.replace(f, image=np.zeros_like(f.image)))
        if f.index == 20:
            frames.append(dataclasses.replace(f))
    # Renumber so every frame has its own index; keep each one's ground truth.
    return [dataclasses.replace(f, index=k, timestamp=0.1 * k) for k, f in enumerate(frames)]


@pytest.mark.parametrize("name", list(FRONT_ENDS))
def test_black_and_static_frames_are_lost_and_hold_the_pose(with_black_and_repeated_frame, name):
    frames = with_black_and_repeated_frame
    black, repeated = 11, 22
    frontend = FRONT_ENDS[name]()
    result = frontend.run(frames)
    assert result.posed_indices == [f.index for f in frames]  # one pose per input frame
    assert result.tracking_lost_frames == [black, repeated]
    steps = {s.index: s for s in result.steps}
    assert "features" in steps[black].diagnostics["reason"]
    assert "static" in steps[repeated].diagnostics["reason"]
    for k in (black, repeated):
        assert steps[k].measurements == []
        assert steps[k].diagnostics["scale_source"] == "held"
        # No motion invented: the lost frame keeps the previous pose exactly.
        P = result.poses
        np.testing.assert_array_equal(P[k], P[k - 1])
    # Tracking resumes against the keyframe before the gap, and the whole run stays accurate.
    assert not steps[black + 1].tracking_lost and steps[black + 1].measurements[0].i < black
    real = [k for k in range(len(frames)) if k not in (black, repeated)]
    gt = np.stack([frames[k].T_world_cam for k in real])
    assert ate_sim3_m(result.poses[real], gt) < 0.4  # 22 m of road; measured 0.1-0.15 m


@pytest.mark.parametrize("name", list(FRONT_ENDS))
def test_noise_frame_is_lost_with_a_reason(kitti00, name):
    noise = np.random.default_rng(0).integers(0, 256, kitti00[6].image.shape, dtype=np.uint8)
    seq = kitti00[:6] + [dataclasses.replace(kitti00[6], image=noise)] + kitti00[6:12]
    seq = [dataclasses.replace(f, index=k) for k, f in enumerate(seq)]
    result = FRONT_ENDS[name]().run(seq)
    assert result.tracking_lost_frames == [6] and len(result.steps) == len(seq)
    # ORB finds features in noise but cannot match them; KLT loses its tracks.
    expected = {"orb": "too few matches", "klt": "too few tracked features"}[name]
    assert result.steps[6].diagnostics["reason"].startswith(expected)
    # No motion invented (a constant-velocity step made 5 units of false path on noise): the noise
    # frame keeps the last pose, and the path stays the path of the real frames.
    P = result.poses
    np.testing.assert_array_equal(P[6], P[5])
    real = [k for k in range(len(seq)) if k != 6]
    steps = np.linalg.norm(np.diff(P[real][:, :3, 3], axis=0), axis=1)
    gt = np.stack([seq[k].T_world_cam for k in real])
    gt_steps = np.linalg.norm(np.diff(gt[:, :3, 3], axis=0), axis=1)
    assert abs(steps.sum() / np.median(steps) - gt_steps.sum() / np.median(gt_steps)) < 1.0


@pytest.mark.parametrize("name", list(FRONT_ENDS))
def test_long_blackout_reanchors_and_never_crashes(kitti00, name):
    frames = list(kitti00[:12])
    black = [dataclasses.replace(frames[5], image=np.zeros_like(frames[5].image))] * 8
    seq = [dataclasses.replace(f, index=k) for k, f in enumerate(frames[:6] + black + frames[6:])]
    result = FRONT_ENDS[name](max_lost_frames=3).run(seq)
    assert len(result.steps) == len(seq) and result.tracking_lost_frames == list(range(6, 14))
    assert np.all(np.isfinite(result.poses))
    # After the blackout the first real frame is measured again (re-anchoring keeps going).
    assert not result.steps[14].tracking_lost


def test_first_frames_black_then_tracking_starts(kitti00):
    seq = [dataclasses.replace(kitti00[0], image=np.zeros_like(kitti00[0].image), index=0)]
    seq += [dataclasses.replace(f, index=k + 1) for k, f in enumerate(kitti00[:6])]
    result = OrbFrontEnd().run(seq)
    assert result.tracking_lost_frames == [0]
    np.testing.assert_allclose(result.poses[1], np.eye(4))  # the world starts at the first usable frame
    assert result.steps[1].diagnostics["keyframe"] and not any(s.tracking_lost for s in result.steps[2:])


# --- ground-truth scale (diagnosis only) -----------------------------------------------------------

@pytest.mark.parametrize("name", list(FRONT_ENDS))
def test_gt_scale_is_labelled_everywhere(kitti00, name):
    frames = kitti00[:12]
    frontend = FRONT_ENDS[name](gt_scale=True)
    assert frontend.name == f"{name}[gt-scale]"
    result = frontend.run(frames)
    assert result.frontend == f"{name}[gt-scale]"
    assert {s.diagnostics["scale_source"] for s in result.steps} == {"ground_truth"}
    for s in result.steps[1:]:
        for m in s.measurements:
            gt_t = relative_pose(frames[m.i].T_world_cam, frames[m.j].T_world_cam)[:3, 3]
            assert np.linalg.norm(m.T_i_j[:3, 3]) == pytest.approx(np.linalg.norm(gt_t), rel=1e-9)
            assert m.scale_known
    # Without ground truth in the frames the option is refused with a clear message.
    bare = [dataclasses.replace(f, T_world_cam=None) for f in frames[:2]]
    with pytest.raises(InputError, match="ground-truth poses"):
        FRONT_ENDS[name](gt_scale=True).run(bare)


# --- determinism, configuration, registry -----------------------------------------------------------

@pytest.mark.parametrize("name", list(FRONT_ENDS))
def test_run_resets_state_and_is_deterministic(kitti00, name):
    frontend = FRONT_ENDS[name]()
    first = frontend.run(kitti00[:8])
    second = frontend.run(kitti00[:8])
    np.testing.assert_array_equal(first.poses, second.poses)
    assert not np.allclose(first.poses[-1], np.eye(4))


@pytest.mark.parametrize("cls, path", [(OrbConfig, "configs/run/orb.yaml"), (KltConfig, "configs/run/klt.yaml")])
def test_yaml_presets_mirror_the_dataclass_defaults(repo_root, cls, path):
    data = yaml.safe_load((repo_root / path).read_text())
    assert data["frontend"] == {"OrbConfig": "orb", "KltConfig": "klt"}[cls.__name__]
    assert data["options"] == dataclasses.asdict(cls())
    assert load_config(cls, repo_root / path) == cls()


def test_config_overrides_and_bad_options(tmp_path, repo_root):
    cfg = load_config(OrbConfig, {"n_features": 500}, ratio_test=0.7)
    assert (cfg.n_features, cfg.ratio_test, cfg.fast_threshold) == (500, 0.7, OrbConfig().fast_threshold)
    preset = tmp_path / "orb.yaml"
    preset.write_text("frontend: orb\noptions:\n  keyframe_flow_px: 12\n")
    assert OrbFrontEnd(config=preset).config.keyframe_flow_px == 12.0
    bad = {
        "unknown option": (dict(n_feature=5), "unknown option 'n_feature'"),
        "wrong type": (dict(n_features="many"), "wrong type"),
        "non-positive": (dict(ransac_threshold_px=0.0), "must be > 0"),
        "bad method": (dict(ransac_method="magic"), "unknown ransac_method"),
        "bad ratio": (dict(ratio_test=1.5), "ratio_test"),
    }
    for what, (options, message) in bad.items():
        with pytest.raises(InputError, match=message) as err:
            OrbFrontEnd(**options)
        assert "\n" not in str(err.value), what
    with pytest.raises(InputError, match="redetect_below"):
        KltFrontEnd(redetect_below=5000)
    with pytest.raises(InputError, match="not found"):
        OrbFrontEnd(config=tmp_path / "missing.yaml")
    with pytest.raises(InputError, match="preset for front end 'klt'"):
        OrbFrontEnd(config=repo_root / "configs/run/klt.yaml")
    junk = tmp_path / "junk.yaml"
    junk.write_text("n_features: 10\n")
    with pytest.raises(InputError, match="unknown top-level keys"):
        OrbFrontEnd(config=junk)


def test_registry_builds_both_front_ends():
    for name, cls in FRONT_ENDS.items():
        assert frontend_class(name) is cls and issubclass(cls, FrontEnd)
        frontend = build_frontend(name, min_features=50, config=None)
        assert isinstance(frontend, cls) and frontend.name == name and frontend.config.min_features == 50


def test_linear_cheirality_chooses_recover_pose_s_decomposition():
    """estimate_relative_pose(cheirality="linear") picks the decomposition cv2.recoverPose picks."""
    import cv2

    from baselines.two_view import _cheirality_linear, _normalise

    rng = np.random.default_rng(3)
    K = np.array([[718.9, 0, 607.2], [0, 718.9, 185.2], [0, 0, 1]])
    for _ in range(20):
        X = np.column_stack([rng.uniform(-20, 20, 400), rng.uniform(-3, 2, 400), rng.uniform(4, 40, 400)])
        R = cv2.Rodrigues(rng.normal(0, 0.03, 3))[0]
        t = rng.normal(0, 1, 3) * [0.2, 0.05, 1.0]
        t /= np.linalg.norm(t)
        Xj = X @ R.T + t
        pi, pj = X[:, :2] / X[:, 2:] @ K[:2, :2].T + K[:2, 2], Xj[:, :2] / Xj[:, 2:] @ K[:2, :2].T + K[:2, 2]
        pi, pj = pi + rng.normal(0, 0.3, pi.shape), pj + rng.normal(0, 0.3, pj.shape)
        xi, xj = _normalise(pi, K), _normalise(pj, K)
        E, _ = cv2.findEssentialMat(xi, xj, np.eye(3), method=cv2.RANSAC, prob=0.999, threshold=1e-3)
        n_cv, R_cv, t_cv, _ = cv2.recoverPose(E[:3], xi, xj, np.eye(3))
        n, R_lin, t_lin = _cheirality_linear(E[:3], xi, xj)
        np.testing.assert_array_equal(R_lin, R_cv)
        np.testing.assert_array_equal(t_lin, t_cv)
        assert abs(n - n_cv) <= 0.05 * n_cv  # points apart only at the 50-baseline limit


def test_klt_poses_a_creeping_frame_by_pnp_on_the_keyframe_structure(kitti00):
    """A frame that barely moves (frame 12 again, shifted 1.5 px: past the static test, too little parallax
    for the essential matrix) is posed by PnP on the keyframe's triangulated points (structure_pnp): not
    lost, counted as a fallback, near frame 12's own pose; without it the frame is lost."""
    import cv2

    frames = list(kitti00[:13])
    shifted = cv2.warpAffine(frames[12].image, np.float32([[1, 0, 1.5], [0, 1, 0]]),
                             frames[12].image.shape[1::-1], borderMode=cv2.BORDER_REPLICATE)
    frames.append(dataclasses.replace(frames[12], index=13, timestamp=1.3, image=shifted))
    runs = {on: KltFrontEnd(structure_pnp=on).run(frames) for on in (True, False)}
    creep = runs[True].steps[13]
    assert not creep.tracking_lost and creep.diagnostics.get("pose_source") == "pnp"
    assert runs[True].notes["fallback_frames"] == 1 and runs[True].notes["fallbacks"] == {"pnp": 1}
    step = relative_pose(runs[True].poses[12], runs[True].poses[13])
    one_frame = np.linalg.norm(relative_pose(runs[True].poses[11], runs[True].poses[12])[:3, 3])
    assert np.linalg.norm(step[:3, 3]) < 0.2 * one_frame  # the image hardly moved: neither did the camera
    assert rotation_angle_deg(step[:3, :3]) < 0.5
    assert runs[False].steps[13].tracking_lost and runs[False].notes["fallback_frames"] == 0


def test_orb_level_to_image_matches_a_centre_aligned_resize(kitti00):
    """A keypoint found on pyramid level L of a frame is the same structure as a level-0 keypoint of the
    frame resized by 1.2^L (centre-aligned, as ORB builds its levels): mapped by pixel centres the two
    coincide (measured: mean residual ≤ 0.03 px); OpenCV's ``level pixel × scale`` is 0.08-0.27 px off."""
    import cv2
    from baselines.opencv_vo import orb_level_to_image

    gray = kitti00[5].gray
    h, w = gray.shape
    orb = cv2.ORB_create(nfeatures=8000, scaleFactor=1.2, nlevels=8, fastThreshold=10)
    kps = orb.detect(gray, None)
    raw = cv2.KeyPoint_convert(kps).astype(np.float64)
    octave = np.array([k.octave for k in kps])
    mapped = orb_level_to_image(raw, octave, (h, w), 1.2)
    for level in (1, 2, 3):
        w2, h2 = round(w / 1.2 ** level), round(h / 1.2 ** level)
        small = cv2.resize(gray, (w2, h2), interpolation=cv2.INTER_LINEAR_EXACT)
        kps2 = orb.detect(small, None)
        level0 = cv2.KeyPoint_convert([k for k in kps2 if k.octave == 0]).astype(np.float64)
        residual = {}
        for name, pts in (("raw", raw[octave == level]), ("mapped", mapped[octave == level])):
            in_small = np.c_[(pts[:, 0] + 0.5) * w2 / w - 0.5, (pts[:, 1] + 0.5) * h2 / h - 0.5]
            nearest = [np.abs(level0 - p).sum(1).argmin() for p in in_small]
            d = level0[nearest] - in_small
            d = d[np.abs(d).sum(1) < 1.5]
            assert len(d) > 300
            residual[name] = np.abs(d.mean(0)).max()
        assert residual["mapped"] < 0.05 < residual["raw"], (level, residual)


def test_klt_corners_found_in_a_second_thread_are_the_sequential_run(kitti00, with_black_and_repeated_frame):
    """``overlap_corners``: the same tracks, corners and poses as detecting them in the step, through lost
    frames (black, repeated) and a blackout that re-anchors; no detection outlives its step."""
    black = [dataclasses.replace(kitti00[5], image=np.zeros_like(kitti00[5].image))] * 8
    blackout = [dataclasses.replace(f, index=k) for k, f in enumerate(kitti00[:6] + black + kitti00[6:14])]
    for frames in (with_black_and_repeated_frame, blackout):
        runs = {}
        for overlap in (False, True):
            front = KltFrontEnd(overlap_corners=overlap, max_lost_frames=3)
            runs[overlap] = front.run(frames)
            assert front._corner_job is None
        np.testing.assert_array_equal(runs[False].poses, runs[True].poses)
        assert runs[False].tracking_lost_frames == runs[True].tracking_lost_frames != []
        for a, b in zip(runs[False].steps, runs[True].steps):
            assert a.diagnostics["n_features"] == b.diagnostics["n_features"]
            if a.observations is not None:
                np.testing.assert_array_equal(a.observations.track_ids, b.observations.track_ids)
                np.testing.assert_array_equal(a.observations.pixels_uv, b.observations.pixels_uv)


def test_backward_check_on_the_finest_level_first_rechecks_what_it_does_not_bring_back():
    """``back_levels`` 0 (klt's and hybrid's ``lk_back_levels``): the backward pass runs on the finest level
    first. A consistent track seeded 10 px off (mostly beyond a 15 px window's reach without the pyramid)
    fails there and passes when checked again on the whole pyramid; tracks that end 4 px from the truth fail
    both, as they fail the one full pass."""
    rng = np.random.default_rng(0)
    ref = cv2.normalize(cv2.GaussianBlur((rng.random((240, 320)) * 255).astype(np.uint8), (0, 0), 2.0), None, 0, 255,
                        cv2.NORM_MINMAX)
    shift = np.array([3.0, 2.0])
    cur = cv2.warpAffine(ref, np.float32([[1, 0, shift[0]], [0, 1, shift[1]]]), (320, 240), flags=cv2.INTER_LINEAR)
    p = np.stack(np.meshgrid(np.linspace(60, 260, 6), np.linspace(60, 180, 4)), -1).reshape(-1, 2)
    q = p + shift
    q[::4] += [4.0, 0.0]  # wrong ends
    far_seed = p + [10.0, 0.0]
    lk = dict(winSize=(15, 15), maxLevel=2, criteria=(cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.01),
              flags=cv2.OPTFLOW_USE_INITIAL_FLOW)
    consistent = np.ones(len(p), bool)
    consistent[::4] = False
    for back_levels in (-1, 0):
        np.testing.assert_array_equal(tracks_return(cur, ref, q, far_seed, p, lk, back_levels, 1.0), consistent)
    finest_alone = tracks_return(cur, ref, q, far_seed, p, dict(lk, maxLevel=0), -1, 1.0)
    assert finest_alone[consistent].mean() < 0.5
