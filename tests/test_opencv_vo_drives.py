"""The OpenCV front ends on the other drives: KITTI 01 (highway), the synthetic world, 416×128 KITTI.

The KITTI 00 run, tracking loss and configuration are in ``test_opencv_vo.py``.

Metrics (ATE after Sim(3) alignment, mean rotation error per frame pair) and thresholds follow the
protocol in ``vo_accuracy``'s docstring.
"""

from __future__ import annotations

import numpy as np
import pytest

from vo_core.sources.base import SourceOptions
from vo_core.sources.images import ImageFolderSource
from vo_accuracy import FRONT_ENDS, ate_sim3_m, mean_rotation_error_deg, path_length_m, run_on


# --- KITTI 01: 51 highway frames (fast, few near features) --------------------------------------

@pytest.fixture(scope="module")
def kitti01(shared_data):
    return list(ImageFolderSource(shared_data / "kitti01_f000-050_gray"))


# Measured when written: orb ATE 0.32 m, rot 0.051°/frame; klt 0.31 m, 0.039°/frame (path 51.8 m).
KITTI01_LIMITS = {"orb": (0.7, 0.1), "klt": (0.7, 0.08)}


@pytest.mark.parametrize("name", list(FRONT_ENDS))
def test_kitti01_highway_against_ground_truth(kitti01, name):
    result, gt = run_on(name, kitti01)
    assert len(result.steps) == 51
    ate, rot = ate_sim3_m(result.poses, gt), mean_rotation_error_deg(result.poses, gt)
    max_ate, max_rot = KITTI01_LIMITS[name]
    assert ate < max_ate, f"{name}: ATE {ate:.3f} m over {path_length_m(gt):.0f} m"
    assert rot < max_rot, f"{name}: rotation error {rot:.4f} deg/frame"


# --- the synthetic drive: 100 frames at 416×128, ~1 m/frame, two moving cars ----------------------

# The scene's textures were still being tuned; measured on three successive versions of the
# renderer (the last: 0e54488 plus work in progress): orb ATE 0.57 / 1.16 / 2.50 m, rot 0.14 / 0.17 / 0.20°/frame;
# klt 0.80 / 0.39 / 0.78 m, 0.070 / 0.064 / 0.064°/frame (path 99.6 m). ORB's ATE there is mostly
# relative-scale drift from a few poor keyframe pairs (40-100 common points at this resolution),
# so for ORB the discriminating checks are rotation and losses: with T_j_i in place of T_i_j it
# measured 0.96°/frame and 20 lost frames (klt: 6.7 m ATE, 0.62°/frame).
SYNTHETIC_LIMITS = {"orb": (4.0, 0.32), "klt": (1.6, 0.13)}


@pytest.fixture(scope="module")
def synthetic_drive():
    synthetic = pytest.importorskip("vo_core.sources.synthetic")
    from vo_core.synthetic import SyntheticConfig

    return list(synthetic.SyntheticSource(SyntheticConfig(num_frames=100), with_flow=False))


@pytest.mark.parametrize("name", list(FRONT_ENDS))
def test_synthetic_drive_against_ground_truth(synthetic_drive, name):
    result, gt = run_on(name, synthetic_drive)
    assert len(result.steps) == 100 and path_length_m(gt) > 95.0
    ate, rot = ate_sim3_m(result.poses, gt), mean_rotation_error_deg(result.poses, gt)
    max_ate, max_rot = SYNTHETIC_LIMITS[name]
    assert ate < max_ate, f"{name}: ATE {ate:.3f} m over 100 m"
    assert rot < max_rot, f"{name}: rotation error {rot:.4f} deg/frame"
    assert len(result.tracking_lost_frames) <= 3
    # The drive keeps 1 m/frame, so constant speed alone would fit it: check that the scale really
    # comes from the depth-ratio chain (KITTI 00, whose speed varies, tests its accuracy).
    sources = [s.diagnostics["scale_source"] for s in result.steps[1:]]
    assert sources.count("triangulation") >= 90


def test_klt_keyframes_follow_its_own_track_count_on_a_small_image():
    """The drive as a 25 fps camera sees it (416×128, 0.4 m a frame): klt tracks ~300 corners, so the
    fixed 400-track keyframe rule alone made every frame a keyframe and the scale chain ran on one-frame
    baselines (measured: 150 keyframes, ATE 2.01 m over 60 m). Capped at half the keyframe's own
    tracks it keyframes every ~5 frames: 30 keyframes, 0.12 m."""
    synthetic = pytest.importorskip("vo_core.sources.synthetic")
    from baselines.opencv_vo import KltFrontEnd
    from vo_core.synthetic import SyntheticConfig

    frames = list(synthetic.SyntheticSource(SyntheticConfig(seed=2024, num_frames=150, fps=25.0, speed=0.4),
                                            with_flow=False))
    gt = np.stack([f.T_world_cam for f in frames])
    runs = {fraction: KltFrontEnd(keyframe_min_match_fraction=fraction).run(frames) for fraction in (0.5, 1.0)}
    keyframes = {fraction: sum(s.keyframe for s in r.steps) for fraction, r in runs.items()}
    assert keyframes[1.0] == len(frames) and keyframes[0.5] < 0.4 * len(frames), keyframes
    assert ate_sim3_m(runs[0.5].poses, gt) < 0.3 < 1.0 < ate_sim3_m(runs[1.0].poses, gt)


# --- KITTI 00 at the learned models' input size -----------------------------------------------------

def test_resized_kitti_frames_still_track(shared_data):
    """416×128 (the learned models' input size): ORB upsamples for detection, K is rescaled."""
    frames = list(ImageFolderSource(shared_data / "kitti00_f000-150_gray",
                                    options=SourceOptions(max_frames=40, resize=(416, 128))))
    gt = np.stack([f.T_world_cam for f in frames])
    # Measured when written: orb 0.62 m, 0.20°/frame; klt 0.25 m, 0.086°/frame over 35 m.
    limits = {"orb": (1.2, 0.4), "klt": (0.5, 0.17)}
    for name in FRONT_ENDS:
        result = FRONT_ENDS[name]().run(frames)
        assert ate_sim3_m(result.poses, gt) < limits[name][0], name
        assert mean_rotation_error_deg(result.poses, gt) < limits[name][1], name
        assert result.tracking_lost_frames == [], name
