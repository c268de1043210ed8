"""GTSAM pose-graph back end on simulated odometry with known ground truth.

The drive is :func:`winding_trajectory` (150 frames, ~1 m a frame, turns both ways); measurements
are consecutive plus skips t→t+2, t→t+3 with Gaussian noise. ATE = RMSE of camera positions after
evo's SE(3) (or, for scale-drifted input, Sim(3)) Umeyama alignment onto ground truth.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml

from vo_app.backend import (DEFAULT_BACKEND_YAML, GtsamBackend, GtsamBackendConfig, build_backend,
                            load_backend_config, optimize_batch, refine_run)
from vo_app.backend.gtsam_graph import EdgeIntake, to_sim3, value_to_pose
from vo_app.testing.simulated_odometry import Outlier, simulate_steps, winding_trajectory
from vo_core.errors import InputError
from vo_core.frontend import RelativePoseMeasurement, RunResult, StepResult
from vo_core.pose import invert, make_pose, so3_exp
from vo_core.trajectory import from_poses

SIGMAS = np.array([0.004, 0.004, 0.004, 0.05, 0.05, 0.05])


def ate(poses: np.ndarray, gt: np.ndarray, sim3: bool = False) -> float:
    est, ref = from_poses(poses), from_poses(gt)
    est.align(ref, correct_scale=sim3)
    return float(np.sqrt(np.mean(np.sum((est.positions_xyz - ref.positions_xyz) ** 2, axis=1))))


def run_online(steps, **options):
    backend = GtsamBackend(**options)
    returned = [backend.add(s) for s in steps]
    result = backend.finish()
    return result, np.stack(returned)


@pytest.fixture(scope="module")
def gt():
    return winding_trajectory(150)


@pytest.fixture(scope="module")
def outlier_steps(gt):
    # One false skip edge, 30 m off and reported 10× more confident than the true ones (a wrong
    # match on a repeated facade has many inliers): the case where Huber does not reject.
    bad = Outlier(80, 83, make_pose(np.eye(3), [30.0, 0.0, 0.0]), SIGMAS / 10)
    return simulate_steps(gt, SIGMAS, skips=(1, 2, 3), seed=1, outliers=[bad])


def raw_of(steps):
    return np.stack([s.T_world_cam for s in steps])


# ---------------------------------------------------------------------------------------------
# Accuracy
# ---------------------------------------------------------------------------------------------
def test_refined_beats_raw_and_cauchy_rejects_the_outlier(gt, outlier_steps):
    raw_ate = ate(raw_of(outlier_steps), gt)
    cauchy, returned = run_online(outlier_steps, kernel="cauchy")
    huber, _ = run_online(outlier_steps, kernel="huber")
    plain, _ = run_online(outlier_steps, kernel="none")
    a_cauchy, a_huber, a_plain = ate(cauchy.poses, gt), ate(huber.poses, gt), ate(plain.poses, gt)
    # Measured: raw 0.77 m, Cauchy 0.15 m, Huber 0.51 m, no kernel 4.6 m.
    assert a_cauchy < 0.4 * raw_ate
    assert a_huber > 2.5 * a_cauchy
    assert a_plain > 3.0 * raw_ate
    # The online per-frame answer is the filtered one; it is as good as the smoothed one here.
    assert ate(returned, gt) < 0.4 * raw_ate
    rejected = [(e["i"], e["j"]) for e in cauchy.diagnostics["downweighted_edges"]]
    assert rejected == [(80, 83)] and cauchy.diagnostics["downweighted_edges_total"] == 1
    np.testing.assert_array_equal(cauchy.raw_poses, raw_of(outlier_steps))
    assert cauchy.frame_indices == list(range(len(gt)))
    np.testing.assert_allclose(cauchy.poses[0], np.eye(4), atol=1e-6)


def test_without_skips_the_graph_is_the_raw_chain(gt, outlier_steps):
    chain, _ = run_online(outlier_steps, use_skip_measurements=False)
    assert chain.diagnostics["dropped_measurements"] == {"skip measurement (use_skip_measurements is off)":
                                                         2 * len(gt) - 5}
    np.testing.assert_allclose(chain.poses[:, :3, 3], raw_of(outlier_steps)[:, :3, 3], atol=1e-6)


def test_online_isam2_matches_batch_levenberg_marquardt(gt, outlier_steps):
    batch = optimize_batch(outlier_steps, load_backend_config())
    online, _ = run_online(outlier_steps)
    full, _ = run_online(outlier_steps, window=len(gt) + 1)
    # Over 150 m, the online answer stays within 3 cm of the batch solve (measured 1.8 cm).
    for result in (online, full):
        assert np.abs(result.poses[:, :3, 3] - batch.poses[:, :3, 3]).max() < 0.03
    assert abs(ate(online.poses, gt) - ate(batch.poses, gt)) < 0.01
    assert batch.diagnostics["iterations"] > 1
    # What is left is the noise: about (edges − nodes)·6/2 = 885 for a chi-square fit (measured 769).
    assert batch.diagnostics["error_final"] < 0.6 * batch.diagnostics["error_initial"]
    assert batch.diagnostics["error_final"] < 1.2 * (444 - 149) * 6 / 2


def test_window_marginalises_old_frames_and_keeps_their_measurements(gt):
    # A correct measurement from frame 0 to the last frame (a loop-closure-like edge) reaches far
    # outside the window: it becomes a prior at (frozen pose 0) ∘ T_0_N and pulls the end back.
    steps = simulate_steps(gt, SIGMAS, skips=(1,), seed=3)
    n = len(gt) - 1
    loop = RelativePoseMeasurement(0, n, invert(gt[0]) @ gt[n], np.array([1e-3] * 3 + [1e-2] * 3))
    with_loop = steps[:-1] + [StepResult(n, float(n), steps[-1].T_world_cam, steps[-1].measurements + [loop])]
    plain, _ = run_online(steps, window=10)
    closed, _ = run_online(with_loop, window=10)
    assert closed.diagnostics["factors"]["prior from a frame outside the window"] == 1
    end_plain = np.linalg.norm(plain.poses[n, :3, 3] - gt[n, :3, 3])
    end_closed = np.linalg.norm(closed.poses[n, :3, 3] - gt[n, :3, 3])
    assert end_plain > 1.0  # measured 3.4 m of drift
    assert end_closed < 0.05


def test_sim3_graph_corrects_monocular_scale_drift(gt):
    # Translations measured from frame i are in units of exp(-0.003 i) m (scale shrinks to 0.64
    # over the drive); skips disagree with the chain exactly where the scale changed.
    sig = np.array([0.002] * 3 + [0.02] * 3)
    steps = simulate_steps(gt, sig, skips=(1, 2, 3), seed=2, scale_drift_per_frame=0.003)
    se3, _ = run_online(steps, sim3=False)
    sim3, _ = run_online(steps, sim3=True)
    a_raw, a_se3, a_sim3 = ate(raw_of(steps), gt, True), ate(se3.poses, gt, True), ate(sim3.poses, gt, True)
    # Measured: raw 2.35 m, SE(3) graph 2.35 m, Sim(3) graph 0.69 m.
    assert a_se3 > 0.9 * a_raw
    assert a_sim3 < 0.4 * a_raw
    lo, hi = sim3.diagnostics["scale_range"]
    assert lo == pytest.approx(1.0, abs=0.02) and hi > 1.25  # true last scale: exp(0.447) = 1.56
    true_scale = np.exp(0.003 * np.arange(len(gt)))  # metres per front-end unit
    assert np.corrcoef(sim3.scales, true_scale)[0, 1] > 0.9


def test_sim3_value_is_rotation_position_and_scale():
    T = make_pose(so3_exp([0.1, -0.4, 0.2]), [3.0, -1.0, 7.0])
    S = to_sim3(T, 2.5)
    np.testing.assert_allclose(value_to_pose(S), T, atol=1e-12)
    assert S.scale() == pytest.approx(2.5)
    X_cam = np.array([0.5, 0.2, 4.0])  # X_world = s·R·X_cam + p
    np.testing.assert_allclose(S.transformFrom(X_cam), 2.5 * T[:3, :3] @ X_cam + T[:3, 3], atol=1e-12)


# ---------------------------------------------------------------------------------------------
# Disconnected frames and bad input
# ---------------------------------------------------------------------------------------------
def _with_lost_frame(steps, lost: int):
    """Frame ``lost`` measured nothing and nothing later measures it (tracking lost)."""
    out = []
    for s in steps:
        kept = [m for m in s.measurements if lost not in (m.i, m.j)]
        T = s.T_world_cam if s.index != lost else steps[lost - 1].T_world_cam
        out.append(StepResult(s.index, s.timestamp, T, kept, tracking_lost=s.index == lost))
    return out


def test_disconnected_frame_is_bridged_and_reported_online(gt, capsys):
    steps = _with_lost_frame(simulate_steps(gt, SIGMAS, seed=4), 50)
    result, _ = run_online(steps)
    diag = result.diagnostics
    assert diag["disconnected_frames"] == [50]
    assert diag["factors"]["bridge"] == 1
    assert len(diag["warnings"]) == 1 and "\n" not in diag["warnings"][0]
    assert "(50)" in diag["warnings"][0] and "not reached by any relative-pose measurement" in diag["warnings"][0]
    assert "not reached by any relative-pose measurement" in capsys.readouterr().err
    np.testing.assert_array_equal(result.raw_poses, raw_of(steps))  # raw trajectory untouched
    assert np.all(np.isfinite(result.poses))
    # Frames after the gap are still placed by the skip edges 49→51, 48→51.
    assert ate(result.poses, gt) < ate(raw_of(steps), gt)


def test_disconnected_frame_batch_raises_or_bridges(gt):
    steps = _with_lost_frame(simulate_steps(gt, SIGMAS, seed=4), 50)
    with pytest.raises(InputError, match=r"1 frame\(s\) not reached .*\(50\).*cannot be solved") as err:
        optimize_batch(steps, load_backend_config())
    assert "\n" not in str(err.value)
    bridged = optimize_batch(steps, load_backend_config(), on_disconnected="bridge")
    assert bridged.diagnostics["disconnected_frames"] == [50]
    assert bridged.poses.shape == (len(gt), 4, 4)


def test_edge_intake_validates_and_orients_measurements():
    intake = EdgeIntake(load_backend_config(sigma_floor_trans=0.02))
    T01 = make_pose(so3_exp([0, 0.1, 0]), [0.1, 0, 1.0])
    assert intake.add_step(StepResult(0, 0.0, np.eye(4))) == []
    tiny = np.array([1e-9] * 6)
    edges = intake.add_step(StepResult(1, 1.0, T01, [
        RelativePoseMeasurement(1, 0, invert(T01), tiny),         # reversed: becomes 0→1
        RelativePoseMeasurement(0, 1, np.full((4, 4), np.nan)),   # non-finite
        RelativePoseMeasurement(1, 7, T01),                       # unknown frame
        RelativePoseMeasurement(1, 1, np.eye(4)),                 # self-loop
    ]))
    assert len(edges) == 1 and (edges[0].i, edges[0].j, edges[0].kind) == (0, 1, "odometry")
    np.testing.assert_allclose(edges[0].T_i_j, T01, atol=1e-12)
    np.testing.assert_allclose(edges[0].sigmas, [1e-3] * 3 + [0.02] * 3)  # floored
    assert sum(intake.dropped.values()) == 3
    with pytest.raises(InputError, match="given to the back end twice"):
        intake.add_step(StepResult(1, 1.0, T01))
    with pytest.raises(InputError, match="not a finite 4×4"):
        intake.add_step(StepResult(2, 2.0, np.full((4, 4), np.inf)))


def test_refine_run_names_the_method_and_keeps_the_raw_run(gt, outlier_steps):
    run = RunResult("sim", outlier_steps, 1.0, list(range(len(gt))))
    refined, result = refine_run(run)
    assert refined.frontend == "sim+gtsam"
    assert refined.seconds > run.seconds and refined.notes["backend"]["frames"] == len(gt)
    json.dumps(result.diagnostics)  # goes into summary.json as it is
    np.testing.assert_allclose(refined.poses, result.poses)
    assert ate(refined.poses, gt) < ate(run.poses, gt)
    np.testing.assert_array_equal(run.poses, raw_of(outlier_steps))  # the input run is not modified
    offline = RunResult("colmap", [StepResult(0, 0.0, np.eye(4))], 1.0, [0, 1])
    with pytest.raises(InputError, match="no relative-pose measurements"):
        refine_run(offline)


# ---------------------------------------------------------------------------------------------
# Configuration
# ---------------------------------------------------------------------------------------------
def test_yaml_preset_mirrors_the_dataclass_defaults():
    data = yaml.safe_load(DEFAULT_BACKEND_YAML.read_text())
    assert data["backend"] == "gtsam"
    assert load_backend_config(DEFAULT_BACKEND_YAML) == GtsamBackendConfig()
    assert set(data["options"]) == set(GtsamBackendConfig.__dataclass_fields__)
    assert build_backend().config == GtsamBackendConfig()


@pytest.mark.parametrize("options, match", [
    ({"kernel": "tukey"}, "unknown robust kernel 'tukey'"),
    ({"windw": 10}, "unknown option 'windw' for GtsamBackendConfig"),
    ({"window": "20"}, "wrong type"),
    ({"window": 1}, "window must be >= 2"),
    ({"kernel_param": 0.0}, "kernel_param must be > 0"),
])
def test_bad_options_raise_one_line_input_errors(options, match):
    with pytest.raises(InputError, match=match) as err:
        load_backend_config(options)
    assert "\n" not in str(err.value)


def test_bad_preset_files(tmp_path):
    with pytest.raises(InputError, match="not found"):
        load_backend_config(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("window: 10\n")
    with pytest.raises(InputError, match=r"unknown top-level keys \['window'\]"):
        load_backend_config(bad)
    partial = tmp_path / "partial.yaml"
    partial.write_text("backend: gtsam\noptions:\n  kernel: huber\n")
    assert load_backend_config(partial) == GtsamBackendConfig(kernel="huber")


def test_long_sim3_run_reanchors_instead_of_failing():
    # ~780 frames into a Sim(3) run, the marginals' accumulated uncertainty (position and a scale
    # random walk) made ISAM2 raise "Indeterminate linear system"; the smoother now re-anchors.
    gt = winding_trajectory(1000)
    steps = simulate_steps(gt, SIGMAS, skips=(1, 2, 3), seed=0)
    result, _ = run_online(steps, sim3=True)
    assert result.diagnostics["smoother_restarts"] >= 1
    assert np.all(np.isfinite(result.poses))
    # Measured: raw 9.7 m, refined 6.8 m over 1 km.
    assert ate(result.poses, gt, sim3=True) < 0.85 * ate(raw_of(steps), gt, sim3=True)



def test_pipeline_computes_skip_measurements_only_for_a_back_end_that_reads_them():
    """vo-run without a back end skips the keyframe-to-keyframe measurements (a second matching
    per keyframe) and must pose every frame exactly as with them; the pose graph still gets them."""
    from baselines.opencv_vo import KltFrontEnd
    from vo_app.pipeline import build_backend, run
    from vo_core.sources.synthetic import SyntheticSource
    from vo_core.synthetic import SyntheticConfig

    def extra_measurements(outcome):  # beyond each frame's own measurement from its keyframe
        return sum(max(len(s.measurements) - 1, 0) for s in outcome.result.steps)

    source = SyntheticSource(SyntheticConfig(seed=5, num_frames=30))
    frontend = KltFrontEnd()
    alone = run(source, frontend)
    with_graph = run(source, frontend, build_backend("gtsam", frontend))
    assert extra_measurements(alone) == 0
    assert extra_measurements(with_graph) > 0
    np.testing.assert_array_equal(np.array(alone.result.poses), np.array(with_graph.result.poses))


def test_back_ends_say_whether_they_read_skip_measurements():
    from vo_app.backend.bundle_adjustment import GtsamBABackend

    assert GtsamBackend().reads_extra_measurements
    assert not GtsamBackend(use_skip_measurements=False).reads_extra_measurements
    assert not GtsamBABackend().reads_extra_measurements


def test_pipeline_drops_keyframe_tracks_once_the_back_end_took_them():
    """A long vo-run does not keep every keyframe's tracks (they and the heap they pin grow its memory): the
    steps come back without them, and the bundle adjustment, which copied what it reads, refines the same
    poses either way; a caller that will replay the run keeps them."""
    from baselines.opencv_vo import KltFrontEnd
    from vo_app.pipeline import build_backend, run
    from vo_core.sources.synthetic import SyntheticSource
    from vo_core.synthetic import SyntheticConfig

    source = SyntheticSource(SyntheticConfig(seed=5, num_frames=30))
    frontend = KltFrontEnd()
    dropped = run(source, frontend, build_backend("gtsam-ba", frontend))
    kept = run(source, frontend, build_backend("gtsam-ba", frontend), keep_observations=True)
    assert all(s.observations is None for s in dropped.result.steps)
    assert sum(s.observations is not None for s in kept.result.steps) >= 3
    np.testing.assert_array_equal(np.array(dropped.refined.poses_se3), np.array(kept.refined.poses_se3))
    assert all(s.observations is None for s in run(source, frontend).result.steps)
