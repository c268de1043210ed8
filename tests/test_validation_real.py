"""Real-frame validation (jointgeo.validation, issue 13) against known answers: the ground truth
scores slope 1, scale-invariant error 0 and AbsRel 0; a constant depth scores slope 0; the KITTI 2015
sample's estimate scores the devkit's numbers; GT poses score rotation error 0 and cosine 1."""

import numpy as np
import pytest
import torch

from jointgeo.validation import (kitti_flow_scores, lidar_frames, lidar_scores, log_log_slope,
                                 real_sequence_scores, rotation_error_deg, scale_invariant_log_error, yaw_gain,
                                 translation_cosine, triangulated_depth)
from vo_core.pose import relative_pose
from vo_core.synthetic import SyntheticConfig, SyntheticWorld

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def test_slope_and_scale_invariant_error_of_known_depths():
    rng = np.random.default_rng(0)
    ref = rng.uniform(2.0, 60.0, 500)
    assert log_log_slope(7.0 * ref, ref) == pytest.approx(1.0)
    assert scale_invariant_log_error(7.0 * ref, ref) == pytest.approx(0.0, abs=1e-12)
    assert log_log_slope(np.full_like(ref, 3.0), ref) == pytest.approx(0.0, abs=1e-12)  # a flat depth
    assert log_log_slope(np.sqrt(ref), ref) == pytest.approx(0.5)
    d = rng.normal(0.0, 0.2, ref.size)
    assert scale_invariant_log_error(ref * np.exp(d), ref) == pytest.approx(np.std(d), rel=1e-9)


def test_pose_scores_of_known_poses():
    R = relative_pose(np.eye(4), np.eye(4))[:3, :3]
    assert rotation_error_deg(R, R) == pytest.approx(0.0, abs=1e-6)
    c, s = np.cos(np.radians(2.0)), np.sin(np.radians(2.0))
    assert rotation_error_deg(np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]), np.eye(3)) == pytest.approx(2.0, abs=1e-4)
    assert translation_cosine(np.array([0, 0, 2.0]), np.array([0, 0, 0.5])) == pytest.approx(1.0)
    assert translation_cosine(np.array([0, 0, -1.0]), np.array([0, 0, 0.5])) == pytest.approx(-1.0)


class _Lookup(torch.nn.Module):
    """Networks that answer with the ground truth of the frame they are shown (keyed by the image)."""

    def __init__(self, depths=None, poses=None, images=None, size=None):
        super().__init__()
        from jointgeo.validation import _net_input

        self.keys = [float(_net_input(im, size).sum()) for im in images]
        self.depths, self.poses = depths, poses

    def _index(self, x):
        return int(np.argmin([abs(k - float(x.sum())) for k in self.keys]))

    def forward(self, *x):
        if len(x) == 3:  # PoseNet: (prev, cur, next) -> (T_t_{t-1}, T_t_{t+1})
            k = self._index(x[1])
            inv = np.linalg.inv(self.poses[k])
            return (torch.from_numpy(inv @ self.poses[k - 1])[None], torch.from_numpy(inv @ self.poses[k + 1])[None])
        d = self.depths[self._index(x[0])]
        h, w = x[0].shape[-2:]
        import cv2
        return [torch.from_numpy(cv2.resize(d, (w, h), interpolation=cv2.INTER_NEAREST))[None, None]]


@pytest.fixture(scope="module")
def drive():
    world = SyntheticWorld(SyntheticConfig(seed=1000, num_frames=12))
    frames = [world.render(i, 640, 192, flow=False) for i in range(8)]
    return frames, np.stack([world.pose(i) for i in range(8)])


def test_triangulation_from_gt_poses_recovers_the_depth_of_the_synthetic_drive(drive):
    frames, poses = drive
    gray = [f.image if f.image.ndim == 2 else f.image.mean(2).astype(np.uint8) for f in frames]
    pix, z = triangulated_depth(gray[2], gray[5], frames[2].K, relative_pose(poses[2], poses[5]))
    gt = frames[2].depth[np.round(pix[:, 1]).astype(int), np.round(pix[:, 0]).astype(int)]
    near = gt < 80.0  # the sky's corners (depth 1000) and the farthest have no parallax to speak of
    assert near.sum() > 50
    # Corners sit on edges, where the rounded pixel may read the depth behind: the median, not all.
    assert np.median(np.abs(z[near] - gt[near]) / gt[near]) < 0.1
    assert log_log_slope(z[near], gt[near]) == pytest.approx(1.0, abs=0.15)


def test_sequence_scores_give_gt_depth_slope_one_and_gt_poses_no_error(drive):
    frames, poses = drive
    size = (208, 64)
    images = [f.image for f in frames]
    # GT depth, the sky (1000 m) capped at 80 m as a network's range would: bilinear resizing would
    # otherwise blend 1000 m into the edges of near objects
    depth = _Lookup(depths=[np.minimum(f.depth, 80.0).astype(np.float32) for f in frames], images=images, size=size)
    pose = _Lookup(poses=poses, images=images, size=size)
    s = real_sequence_scores(depth, pose, images, poses, frames[0].K, size, gap=3)
    assert s["depth_frames"] >= 3 and s["pose_pairs"] == len(frames) - 2
    # GT depth resized to the network's 208x64 and back: slope ~1, small SI error (the resizing's)
    assert s["depth_slope"] == pytest.approx(1.0, abs=0.15)
    assert s["pose_rot_err_deg"] == pytest.approx(0.0, abs=1e-3) and s["pose_t_cos"] == pytest.approx(1.0, abs=1e-6)
    assert s["pose_yaw_gain"] == pytest.approx(1.0, abs=1e-3)
    flat = _Lookup(depths=[np.full_like(f.depth, 5.0, dtype=np.float32) for f in frames], images=images, size=size)
    f = real_sequence_scores(flat, pose, images, poses, frames[0].K, size, gap=3)
    print("GT depth: slope", s["depth_slope"], "SI", s["depth_si_log"], "; flat: slope", f["depth_slope"], "SI", f["depth_si_log"])
    assert f["depth_slope"] == pytest.approx(0.0, abs=1e-6)
    # Eigen's SI error is a RMSE: the reference's gross errors (corners on depth edges, read at
    # 208x64) stay in it, for every network alike; the truth still scores well below a flat depth.
    assert s["depth_si_log"] < 0.8 * f["depth_si_log"]


def test_lidar_scores_give_the_lidar_itself_abs_rel_zero(shared_data):
    frames = lidar_frames(shared_data / "kitti_object_lidar_depth_3frames")
    assert len(frames) == 3 and all((d > 0).sum() > 10000 for _, d in frames)

    class FromLidar(torch.nn.Module):  # the LiDAR map, filled where empty, at the input's size
        def __init__(self, depth):
            super().__init__()
            self.depth = depth

        def forward(self, x):
            import cv2
            d = np.where(self.depth > 0, self.depth, 10.0).astype(np.float32)
            return [torch.from_numpy(cv2.resize(d, (x.shape[-1], x.shape[-2]), interpolation=cv2.INTER_NEAREST))[None, None]]

    image, depth = frames[1]
    size = (image.shape[1], image.shape[0])  # the image's own size: the prediction is the LiDAR exactly
    s = lidar_scores(FromLidar(depth * 3.0), [frames[1]], size)  # any scale: median scaling
    assert s["lidar_abs_rel"] == pytest.approx(0.0, abs=1e-6) and s["lidar_slope"] == pytest.approx(1.0)  # float32
    flat = lidar_scores(FromLidar(np.full_like(depth, 7.0)), [frames[1]], size)
    assert flat["lidar_abs_rel"] > 0.2 and flat["lidar_slope"] == pytest.approx(0.0, abs=1e-9)


def test_kitti2015_flow_metric_reproduces_the_devkit_on_the_sample(shared_data):
    from eval.flow_io import read_kitti_flow_png

    folder = shared_data / "kitti2015_devkit_flow_disp_sample"
    gt, valid = read_kitti_flow_png(folder / "flow_gt.png")
    est, _ = read_kitti_flow_png(folder / "flow_est.png")
    s = kitti_flow_scores(est, gt, valid)
    assert s["flow_fl_all"] == pytest.approx(20.6879, abs=1e-3) and s["flow_epe"] == pytest.approx(12.2007, abs=1e-3)
    assert s["flow_pixels"] == 111326
    perfect = kitti_flow_scores(gt, gt, valid)
    assert perfect["flow_epe"] == 0.0 and perfect["flow_fl_all"] == 0.0


@pytest.mark.slow
def test_real_scores_of_the_v1_weights_on_the_held_back_frames(shared_data, tmp_path):
    """End to end on the real data (~1 min): the shipped v1 weights measured here (Theil-Sen slope
    0.2-0.3 on KITTI 03's last 100 frames: a flattened depth; LiDAR AbsRel 0.24; rotation error 0.66°,
    translation cos 0.99)."""
    from jointgeo.validation import main
    from vo_app.frontends.network_runner import DEFAULT_WEIGHTS

    out = tmp_path / "real.json"
    assert main(["--checkpoint", str(DEFAULT_WEIGHTS), "--data-root", str(shared_data), "--json", str(out)]) == 0
    import json
    r = json.loads(out.read_text())[0]
    seq, lidar = r["kitti03_held_back"], r["lidar"]
    assert seq["depth_frames"] > 80 and seq["pose_pairs"] == 98 and lidar["lidar_frames"] == 3
    assert 0.0 < seq["depth_slope"] < 1.0 and lidar["lidar_abs_rel"] < 0.5
    assert seq["pose_t_cos"] > 0.9 and seq["pose_rot_err_deg"] < 2.0
    assert r["kitti2015_flow"]["devkit_estimate"]["flow_fl_all"] == pytest.approx(20.6879, abs=1e-3)


def test_yaw_gain_reads_how_much_of_the_turning_is_reported():
    true = np.radians([0.5, 1.0, 2.0, -1.5, 0.1])
    assert yaw_gain(list(zip(true, true))) == pytest.approx(1.0)
    assert yaw_gain(list(zip(0.3 * true, true))) == pytest.approx(0.3)  # every curve under-read alike
    assert yaw_gain(list(zip(np.zeros(5), true))) == pytest.approx(0.0)  # every curve read as straight
    assert yaw_gain(list(zip(true, np.zeros(5)))) is None and yaw_gain([]) is None  # no turning to read
