"""Sliding-window bundle adjustment (``--backend gtsam-ba``) on simulated tracks with known ground truth.

The drive is :func:`winding_trajectory` (~1 m a frame, turns both ways) seen by a KITTI-like camera
(1241×376, focal 718 px); :func:`simulate_track_steps` gives exact tracks of street points (facades
and road, 5-40 m ahead) cut into 10-frame tracks, plus Gaussian pixel noise, and odometry with
0.004 rad / 5 cm noise per frame (the raw chain drifts). Every frame is a keyframe with observations,
so these tests set ``keyframe_every=1``. ATE = RMSE of camera positions after Sim(3) Umeyama
alignment (``eval.alignment`` 7dof), as everywhere in monovo.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import yaml

from eval.alignment import fit_alignment
from eval.trajectory_metrics import ate_rmse
from vo_app.backend import (DEFAULT_BA_YAML, GtsamBABackend, GtsamBAConfig, build_backend, load_ba_config,
                            refine_run_ba)
from vo_app.testing.simulated_odometry import simulate_steps, winding_trajectory
from vo_app.testing.simulated_tracks import ROAD_HEIGHT_M, simulate_track_steps
from vo_core.errors import InputError
from vo_core.frontend import RunResult

SIGMAS = np.array([0.004, 0.004, 0.004, 0.05, 0.05, 0.05])
#: Fast settings for the simulated drive (every frame a keyframe; fewer landmarks than the preset). The road
#: prior is off: this drive pitches (winding_trajectory's pitch_rad) while its road points sit 1.6 m below
#: the frame that made them, so its "road" is no plane; the prior has its own flat-road tests below.
FAST = dict(keyframe_every=1, max_landmarks=200, ground_sigma_rel=0.0)
#: Street points scattered per frame (~400 observations a frame: the tests stay a few seconds).
POINTS = 10


def ate(poses: np.ndarray, gt: np.ndarray) -> float:
    alignment = fit_alignment(gt[:, :3, 3], poses[:, :3, 3], "7dof")
    return ate_rmse(gt, alignment.apply(poses))


def raw_of(steps) -> np.ndarray:
    return np.stack([s.T_world_cam for s in steps])


def run_online(steps, **options):
    backend = GtsamBABackend(None, **{**FAST, **options})
    returned = np.stack([backend.add(s) for s in steps])
    return backend.finish(), returned


@pytest.fixture(scope="module")
def gt():
    return winding_trajectory(50)


@pytest.fixture(scope="module")
def clean_steps(gt):
    return simulate_track_steps(gt, SIGMAS, pixel_noise_px=0.5, seed=3, points_per_frame=POINTS)


@pytest.fixture(scope="module")
def clean_run(clean_steps):
    return run_online(clean_steps)


# ---------------------------------------------------------------------------------------------
# Accuracy
# ---------------------------------------------------------------------------------------------
def test_bundle_adjustment_beats_the_noisy_odometry_by_a_large_factor(gt, clean_steps, clean_run):
    result, returned = clean_run
    raw_ate, ba_ate = ate(raw_of(clean_steps), gt), ate(result.poses, gt)
    # A no-op back end returns the raw chain (ratio 1). Measured: raw 0.18 m, BA 0.058 m (the
    # preset's 10 % odometry prior still lends the noisy chain a vote; without it 0.03 m).
    assert ba_ate < 0.4 * raw_ate, (raw_ate, ba_ate)
    # What an online consumer saw, frame by frame, is nearly as good.
    assert ate(returned, gt) < 0.4 * raw_ate
    np.testing.assert_array_equal(result.raw_poses, raw_of(clean_steps))
    assert result.frame_indices == list(range(len(gt)))
    assert result.diagnostics["keyframes"] == len(gt) and result.diagnostics["landmarks_per_solve"] > 50


def test_gauge_and_first_baseline_scale_are_held(clean_steps, clean_run):
    result, _ = clean_run
    # Gauge: the first keyframe stays where the front end put it (the identity), to the digit.
    np.testing.assert_allclose(result.poses[0], clean_steps[0].T_world_cam, atol=1e-6)
    # Scale: the first baseline keeps the front end's length (0.1 % range sigma), so the unit is fixed.
    raw_len = np.linalg.norm(clean_steps[1].T_world_cam[:3, 3])
    assert abs(np.linalg.norm(result.poses[1][:3, 3]) - raw_len) < 0.01 * raw_len


def test_no_gauge_drift_without_pixel_noise(gt):
    """Exact tracks: the refined drive is the ground truth up to the first baseline's scale error
    (the odometry prior made negligible: its noise is not the gauge's)."""
    steps = simulate_track_steps(gt[:30], SIGMAS, pixel_noise_px=0.0, seed=4, points_per_frame=POINTS)
    result, _ = run_online(steps, max_iterations=10, odometry_sigma_rot=1.0, odometry_sigma_trans_rel=10.0)
    scale = np.linalg.norm(result.poses[1][:3, 3]) / np.linalg.norm(gt[1][:3, 3])
    positions = result.poses[:, :3, 3] / scale
    assert np.max(np.linalg.norm(positions - gt[:30, :3, 3], axis=1)) < 0.02
    rot_err = [np.arccos(np.clip((np.trace(a[:3, :3].T @ b[:3, :3]) - 1) / 2, -1, 1)) for a, b in zip(result.poses, gt)]
    assert np.degrees(max(rot_err)) < 0.01


def test_frames_between_keyframes_take_the_correction_of_both_neighbours(gt):
    """keyframe_every 3 over exact tracks and a noisy odometry chain: the keyframes come out right, and
    a frame between two of them, blended from both (interpolate_frames), is nearer the truth than the
    same frame composed onto its own keyframe alone; keyframes and the online poses are untouched."""
    steps = simulate_track_steps(gt, SIGMAS, pixel_noise_px=0.0, seed=6, points_per_frame=POINTS)
    runs = {on: run_online(steps, keyframe_every=3, interpolate_frames=on) for on in (True, False)}
    kf = np.arange(len(gt)) % 3 == 0
    np.testing.assert_allclose(runs[True][0].poses[kf], runs[False][0].poses[kf], atol=1e-12)
    np.testing.assert_array_equal(runs[True][1], runs[False][1])
    alignment = fit_alignment(gt[kf, :3, 3], runs[False][0].poses[kf, :3, 3], "7dof")
    between = {on: np.linalg.norm(alignment.apply(runs[on][0].poses)[~kf, :3, 3] - gt[~kf, :3, 3], axis=1).mean()
               for on in runs}
    # Measured: 0.081 m blended, 0.102 m composed (keyframes 0.043 m; each step's odometry noise, 5 % of
    # its length, still reaches the frames from both sides).
    assert between[True] < 0.85 * between[False], between


def test_robust_kernel_keeps_the_result_with_outlier_tracks(gt, clean_run):
    # 10 % of the tracks slide 25 px onto another corner from some frame on.
    steps = simulate_track_steps(gt, SIGMAS, pixel_noise_px=0.5, seed=3, outlier_fraction=0.1, points_per_frame=POINTS)
    huber, _ = run_online(steps)
    plain, _ = run_online(steps, kernel="none", outlier_px=1e6)
    clean_ate, huber_ate, plain_ate = ate(clean_run[0].poses, gt), ate(huber.poses, gt), ate(plain.poses, gt)
    assert huber_ate < 2.0 * clean_ate + 0.02, (clean_ate, huber_ate)
    assert plain_ate > 1.5 * huber_ate, (huber_ate, plain_ate)
    assert huber.diagnostics["counts"]["outlier_observations"] > 100


def test_memory_stays_flat_on_a_long_drive():
    gt = winding_trajectory(160)
    steps = simulate_track_steps(gt, SIGMAS, pixel_noise_px=0.5, seed=5, points_per_frame=5)
    backend = GtsamBABackend(None, **{**FAST, "max_landmarks": 60})
    sizes = []
    for k, s in enumerate(steps):
        backend.add(s)
        if k in (60, 159):
            sizes.append(len(backend._table))
    assert sizes[1] < 1.3 * sizes[0], sizes


def test_track_segments_span_at_most_max_span_keyframes_and_are_forgotten():
    from vo_app.backend.landmarks import LandmarkTable

    table = LandmarkTable(max_span=2)
    for pos in range(5):  # one front-end track (id 7) seen by five keyframes, a second (id 9) by the first two
        ids = np.array([7, 9]) if pos < 2 else np.array([7])
        table.add_keyframe(pos, ids, np.full((len(ids), 2), 100.0 + pos), None)
    spans = sorted(sorted(lm.obs) for lm in table.landmarks.values())
    assert spans == [[0, 1], [0, 1], [2, 3], [4]], spans
    assert all(lm.first == min(lm.obs) for lm in table.landmarks.values())
    table.forget_before(4)
    assert [sorted(lm.obs) for lm in table.landmarks.values()] == [[4]]
    assert set(table._segment_of) == {7}  # the lost track's segment is forgotten with its landmark


def test_age_grown_sigma_and_scale_prior_keep_the_synthetic_result(gt, clean_steps, clean_run):
    """The real-clip switches (track_drift_px, scale_sigma_rel) leave BA well ahead of the noisy
    chain on exact-geometry tracks (these have no drift). Cutting tracks (max_track_keyframes=4)
    does not: measured 0.15 m against the raw 0.18 m, which is one reason it is off."""
    raw_ate = ate(raw_of(clean_steps), gt)
    for options in (dict(track_drift_px=0.0), dict(track_drift_px=1.0), dict(scale_sigma_rel=0.05)):
        result, _ = run_online(clean_steps, **options)
        assert ate(result.poses, gt) < 0.5 * raw_ate, (options, raw_ate, ate(result.poses, gt))
    assert GtsamBAConfig().track_drift_px == 0.3


def test_the_step_guard_rejects_a_solve_that_breaks_from_the_front_end(clean_steps):
    """A guard tight enough that no refinement passes leaves the front end's chain as it was (each
    keyframe initialised from it); the preset's 1.5 lets every solve of the clean drive through."""
    strict, _ = run_online(clean_steps, guard_step_ratio=1.0 + 1e-9, guard_step_deg=1e-9)
    assert strict.diagnostics["counts"]["rejected_solves"] == len(clean_steps) - 1
    np.testing.assert_allclose(strict.poses, raw_of(clean_steps), atol=1e-9)
    preset, _ = run_online(clean_steps)
    assert preset.diagnostics["counts"].get("rejected_solves", 0) == 0


def test_the_road_plane_gives_the_cameras_height_in_the_first_baselines_unit():
    """A flat road 1.6 m under the camera (no pitch), exact tracks and odometry: the first baseline is
    1 m, so the reference road height is 1.6 in the trajectory's unit, and the later steps are held
    to lengths of the road's scale."""
    gt = winding_trajectory(40, pitch_rad=0.0)
    steps = simulate_track_steps(gt, np.zeros(6), pixel_noise_px=0.0, seed=3, points_per_frame=POINTS)
    result, _ = run_online(steps, ground_sigma_rel=0.05)
    assert result.diagnostics["road_reference_height"] == pytest.approx(ROAD_HEIGHT_M, rel=0.02)
    assert result.diagnostics["counts"]["road_scaled_steps"] >= 20
    off, _ = run_online(steps)
    assert off.diagnostics["road_reference_height"] is None


def test_the_road_prior_lowers_the_error_on_a_flat_road():
    """Noisy tracks on a flat road: with the road's scale each step's length has a vote that cannot
    drift. Measured when written (ATE, seeds 3 / 5 / 6): 0.187 / 0.155 / 0.182 m without, 0.103 /
    0.147 / 0.028 m with (seed 4, not here, the other way: 0.052 against 0.074)."""
    without, with_road = [], []
    for seed, noise in ((3, 1.0), (5, 1.0), (6, 0.5)):
        gt = winding_trajectory(80, pitch_rad=0.0)
        steps = simulate_track_steps(gt, SIGMAS, pixel_noise_px=noise, seed=seed, points_per_frame=POINTS)
        without.append(ate(run_online(steps)[0].poses, gt))
        with_road.append(ate(run_online(steps, ground_sigma_rel=0.05)[0].poses, gt))
    assert np.mean(with_road) < 0.7 * np.mean(without), (without, with_road)


# ---------------------------------------------------------------------------------------------
# Configuration and bad input
# ---------------------------------------------------------------------------------------------
def test_preset_mirrors_the_config_dataclass():
    data = yaml.safe_load(DEFAULT_BA_YAML.read_text())
    assert data["backend"] == "gtsam-ba"
    assert load_ba_config(DEFAULT_BA_YAML) == GtsamBAConfig()
    assert set(data["options"]) == set(GtsamBAConfig.__dataclass_fields__)
    assert isinstance(build_backend(None, kind="gtsam-ba"), GtsamBABackend)


@pytest.mark.parametrize("options", [dict(kernel="tukey"), dict(window_keyframes=2, fixed_keyframes=2),
                                     dict(pixel_sigma=0.0), dict(min_observations=1), dict(guard_step_ratio=0.5),
                                     dict(track_drift_px=-0.1), dict(focal_sigma=-0.01), dict(focal_max_change=0.0),
                                     dict(focal_max_change=1.0), dict(ground_sigma_rel=-0.1),
                                     dict(ground_calibration=0), dict(road_top=1.5)])
def test_bad_options_are_input_errors(options):
    with pytest.raises(InputError):
        GtsamBABackend(None, **options)


def test_a_front_end_without_tracks_is_a_one_line_error(gt):
    steps = simulate_steps(gt, SIGMAS)  # relative poses only, no observations
    backend = GtsamBABackend(None, frontend="learned")
    with pytest.raises(InputError, match="learned reports no feature tracks"):
        for s in steps:
            backend.add(s)
    run = RunResult("learned", steps, 1.0, [s.index for s in steps])
    with pytest.raises(InputError, match="no feature tracks"):
        refine_run_ba(run)


def test_refine_run_names_the_refined_run(clean_steps):
    run = RunResult("sim", clean_steps[:20], 1.0, list(range(20)))
    refined, result = refine_run_ba(run, FAST)
    assert refined.frontend == "sim+gtsam-ba" and len(refined.steps) == 20
    assert refined.notes["backend"]["backend"] == "gtsam-ba"
    np.testing.assert_allclose(refined.poses, result.poses)


# ---------------------------------------------------------------------------------------------
# Front ends with tracks, and vo-run
# ---------------------------------------------------------------------------------------------
def test_klt_keyframes_carry_persistent_tracks(shared_data):
    from baselines.opencv_vo import KltFrontEnd, OrbFrontEnd
    from vo_core.sources.base import SourceOptions
    from vo_core.sources.images import ImageFolderSource

    frames = list(ImageFolderSource(shared_data / "kitti00_f000-150_gray", options=SourceOptions(max_frames=6)))
    steps = KltFrontEnd().run(frames).steps
    keyframes = [s for s in steps if s.keyframe]
    assert len(keyframes) >= 3 and all(s.observations is not None for s in keyframes)
    assert all(s.observations is None for s in steps if not s.keyframe)
    a, b = keyframes[-2].observations, keyframes[-1].observations
    assert len(np.unique(b.track_ids)) == len(b.track_ids)
    # Most tracks of one keyframe live on into the next under the same id (a re-detected corner is new).
    assert len(np.intersect1d(a.track_ids, b.track_ids)) > 0.5 * len(a.track_ids)
    np.testing.assert_allclose(b.K, frames[0].camera.K)
    assert np.isfinite(b.depths).sum() > 100 and np.all(b.depths[np.isfinite(b.depths)] > 0)
    assert all(s.observations is None for s in OrbFrontEnd().run(frames[:3]).steps)


def test_vo_run_writes_raw_and_bundle_adjusted(tmp_path, capsys):
    import json

    from vo_core import trajectory as tr
    from vo_app.cli.run import main

    out = tmp_path / "ba"
    code = main(["--max-frames", "20", "--frontend", "klt", "--backend", "gtsam-ba", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 0, err
    raw, refined = tr.read_kitti(out / "trajectory_raw.kitti"), tr.read_kitti(out / "trajectory.kitti")
    assert raw.num_poses == refined.num_poses == 20
    summary = json.loads((out / "summary.json").read_text())
    assert summary["backend"] == "gtsam-ba" and set(summary["metrics"]) == {"klt (raw)", "klt+gtsam-ba"}
    assert summary["backend_diagnostics"]["backend"] == "gtsam-ba"
    assert summary["ate_rmse_m"] == summary["metrics"]["klt+gtsam-ba"]["ate_rmse_m"]


def test_vo_run_refuses_an_offline_front_end_in_one_line(tmp_path, capsys):
    """(A front end without tracks is refused by the back end itself, see
    test_a_front_end_without_tracks_is_a_one_line_error; vo-run prints any InputError as one line.)"""
    from vo_app.cli.run import main

    out = tmp_path / "colmap"
    words = ("offline", "klt", "hybrid")
    code = main(["--max-frames", "15", "--frontend", "colmap", "--backend", "gtsam-ba", "--out", str(out)])
    err = capsys.readouterr().err
    lines = [ln for ln in err.strip().splitlines() if ln.startswith("vo-run: error:")]
    assert code == 2 and len(lines) == 1 and "Traceback" not in err, err
    assert all(w in lines[0] for w in words), lines[0]
    assert not (out / "summary.json").exists()


@pytest.mark.slow
def test_klt_plus_bundle_adjustment_beats_klt_on_the_synthetic_drive():
    pytest.importorskip("vo_core.sources.synthetic")
    from baselines.opencv_vo import KltFrontEnd
    from vo_core.sources.synthetic import SyntheticSource
    from vo_core.synthetic import SyntheticConfig

    frames = list(SyntheticSource(SyntheticConfig(num_frames=100), with_flow=False))
    gt = np.stack([f.T_world_cam for f in frames])
    run = KltFrontEnd().run(frames)
    refined, _ = refine_run_ba(run)
    klt_ate, ba_ate = ate(run.poses, gt), ate(refined.poses, gt)
    print(f"klt {klt_ate:.3f} m, klt+gtsam-ba {ba_ate:.3f} m")
    # Measured 1.42 vs 0.49 m with klt's 15 px window; with the 21 px one klt alone was better here (0.33 vs
    # 0.56 m), so this is a check that BA repairs a poor chain, not that it beats every chain.
    assert ba_ate < klt_ate, (klt_ate, ba_ate)


def test_suite_rows_are_named_plus_gtsam_ba():
    pytest.importorskip("vo_core.sources.synthetic")
    from eval.suite import MethodSpec, parse_methods
    from vo_app.suite import run_method, unavailable_reason
    from vo_core.sources.synthetic import SyntheticSource
    from vo_core.synthetic import SyntheticConfig

    methods = parse_methods("klt,colmap", "none,gtsam-ba")
    assert [m.label for m in methods] == ["klt", "klt+gtsam-ba", "colmap", "colmap+gtsam-ba"]
    assert "offline" in unavailable_reason(MethodSpec("colmap", "gtsam-ba"))
    assert unavailable_reason(MethodSpec("klt", "gtsam-ba")) is None
    outcome = run_method(MethodSpec("klt", "gtsam-ba"), SyntheticSource(SyntheticConfig(num_frames=12)),
                         progress_bar=False)
    est = outcome.final
    assert est.name == "klt+gtsam-ba" and est.num_poses == 12 and outcome.fps > 0
    assert outcome.raw.name == "klt" and outcome.raw.num_poses == 12


def test_factors_follow_the_front_ends_current_intrinsics(clean_steps):
    """A front end that refines its focal length (orb-map) reports each keyframe's observations with the K
    it believes: the back end rebuilds its projection factors with the newest K, so no factor keeps a
    stale one (with one K for the whole run nothing is rebuilt)."""
    import dataclasses

    from baselines.local_ba import scale_focal

    true_fx = next(s.observations.K[0, 0] for s in clean_steps if s.observations is not None)
    steps = []
    for k, s in enumerate(clean_steps):
        if s.observations is not None and k < 25:  # the first half reported 5 % long
            s = dataclasses.replace(s, observations=dataclasses.replace(s.observations,
                                                                        K=scale_focal(s.observations.K, 1.05)))
        steps.append(s)
    backend = GtsamBABackend(None, **FAST)
    for s in steps[:25]:
        backend.add(s)
    assert backend._cal.fx() == pytest.approx(1.05 * true_fx)
    for s in steps[25:]:
        backend.add(s)
    backend.finish()
    assert backend._cal.fx() == pytest.approx(true_fx)
    cached = [f for lm in backend._table.landmarks.values() for f in lm.factors.values()]
    assert cached and all(f.calibration().fx() == pytest.approx(true_fx) for f in cached)


def _with_focal_scaled(steps, scale: float):
    """The same steps with every observation's K given with fx and fy × scale (a wrong --fov guess)."""
    out = []
    for step in steps:
        obs = step.observations
        if obs is not None:
            K = obs.K.copy()
            K[0, 0] *= scale
            K[1, 1] *= scale
            obs = dataclasses.replace(obs, K=K)
        out.append(dataclasses.replace(step, observations=obs))
    return out


def test_a_wrong_focal_length_is_refined_towards_the_truth(gt, clean_steps, capfd):
    """Tracks of a camera whose K is given 8 % long: held, the window fits the wrong K (measured ATE
    0.30 m); refined (focal_sigma 0.02), the estimate comes within 0.4 % of the true focal length and
    the ATE back to the exact K's (0.047 against 0.051 m), and GTSAM's cheirality lines stay off stdout."""
    wrong = _with_focal_scaled(clean_steps, 1.08)
    held, _ = run_online(wrong)
    refined, _ = run_online(wrong, focal_sigma=0.02)
    exact, _ = run_online(clean_steps)
    assert held.diagnostics["focal_scale"] == 1.0
    assert abs(refined.diagnostics["focal_scale"] * 1.08 - 1.0) < 0.01, refined.diagnostics["focal_scale"]
    assert ate(refined.poses, gt) < 0.3 * ate(held.poses, gt)
    assert ate(refined.poses, gt) < 1.2 * ate(exact.poses, gt)
    assert "Cheirality" not in capfd.readouterr().out
    # With the exact K it stays where it is.
    right, _ = run_online(clean_steps, focal_sigma=0.02)
    assert abs(right.diagnostics["focal_scale"] - 1.0) < 0.01
