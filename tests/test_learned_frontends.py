"""The learned and hybrid front ends: oracle runs against ground truth, random-init networks, bad input.

Oracle runs inject the synthetic world's exact depth, pose and flow in place of the networks
(:class:`vo_app.testing.oracle.OracleProvider`), so what is tested is the front ends' own geometry:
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
from vo_core.errors import InputError
from vo_core.frame import Frame
from vo_app.frontends import network_runner
from vo_app.frontends.hybrid import FALLBACKS, HybridConfig, HybridFrontEnd
from vo_app.frontends.learned import LearnedConfig, LearnedFrontEnd
from jointgeo.device import resolve_device
from vo_app.frontends.network_runner import NetworkRunner
from vo_app.testing.oracle import OracleProvider
from vo_app.testing.oracle import rigid_flow as oracle_rigid_flow
from vo_core.pose import invert, relative_pose, rotation_angle_deg
from vo_core.sources.base import SourceOptions
from vo_core.sources.synthetic import SyntheticSource
from vo_core.synthetic import SyntheticConfig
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


@pytest.mark.parametrize("kind", ["black", "noise"])
def test_learned_blank_or_noise_frame_is_lost_with_no_motion_invented(drive, kind):
    """PoseNet answers on any image (here: the oracle would say the true motion, a network says
    steady forward motion); the image itself shows the frame cannot be measured."""
    frames, gt, _ = drive
    bad = 8
    rng = np.random.default_rng(0)
    image = (np.zeros_like(frames[bad].image) if kind == "black"
             else rng.integers(0, 256, frames[bad].image.shape, dtype=np.uint8))
    seq = list(frames[:16])
    seq[bad] = Frame(bad, seq[bad].timestamp, image, seq[bad].camera, frames[bad].T_world_cam, dict(frames[bad].extras))
    result = LearnedFrontEnd(provider=OracleProvider()).run(seq)
    assert result.tracking_lost_frames == [bad]
    P = result.poses
    np.testing.assert_array_equal(P[bad], P[bad - 1])  # held, not extrapolated
    assert any(k.startswith("lost:") for k in result.notes["counts"])
    good = [k for k in range(16) if k != bad]
    assert np.linalg.norm(P[good, :3, 3] - gt[good, :3, 3], axis=1).max() < 0.01 * path_length_m(gt[:16])


# --- hybrid ----------------------------------------------------------------------------------------

class WrongPoseOracle(OracleProvider):
    """Ground-truth depth and flow but a PoseNet that always says 'no motion'."""

    def pose_pair(self, a, b):
        return np.eye(4)


@pytest.mark.parametrize("refine, seed, bound", [(True, "network", 0.006), (True, "reference", 0.006),
                                                 (False, "network", 0.001)])
def test_hybrid_oracle_reproduces_the_drive_from_flow_and_depth(drive, refine, seed, bound):
    """Exact flow and depth: every pose from the essential matrix against a keyframe, near-zero ATE
    (measured 0.38 % of the path refined, where Lucas-Kanade's own error on the small rendered
    frames, chained along the tracks, dominates; 0.03 % with the exact flow kept as it is). The
    backward track seeded at its start instead of by the backward flow holds it too."""
    frames, gt, length = drive
    # PoseNet's answer is wrong on purpose: every pose must come from the geometry.
    result = HybridFrontEnd(provider=WrongPoseOracle(), refine=refine, backward_seed=seed).run(frames)
    assert_rigid_poses(result, N_FRAMES)
    assert result.notes["fallback_frames"] == 0 and result.tracking_lost_frames == []
    assert all(s.diagnostics["pose_source"] == "essential" for s in result.steps[1:])
    assert ate_sim3_m(result.poses, gt) < bound * length
    for step in result.steps[1:]:
        (m, *_) = step.measurements
        assert m.j == step.index and m.i == step.diagnostics["reference_keyframe"]
        rel = relative_pose(gt[m.i], gt[m.j])
        assert rotation_angle_deg(invert(rel)[:3, :3] @ m.T_i_j[:3, :3]) < (0.5 if refine else 0.1)
    if not refine:
        # Metric too: the first pair's scale is the (exact) depth's, and the chain keeps it.
        assert np.linalg.norm(result.poses[:, :3, 3] - gt[:, :3, 3], axis=1).max() < 0.01 * length


@pytest.mark.parametrize("seed", ["network", "reference"])
def test_hybrid_tolerates_network_like_noise(drive, seed):
    """Per-pixel flow noise (0.5 px in each direction) and 10 % depth noise: the refinement at the
    frames' resolution, the FB check, RANSAC and the median ratios keep the trajectory within 0.8 %
    of the path (measured 0.4 %)."""
    frames, gt, length = drive

    class NoisyOracle(WrongPoseOracle):
        rng = np.random.default_rng(0)

        def flow_pair(self, a, b):
            return tuple(f + self.rng.normal(0.0, 0.5, f.shape).astype(np.float32) for f in super().flow_pair(a, b))

        def depth(self, frame):
            d = super().depth(frame)
            return (d * np.exp(self.rng.normal(0.0, 0.1, d.shape))).astype(np.float32)

    result = HybridFrontEnd(provider=NoisyOracle(), backward_seed=seed).run(frames)
    assert result.notes["fallbacks"]["posenet"] == 0
    assert ate_sim3_m(result.poses, gt) < 0.008 * length


def test_hybrid_slow_drive_is_posed_by_geometry_not_posenet():
    """0.2 m per frame (a slow car, or a 50 fps camera): frames are measured against the keyframe
    until the parallax is enough, never handed to PoseNet; a PoseNet that says 'no motion' (what
    per-frame fallback would use) would leave the camera standing (ATE = the still camera's)."""
    source = SyntheticSource(SyntheticConfig(seed=3, num_frames=60, speed=0.2))
    frames, gt = list(source), source.ground_truth()
    length = path_length_m(gt)
    result = HybridFrontEnd(provider=WrongPoseOracle()).run(frames)
    assert_rigid_poses(result, 60)
    sources = [s.diagnostics["pose_source"] for s in result.steps[1:]]
    assert sources.count("posenet") == 0 and result.tracking_lost_frames == []
    keyframes = sum(bool(s.diagnostics["keyframe"]) for s in result.steps[1:])
    assert keyframes < 0.5 * len(sources)  # frames between keyframes are leaves of their keyframe
    still = float(np.sqrt(np.mean(np.sum((gt[:, :3, 3] - gt[:, :3, 3].mean(0)) ** 2, axis=1))))
    ate = ate_sim3_m(result.poses, gt)
    assert ate < 0.01 * length and ate < 0.05 * still


@pytest.fixture(scope="module")
def big_drive():
    """40 frames at 832×256: the 416×128 drive has too few road corners for a road plane."""
    source = SyntheticSource(SyntheticConfig(seed=2024, num_frames=40, width=832, height=256))
    return list(source), source.ground_truth(), source.config.camera_height


def test_hybrid_camera_height_gives_metres_whatever_the_depth_unit(big_drive):
    """``--camera-height``: a depth network 3.7× off in its unit, and the trajectory still comes out
    in metres within 5 % (measured 1.9 %), from the road plane of the triangulated points."""
    frames, gt, height = big_drive

    class OwnUnitDepth(WrongPoseOracle):
        def depth(self, frame):
            return 3.7 * super().depth(frame)

    result = HybridFrontEnd(provider=OwnUnitDepth(), camera_height_m=height).run(frames)
    grounds = [s.diagnostics.get("scale_ground") for s in result.steps[1:]]
    assert sum(g is not None for g in grounds) >= 0.8 * len(grounds)
    ratio = path_length_m(result.poses) / path_length_m(gt)
    assert abs(ratio - 1.0) < 0.05
    # Without the height the unit is the network's (3.7× too long): the test above is not vacuous.
    unscaled = HybridFrontEnd(provider=OwnUnitDepth()).run(frames)
    assert path_length_m(unscaled.poses) / path_length_m(gt) > 3.0


def test_hybrid_road_height_from_depthnet_keeps_the_network_unit(big_drive):
    """``ground_reference: depth``: the reference height is DepthNet's road height at each keyframe,
    so with exact depth the trajectory stays metric, step after step, within 5 %."""
    frames, gt, _ = big_drive
    result = HybridFrontEnd(provider=WrongPoseOracle(), ground_reference="depth").run(frames)
    grounds = [s.diagnostics.get("scale_ground") for s in result.steps[1:]]
    assert sum(g is not None for g in grounds) >= 0.8 * len(grounds)
    assert abs(path_length_m(result.poses) / path_length_m(gt) - 1.0) < 0.05
    assert ate_sim3_m(result.poses, gt) < 0.01 * path_length_m(gt)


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


def test_hybrid_poses_a_stopped_camera_by_pnp_not_posenet(drive):
    frames, _, _ = drive
    stopped = _stopped_drive(frames)
    result = HybridFrontEnd(provider=WrongPoseOracle()).run(stopped)
    sources = [s.diagnostics.get("pose_source") for s in result.steps[1:]]
    assert sources == ["essential"] * 4 + ["pnp"] * 3 + ["essential"] * 4
    assert result.notes["fallbacks"] == {"pnp": 3, "posenet": 0} and result.notes["fallback_frames"] == 3
    _assert_stop_held(result, stopped)


def _assert_stop_held(result, stopped, stop_after=4, stop_frames=3):
    """The stopped frames stay where the camera stopped (within 10 cm, where the drive moves 1 m per
    frame, so constant velocity would fail) and the whole run is accurate."""
    P = result.poses
    for k in range(stop_after + 1, stop_after + 1 + stop_frames):
        assert np.linalg.norm(P[k, :3, 3] - P[stop_after, :3, 3]) < 0.1
        assert rotation_angle_deg(P[stop_after, :3, :3].T @ P[k, :3, :3]) < 0.3
    gt = np.stack([f.T_world_cam for f in stopped])
    assert ate_sim3_m(P, gt) < 0.01 * path_length_m(gt)


def test_hybrid_uses_posenet_only_when_pnp_fails_too(drive):
    """When PnP cannot pose the frame either (here: it may never find enough inliers), PoseNet's
    motion (the oracle's exact one) is the last resort, counted."""
    frames, _, _ = drive
    stopped = _stopped_drive(frames)
    result = HybridFrontEnd(provider=OracleProvider(), pnp_min_inliers=10 ** 6).run(stopped)
    sources = [s.diagnostics.get("pose_source") for s in result.steps[1:]]
    assert sources == ["essential"] * 4 + ["posenet"] * 3 + ["essential"] * 4
    assert result.notes["fallbacks"] == {"pnp": 0, "posenet": 3}
    _assert_stop_held(result, stopped)


@pytest.mark.parametrize("kind", ["black", "noise"])
def test_hybrid_blank_or_noise_frame_is_lost_with_no_motion_invented(drive, kind):
    frames, gt, length = drive
    rng = np.random.default_rng(0)
    bad = 8
    image = (np.zeros_like(frames[bad].image) if kind == "black"
             else rng.integers(0, 256, frames[bad].image.shape, dtype=np.uint8))
    seq = list(frames[:20])
    seq[bad] = Frame(bad, seq[bad].timestamp, image, seq[bad].camera, None, {})

    class NetworkLikeOracle(WrongPoseOracle):
        """The networks answer on any image: a bad frame gets the smooth flow of the last pair."""

        def flow_pair(self, a, b):
            if a.T_world_cam is None or b.T_world_cam is None:
                return frames[bad - 1].extras["flow_fwd"], frames[bad].extras["flow_bwd"]
            return super().flow_pair(a, b)

        def depth(self, frame):
            return super().depth(frame) if frame.T_world_cam is not None else np.full((128, 416), 10.0, np.float32)

    result = HybridFrontEnd(provider=NetworkLikeOracle()).run(seq)
    assert result.tracking_lost_frames == [bad]
    P = result.poses
    np.testing.assert_array_equal(P[bad], P[bad - 1])  # held, not extrapolated
    assert not result.steps[bad + 1].tracking_lost
    good = [k for k in range(20) if k != bad]
    assert ate_sim3_m(P[good], gt[good]) < 0.01 * path_length_m(gt[:20])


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
        assert set(notes["fallbacks"]) == set(FALLBACKS)
        posed = [s.diagnostics.get("pose_source") for s in result.steps[1:] if not s.tracking_lost]
        assert notes["fallback_frames"] == sum(p in FALLBACKS for p in posed)
    cam = random_runner.camera(frames[0])
    assert np.allclose(cam.K, frames[0].camera.rescaled(208, 64).K) and (cam.width, cam.height) == (208, 64)
    assert random_runner.depth(frames[0]).shape == (64, 208)
    # Scale is carried only by depths away from DepthNet's clamps (its sigmoid range), in its units.
    assert random_runner.depth_range() == (0.1, 100.0)
    f_ab, f_ba = random_runner.flow_pair(frames[0], frames[1])
    assert f_ab.shape == f_ba.shape == (64, 208, 2)


def test_random_networks_on_real_kitti_frames(shared_data, random_runner):
    from vo_core.sources.images import ImageFolderSource

    source = ImageFolderSource(shared_data / "kitti00_f000-150_gray", options=SourceOptions(max_frames=4))
    frames = list(source)
    assert frames[0].image.ndim == 2 and frames[0].camera.size == (1241, 376)  # gray, full size
    result = HybridFrontEnd(provider=random_runner).run(frames)
    assert_rigid_poses(result, 4)
    # KITTI's calibrated K, rescaled to 208×64 (anisotropically: 1241/376 ≠ 208/64).
    K = random_runner.camera(frames[0]).K
    assert K[0, 0] == pytest.approx(frames[0].camera.fx * 208 / 1241)
    assert K[1, 1] == pytest.approx(frames[0].camera.fy * 64 / 376)


@pytest.mark.parametrize("depth_every", [1, 2])
def test_learned_overlap_depth_is_the_sequential_run(drive, random_runner, depth_every):
    """DepthNet in a second thread beside PoseNet: the same numbers, DepthNet still once per frame."""
    frames = drive[0][:8]
    runs = []
    for overlap in (False, True):
        random_runner.reset()
        result = LearnedFrontEnd(provider=random_runner, overlap_depth=overlap, depth_every=depth_every).run(frames)
        runs.append(result)
    np.testing.assert_array_equal(runs[0].poses, runs[1].poses)
    assert [s.diagnostics.get("scale_chain") for s in runs[0].steps] == \
        [s.diagnostics.get("scale_chain") for s in runs[1].steps]


@pytest.mark.parametrize("on", ["frames", "keyframes"])
def test_hybrid_overlap_depth_is_the_sequential_run(drive, random_runner, monkeypatch, on):
    """DepthNet in a second thread, of each frame beside its step or of each keyframe after it: the
    same poses and scales, the depth the keyframes keep is the frame's own, and with ``keyframes``
    DepthNet runs on the keyframes alone."""
    frames = drive[0][:8]
    depth_of = type(random_runner).depth
    asked: list[int] = []

    def counted(frame):
        asked.append(frame.index)
        return depth_of(random_runner, frame)

    monkeypatch.setattr(random_runner, "depth", counted)
    runs = []
    for overlap in (False, True):
        random_runner.reset()
        asked.clear()
        # Keyframes further apart than the drive's frames (every frame would be one at 3 px).
        front = HybridFrontEnd(provider=random_runner, overlap_depth=overlap, overlap_depth_on=on,
                               keyframe_parallax_px=20.0, depth_on_demand=False)
        runs.append((front.run(frames), front, sorted(set(asked))))
    np.testing.assert_array_equal(runs[0][0].poses, runs[1][0].poses)
    for key in ("scale_ratio", "scale_depth"):
        assert [s.diagnostics.get(key) for s in runs[0][0].steps] == \
            [s.diagnostics.get(key) for s in runs[1][0].steps]
    result, front, depth_frames = runs[1]
    assert front._depth_job is None  # nothing left running after a step
    for index, kept in front._kf_depth.items():
        np.testing.assert_array_equal(kept.depth, depth_of(random_runner, frames[index]))
    keyframes = sorted({0} | {s.index for s in result.steps if s.diagnostics.get("keyframe")})
    assert len(keyframes) < len(frames)
    assert depth_frames == (keyframes if on == "keyframes" else list(range(len(frames))))
    assert runs[0][2] == keyframes  # the sequential run computes the keyframes' depth alone


def _depth_calls(provider, monkeypatch) -> list[int]:
    """The frame indices the provider's DepthNet is asked for, in order (appended as they come)."""
    asked: list[int] = []
    depth_of = type(provider).depth

    def counted(frame):
        asked.append(frame.index)
        return depth_of(provider, frame)

    monkeypatch.setattr(provider, "depth", counted)
    return asked


def test_hybrid_depth_on_demand_runs_depthnet_only_where_its_depth_is_read(drive, random_runner, monkeypatch):
    """``depth_on_demand``: DepthNet on the first keyframe alone (the first pair's scale) where nothing
    falls back, against every keyframe without it, and the same poses."""
    frames = drive[0][:8]
    asked = _depth_calls(random_runner, monkeypatch)
    runs = {}
    for on_demand in (False, True):
        random_runner.reset()
        asked.clear()
        front = HybridFrontEnd(provider=random_runner, depth_on_demand=on_demand)
        result = front.run(frames)
        front.reset()  # waits for the last keyframe's DepthNet, which may still run
        runs[on_demand] = (result, sorted(set(asked)))
    np.testing.assert_array_equal(runs[False][0].poses, runs[True][0].poses)
    eager, lazy = runs[False][1], runs[True][1]
    keyframes = sorted({0} | {s.index for s in runs[False][0].steps if s.diagnostics.get("keyframe")})
    assert runs[False][0].notes["fallbacks"] == {"pnp": 0, "posenet": 0}
    assert eager == keyframes and len(keyframes) > 3
    assert lazy == [0]
    # What reads the depth every step turns it off.
    random_runner.reset()
    asked.clear()
    front = HybridFrontEnd(provider=random_runner, depth_anchor=0.1)
    anchored = front.run(frames)
    front.reset()  # waits for the last keyframe's DepthNet
    assert sorted(set(asked)) == sorted({0} | {s.index for s in anchored.steps if s.diagnostics.get("keyframe")})


@pytest.mark.parametrize("pnp_min_inliers", [40, 10 ** 6])
def test_hybrid_depth_on_demand_gives_the_fallbacks_their_depth(drive, monkeypatch, pnp_min_inliers):
    """A stopped camera posed by PnP on DepthNet's points (or by PoseNet, whose translation the depth
    factor scales): on demand, DepthNet runs for the keyframes those fallbacks pose from, and the
    poses are those of DepthNet on every keyframe."""
    stopped = _stopped_drive(drive[0])
    runs = {}
    for on_demand in (False, True):
        provider = WrongPoseOracle() if pnp_min_inliers == 40 else OracleProvider()
        asked = _depth_calls(provider, monkeypatch)
        front = HybridFrontEnd(provider=provider, depth_on_demand=on_demand, pnp_min_inliers=pnp_min_inliers)
        result = front.run(stopped)
        front.reset()
        runs[on_demand] = (result, sorted(set(asked)))
    np.testing.assert_array_equal(runs[False][0].poses, runs[True][0].poses)
    assert sum(runs[True][0].notes["fallbacks"].values()) == 3
    fallback_from = sorted({s.measurements[0].i for s in runs[True][0].steps
                            if s.diagnostics.get("pose_source") in ("pnp", "posenet")})
    assert runs[True][1] == sorted({0, *fallback_from}) and len(runs[True][1]) < len(runs[False][1])


def test_hybrid_runs_again_the_same_after_a_keyframe_depth_left_running(drive, random_runner):
    """The last keyframe's DepthNet may still run when ``run`` returns; the next run waits for it before it
    resets the provider, and poses the same frames the same."""
    frames = drive[0][:6]
    front = HybridFrontEnd(provider=random_runner, keyframe_parallax_px=20.0, depth_on_demand=False)
    first = front.run(frames)
    assert front._keyframe_job is not None
    second = front.run(frames)
    np.testing.assert_array_equal(first.poses, second.poses)
    front.reset()
    assert front._keyframe_job is None


def test_hybrid_corners_found_in_a_second_thread_are_the_sequential_run(drive, random_runner):
    """``overlap_corners`` (klt's corner thread, which hybrid inherits): the same poses and track counts."""
    frames = drive[0][:8]
    runs = []
    for overlap in (False, True):
        random_runner.reset()
        front = HybridFrontEnd(provider=random_runner, overlap_corners=overlap, keyframe_parallax_px=20.0)
        runs.append(front.run(frames))
        assert front._corner_job is None
    np.testing.assert_array_equal(runs[0].poses, runs[1].poses)
    assert [s.diagnostics["n_features"] for s in runs[0].steps] == [s.diagnostics["n_features"] for s in runs[1].steps]


def test_forward_flow_alone_is_flow_pairs_first_and_hybrid_decodes_only_it(drive, random_runner, monkeypatch):
    """``flow(a, b)`` decodes one direction: flow_pair's forward flow (to float rounding: a batch of 1, not
    2). With a backward seed other than the network's, hybrid never asks for the backward flow."""
    frames = drive[0][:6]
    forward, pair = random_runner.flow(frames[0], frames[1]), random_runner.flow_pair(frames[0], frames[1])[0]
    np.testing.assert_allclose(forward, pair, atol=1e-4 * np.abs(pair).max())
    calls = {"flow": 0, "flow_pair": 0}
    for name in calls:
        method = getattr(type(random_runner), name)
        monkeypatch.setattr(random_runner, name, lambda a, b, _m=method, _n=name:
                            (calls.__setitem__(_n, calls[_n] + 1), _m(random_runner, a, b))[1])
    random_runner.reset()
    result = HybridFrontEnd(provider=random_runner, backward_seed="forward").run(frames)
    assert len(result.poses) == len(frames)
    assert calls["flow"] >= len(frames) - 1 and calls["flow_pair"] == 0


def test_hybrid_flow_level_decodes_flownet_to_that_level(drive, random_runner):
    frames = drive[0][:2]
    try:
        HybridFrontEnd(provider=random_runner, flow_level=3)
        assert random_runner.flow_level == 3
        coarse = random_runner.flow_pair(frames[0], frames[1])[0]
        net, W, H = random_runner.flow_net, *random_runner.input_size
        with torch.inference_mode():
            pyr = [net.features(random_runner._entry(f)["image"]) for f in frames]
            expected = net.decode(pyr[0], pyr[1], (H, W), finest_level=3)[0][0].permute(1, 2, 0).numpy()
        np.testing.assert_allclose(coarse, expected, atol=1e-4 * np.abs(expected).max())
    finally:
        HybridFrontEnd(provider=random_runner)  # the default level again, for the fixture's other users
    assert random_runner.flow_level == 2
    with pytest.raises(InputError, match="flow_level"):
        HybridConfig(flow_level=1)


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
    front = HybridFrontEnd(config=presets / "hybrid.yaml", provider=OracleProvider(), max_corners=1000)
    assert front.config == HybridConfig(max_corners=1000)
    with pytest.raises(InputError, match="preset for front end 'hybrid'"):
        LearnedFrontEnd(config=presets / "hybrid.yaml", provider=OracleProvider())


def test_bad_options_are_input_errors():
    with pytest.raises(InputError, match="mode"):
        LearnedFrontEnd(provider=OracleProvider(), mode="sideways")
    with pytest.raises(InputError, match="unknown option"):
        HybridFrontEnd(provider=OracleProvider(), num_pointz=10)
    with pytest.raises(InputError, match="min_inliers"):
        HybridFrontEnd(provider=OracleProvider(), min_inliers=500, min_matches=200)
    with pytest.raises(InputError, match="ground_anchor"):
        HybridFrontEnd(provider=OracleProvider(), ground_anchor=0.8, depth_anchor=0.5)
    with pytest.raises(InputError, match="scale_anchor"):
        LearnedFrontEnd(provider=OracleProvider(), scale_anchor=2.0)
    with pytest.raises(InputError, match="only one"):
        LearnedFrontEnd(provider=OracleProvider(), weights="x.pt")


def test_missing_weights_are_input_errors(tmp_path, monkeypatch):
    monkeypatch.setattr(LearnedFrontEnd, "default_weights", tmp_path / "weights" / "v2_416x128.pt")
    with pytest.raises(InputError, match="no shipped weights at .*v2_416x128.pt.*vo-train") as err:
        registry.build_frontend("learned", device="cpu")
    assert "\n" not in str(err.value) and "--weights" in str(err.value)
    monkeypatch.setattr(HybridFrontEnd, "default_weights", tmp_path / "weights" / "default.pt")
    with pytest.raises(InputError, match="no shipped weights at .*default.pt"):
        registry.build_frontend("hybrid", device="cpu")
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


def test_oracle_flow_between_frames_that_are_not_consecutive_is_the_rigid_flow():
    """After a lost frame hybrid asks for the flow last-good → current: the oracle gives the static
    scene's flow from depth and poses, which equals the rendered flow where nothing moves."""
    frames = list(SyntheticSource(SyntheticConfig(num_frames=3)))
    oracle = OracleProvider()
    rendered, _ = oracle.flow_pair(frames[0], frames[1])
    rigid = oracle_rigid_flow(frames[0].extras["depth"], frames[0].camera.K,
                              relative_pose(frames[0].T_world_cam, frames[1].T_world_cam))
    static = ~frames[0].extras["dynamic"] & ~frames[0].extras["occlusion_fwd"] & ~frames[0].extras["sky"]
    assert np.median(np.linalg.norm(rigid - rendered, axis=-1)[static]) < 1e-3
    skip, _ = oracle.flow_pair(frames[0], frames[2])
    assert np.isfinite(skip).all() and np.median(np.linalg.norm(skip, axis=-1)[static]) > 1.0
