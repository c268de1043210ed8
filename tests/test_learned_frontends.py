"""The learned and hybrid front ends: oracle runs against ground truth, random-init networks, bad input.

Oracle runs inject the synthetic world's exact depth, pose and flow in place of the networks
(:class:`vo_app.frontends.oracle.OracleProvider`), so what is tested is the front ends' own geometry:
the pose composition, the E/recoverPose path with the depth scale, the scale chain, the fallbacks.
"""

from dataclasses import asdict

import numpy as np
import pytest
import torch
import yaml

import jointgeo
from jointgeo.checkpoint import save_checkpoint
from vo_app import registry
from vo_app.errors import InputError
from vo_app.frame import Frame
from vo_app.frontends import network_runner
from vo_app.frontends.hybrid import FALLBACK_REASONS, HybridConfig, HybridFrontEnd
from vo_app.frontends.learned import LearnedConfig, LearnedFrontEnd
from vo_app.frontends.network_runner import NetworkRunner, resolve_device
from vo_app.frontends.oracle import OracleProvider
from vo_app.pose import invert, relative_pose, rotation_angle_deg
from vo_app.sources.base import SourceOptions
from vo_app.sources.synthetic import SyntheticSource
from vo_app.synthetic import SyntheticConfig
from vo_accuracy import ate_sim3_m, path_length_m

N_FRAMES = 50


pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def drive():
    """A 50-frame synthetic drive (with its two moving cars) and its ground truth."""
    source = SyntheticSource(SyntheticConfig(num_frames=N_FRAMES))
    frames = list(source)
    gt = source.ground_truth()
    return frames, gt, path_length_m(gt)


def assert_rigid_poses(result, n):
    assert result.posed_indices == list(range(n))
    P = result.poses
    assert P.shape == (n, 4, 4) and np.all(np.isfinite(P))
    assert np.allclose(P[:, :3, :3] @ np.swapaxes(P[:, :3, :3], 1, 2), np.eye(3), atol=1e-6)
    assert np.allclose(P[:, 3], [0, 0, 0, 1]) and np.allclose(P[0], np.eye(4))


# --- learned ----------------------------------------------------------------------------------------

@pytest.mark.parametrize("mode", ["triplet", "pairwise"])
def test_learned_oracle_reproduces_the_drive_in_metric_scale(drive, mode):
    frames, gt, length = drive
    result = LearnedFrontEnd(provider=OracleProvider(), mode=mode).run(frames)
    assert_rigid_poses(result, N_FRAMES)
    # GT depth has metric scale and k starts at 1, so no alignment is needed at all.
    pos_err = np.linalg.norm(result.poses[:, :3, 3] - gt[:, :3, 3], axis=1)
    assert pos_err.max() < 0.002 * length
    assert ate_sim3_m(result.poses, gt) < 0.001 * length
    rot_err = [rotation_angle_deg(relative_pose(p, g)[:3, :3]) for p, g in zip(result.poses, gt)]
    assert max(rot_err) < 1e-6
    counts = result.notes["counts"]
    if mode == "triplet":
        assert counts == {"posenet:pairwise": 1, "posenet:triplet": N_FRAMES - 2}
    else:
        assert counts == {"posenet:pairwise": N_FRAMES - 1}


def test_learned_scale_chain_undoes_per_frame_network_scale(drive):
    """Each frame's depth and translations in their own scale (as a monocular network gives them):
    carrying the depth factor recovers the trajectory up to one global scale; trusting each frame's
    scale (anchor 1, no chain) does not."""
    frames, gt, length = drive
    oracle = OracleProvider(scale_jitter=0.1, seed=3)
    chained = LearnedFrontEnd(provider=oracle, scale_anchor=0.0).run(frames)
    trusting = LearnedFrontEnd(provider=oracle, scale_anchor=1.0).run(frames)
    ate_chained, ate_trusting = ate_sim3_m(chained.poses, gt), ate_sim3_m(trusting.poses, gt)
    assert ate_chained < 0.001 * length
    assert ate_trusting > 0.0015 * length and ate_trusting > 10 * ate_chained
    # The global scale is frame 0's network scale, not ground truth's.
    steps = np.linalg.norm(np.diff(chained.poses[:, :3, 3], axis=0), axis=1)
    gt_steps = np.linalg.norm(np.diff(gt[:, :3, 3], axis=0), axis=1)
    assert np.allclose(steps / gt_steps, oracle._factor(frames[0]), rtol=5e-3)
    assert abs(oracle._factor(frames[0]) - 1.0) > 0.01


def test_learned_measurements_are_ground_truth_relative_poses(drive):
    frames, gt, _ = drive
    skip = LearnedFrontEnd(provider=OracleProvider()).run(frames[:10])
    back = LearnedFrontEnd(provider=OracleProvider(), skip_measurements=False).run(frames[:10])
    for result, expect in ((skip, lambda t: {(t - 1, t), (t - 2, t)}), (back, lambda t: {(t - 1, t), (t - 1, t - 2)})):
        for step in result.steps[2:]:
            t = step.index
            assert {(m.i, m.j) for m in step.measurements} == expect(t)
            for m in step.measurements:
                assert not m.scale_known and m.sigmas.shape == (6,) and np.all(m.sigmas > 0)
                assert np.allclose(m.T_i_j, relative_pose(gt[m.i], gt[m.j]), atol=2e-3)
    first = skip.steps[1].measurements
    assert [(m.i, m.j) for m in first] == [(0, 1)]


def test_learned_depth_every_skips_depth_and_still_tracks(drive):
    frames, gt, length = drive
    calls = []

    class CountingOracle(OracleProvider):
        def depth(self, frame):
            calls.append(frame.index)
            return super().depth(frame)

    front = LearnedFrontEnd(provider=CountingOracle(), depth_every=3)
    result = front.run(frames[:20])
    assert calls == list(range(0, 20, 3))
    assert len(front._states) <= 3  # a long run keeps no more frames than a step looks back to
    chains = [s.diagnostics["scale_chain"] for s in result.steps[1:]]
    assert chains.count("depth") == len(calls) - 1 and chains.count("no_depth") == 19 - (len(calls) - 1)
    assert np.linalg.norm(result.poses[:, :3, 3] - gt[:20, :3, 3], axis=1).max() < 0.002 * length


# --- hybrid ----------------------------------------------------------------------------------------

class WrongPoseOracle(OracleProvider):
    """Ground-truth depth and flow but a PoseNet that always says 'no motion'."""

    def pose_pair(self, a, b):
        return np.eye(4)


def test_hybrid_oracle_reproduces_the_drive_from_flow_and_depth(drive):
    frames, gt, length = drive
    # PoseNet's answer is wrong on purpose: every pose must come from E/recoverPose + the depth scale.
    result = HybridFrontEnd(provider=WrongPoseOracle()).run(frames)
    assert_rigid_poses(result, N_FRAMES)
    assert result.notes["fallback_frames"] == 0
    assert all(s.diagnostics["pose_source"] == "essential" for s in result.steps[1:])
    assert ate_sim3_m(result.poses, gt) < 0.002 * length
    # Metric too: the scale comes from the (exact) depth of each step's first frame.
    assert np.linalg.norm(result.poses[:, :3, 3] - gt[:, :3, 3], axis=1).max() < 0.005 * length
    for step in result.steps[1:]:
        (m,) = step.measurements
        assert (m.i, m.j) == (step.index - 1, step.index)
        rel = relative_pose(gt[m.i], gt[m.j])
        assert rotation_angle_deg(invert(rel)[:3, :3] @ m.T_i_j[:3, :3]) < 0.05
        assert np.linalg.norm(m.T_i_j[:3, 3] - rel[:3, 3]) < 0.02 * np.linalg.norm(rel[:3, 3])
        assert step.diagnostics["inliers"] >= HybridConfig().min_inliers


def test_hybrid_tolerates_network_like_noise(drive):
    """Per-pixel flow noise (0.5 px in each direction) and 10 % depth noise: the FB check, RANSAC
    and the median depth ratio keep the trajectory within 0.5 % of the path (measured: 0.16 %)."""
    frames, gt, length = drive

    class NoisyOracle(OracleProvider):
        rng = np.random.default_rng(0)

        def flow_pair(self, a, b):
            return tuple(f + self.rng.normal(0.0, 0.5, f.shape).astype(np.float32) for f in super().flow_pair(a, b))

        def depth(self, frame):
            d = super().depth(frame)
            return (d * np.exp(self.rng.normal(0.0, 0.1, d.shape))).astype(np.float32)

    result = HybridFrontEnd(provider=NoisyOracle()).run(frames)
    assert result.notes["fallback_frames"] == 0
    assert ate_sim3_m(result.poses, gt) < 0.005 * length


def _stopped_drive(frames, stop_after=4, stop_frames=3, total=12):
    """Frames 0…stop_after of the drive, then the camera stands still for ``stop_frames`` frames
    (same image and pose, zero flow), then drives on; indices renumbered, flows re-linked."""
    seq = frames[: stop_after + 1] + [frames[stop_after]] * stop_frames + frames[stop_after + 1: total - stop_frames]
    zeros = np.zeros_like(frames[0].extras["flow_fwd"])
    out = []
    for k, f in enumerate(seq):
        extras = dict(f.extras)
        extras["flow_fwd"] = None if k + 1 == len(seq) else (zeros if seq[k + 1] is f else f.extras["flow_fwd"])
        extras["flow_bwd"] = None if k == 0 else (zeros if seq[k - 1] is f else f.extras["flow_bwd"])
        out.append(Frame(k, float(k), f.image, f.camera, f.T_world_cam, extras))
    return out


def test_hybrid_falls_back_to_posenet_when_the_camera_stops(drive):
    frames, _, _ = drive
    stopped = _stopped_drive(frames)
    result = HybridFrontEnd(provider=OracleProvider()).run(stopped)
    reasons = [s.diagnostics.get("fallback") for s in result.steps[1:]]
    assert reasons == [None] * 4 + ["small_parallax"] * 3 + [None] * 4
    assert result.notes["fallbacks"] == {**{r: 0 for r in FALLBACK_REASONS}, "small_parallax": 3}
    assert result.notes["fallback_frames"] == 3
    gt = np.stack([f.T_world_cam for f in stopped])
    assert np.linalg.norm(result.poses[:, :3, 3] - gt[:, :3, 3], axis=1).max() < 0.02


def test_hybrid_counts_few_correspondences_when_flow_is_inconsistent(drive):
    frames, _, _ = drive

    class ScrambledFlowOracle(OracleProvider):
        def flow_pair(self, a, b):
            f_ab, f_ba = super().flow_pair(a, b)
            return f_ab, f_ba + 5.0  # backward flow disagrees everywhere

    result = HybridFrontEnd(provider=ScrambledFlowOracle()).run(frames[:6])
    assert result.notes["fallbacks"]["few_correspondences"] == 5
    assert all(s.diagnostics["pose_source"] == "posenet" for s in result.steps[1:])


# --- random-init networks ----------------------------------------------------------------------------

@pytest.fixture(scope="module")
def random_runner():
    torch.manual_seed(0)
    nets = jointgeo.build_networks("lite")
    # Frames at 416×128 into networks at 208×64: the resize and K-rescaling path, at a quarter of the cost.
    return NetworkRunner(nets["depth"], nets["pose"], nets["flow"], input_size=(208, 64))


@pytest.mark.parametrize("cls", [LearnedFrontEnd, HybridFrontEnd])
def test_random_networks_run_end_to_end(drive, random_runner, cls):
    frames = drive[0][:6]
    result = cls(provider=random_runner).run(frames)
    assert_rigid_poses(result, 6)
    assert len(result.measurements) >= 5
    notes = result.notes
    assert notes["provider"]["input_size"] == [208, 64] and notes["provider"]["device"] == "cpu"
    if cls is HybridFrontEnd:
        assert set(notes["fallbacks"]) == set(FALLBACK_REASONS)
        n_geometry = sum(s.diagnostics["pose_source"] == "essential" for s in result.steps[1:])
        assert notes["fallback_frames"] + n_geometry == 5
    cam = random_runner.camera(frames[0])
    assert np.allclose(cam.K, frames[0].camera.rescaled(208, 64).K) and (cam.width, cam.height) == (208, 64)
    assert random_runner.depth(frames[0]).shape == (64, 208)
    # Scale is carried only by depths away from DepthNet's clamps (its sigmoid range), in its units.
    assert random_runner.depth_range() == (0.1, 100.0)
    f_ab, f_ba = random_runner.flow_pair(frames[0], frames[1])
    assert f_ab.shape == f_ba.shape == (64, 208, 2)


def test_random_networks_on_real_kitti_frames(shared_data, random_runner):
    from vo_app.sources.images import ImageFolderSource

    source = ImageFolderSource(shared_data / "kitti00_f000-150_gray", options=SourceOptions(max_frames=4))
    frames = list(source)
    assert frames[0].image.ndim == 2 and frames[0].camera.size == (1241, 376)  # gray, full size
    result = HybridFrontEnd(provider=random_runner).run(frames)
    assert_rigid_poses(result, 4)
    # KITTI's calibrated K, rescaled to 208×64 (anisotropically: 1241/376 ≠ 208/64).
    K = random_runner.camera(frames[0]).K
    assert K[0, 0] == pytest.approx(frames[0].camera.fx * 208 / 1241)
    assert K[1, 1] == pytest.approx(frames[0].camera.fy * 64 / 376)


def test_network_runner_computes_each_depth_once(drive, random_runner):
    frames = drive[0]
    random_runner.reset()
    d0 = random_runner.depth(frames[0])
    assert random_runner.depth(frames[0]) is d0
    ref = random_runner.depth_net(network_runner.image_to_tensor(frames[0].image, (208, 64), random_runner.device))
    assert np.allclose(d0, ref[0][0, 0].detach().numpy(), rtol=1e-4)


# --- configuration and bad input -------------------------------------------------------------------------

@pytest.mark.parametrize("name, cls", [("learned", LearnedConfig), ("hybrid", HybridConfig)])
def test_yaml_presets_mirror_the_dataclass_defaults(repo_root, name, cls):
    data = yaml.safe_load((repo_root / "configs" / "run" / f"{name}.yaml").read_text())
    assert data["frontend"] == name
    assert data["options"] == asdict(cls())


def test_presets_load_and_belong_to_their_front_end(repo_root):
    presets = repo_root / "configs" / "run"
    front = HybridFrontEnd(config=presets / "hybrid.yaml", provider=OracleProvider(), num_points=1000)
    assert front.config == HybridConfig(num_points=1000)
    with pytest.raises(InputError, match="preset for front end 'hybrid'"):
        LearnedFrontEnd(config=presets / "hybrid.yaml", provider=OracleProvider())


def test_bad_options_are_input_errors():
    with pytest.raises(InputError, match="mode"):
        LearnedFrontEnd(provider=OracleProvider(), mode="sideways")
    with pytest.raises(InputError, match="unknown option"):
        HybridFrontEnd(provider=OracleProvider(), num_pointz=10)
    with pytest.raises(InputError, match="min_inliers"):
        HybridFrontEnd(provider=OracleProvider(), min_inliers=500, min_correspondences=200)
    with pytest.raises(InputError, match="scale_anchor"):
        LearnedFrontEnd(provider=OracleProvider(), scale_anchor=2.0)
    with pytest.raises(InputError, match="only one"):
        LearnedFrontEnd(provider=OracleProvider(), weights="x.pt")


def test_missing_weights_are_input_errors(tmp_path, monkeypatch):
    monkeypatch.setattr(network_runner, "DEFAULT_WEIGHTS", tmp_path / "weights" / "default.pt")
    with pytest.raises(InputError, match="vo-train") as err:
        registry.build_frontend("learned", device="cpu")
    assert "\n" not in str(err.value) and "--weights" in str(err.value)
    with pytest.raises(InputError, match="checkpoint not found"):
        HybridFrontEnd(weights=tmp_path / "nope.pt")


def _write_checkpoint(path, nets, model_config, input_size):
    save_checkpoint(path, {"models": {name: net.state_dict() for name, net in nets.items()},
                           "architecture": {"model": model_config, "input_size": input_size}})


def test_checkpoint_gives_networks_at_its_input_size(tmp_path, drive):
    torch.manual_seed(1)
    nets = jointgeo.build_networks("lite")
    _write_checkpoint(tmp_path / "ok.pt", nets, jointgeo.load_model_config("lite"), [208, 64])
    front = HybridFrontEnd(weights=tmp_path / "ok.pt")
    assert front.provider.input_size == (208, 64)
    assert front.provider.describe()["checkpoint"]["path"] == str(tmp_path / "ok.pt")
    with torch.inference_mode():
        x = network_runner.image_to_tensor(drive[0][0].image, (208, 64), torch.device("cpu"))
        assert torch.allclose(front.provider.depth_net(x)[0], nets["depth"].eval()(x)[0])


def test_checkpoints_that_do_not_fit_are_input_errors(tmp_path):
    nets = jointgeo.build_networks("lite")
    # Full-width PWC weights declared as the lite architecture.
    wrong = {**nets, "flow": jointgeo.build_networks("default")["flow"]}
    _write_checkpoint(tmp_path / "wrong.pt", wrong, jointgeo.load_model_config("lite"), [208, 64])
    with pytest.raises(InputError, match="flow weights do not fit"):
        LearnedFrontEnd(weights=tmp_path / "wrong.pt")
    _write_checkpoint(tmp_path / "nosize.pt", nets, jointgeo.load_model_config("lite"), None)
    with pytest.raises(InputError, match="input size"):
        LearnedFrontEnd(weights=tmp_path / "nosize.pt")
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint at all")
    with pytest.raises(InputError, match="not a readable checkpoint"):
        HybridFrontEnd(weights=tmp_path / "junk.pt")


def test_bad_devices_are_input_errors():
    with pytest.raises(InputError, match="not a torch device"):
        resolve_device("gpu0")
    if not torch.cuda.is_available():
        with pytest.raises(InputError, match="no CUDA GPU"):
            resolve_device("cuda")
    assert resolve_device("cpu") == torch.device("cpu")


def test_frames_smaller_than_the_network_input_are_input_errors(random_runner):
    small = next(iter(SyntheticSource(SyntheticConfig(num_frames=2), SourceOptions(resize=(160, 48)),
                                      with_flow=False)))
    random_runner.reset()
    with pytest.raises(InputError, match="smaller than the network input 208x64"):
        random_runner.depth(small)


def test_oracle_flow_needs_consecutive_frames():
    source = SyntheticSource(SyntheticConfig(num_frames=5), SourceOptions(stride=2))
    frames = list(source)
    with pytest.raises(InputError, match="consecutive"):
        HybridFrontEnd(provider=OracleProvider()).run(frames)
