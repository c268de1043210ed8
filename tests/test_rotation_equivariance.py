"""The rotation-equivariance term: the turned view is exact (a known answer and the depth warp agree), the
error is zero at the truth and the turn's angle when PoseNet ignores it, its targets carry no gradient, and
PoseNet trained on it alone learns to report turns it could not before."""

import math

import numpy as np
import pytest
import torch

from jointgeo.config import LossConfig, LossWeights
from jointgeo.geometry import (pose_mat_to_vec, random_rotations, reproject, rotated_view, sample_at, so3_exp,
                               centre_crop, valid_centre_crop,
                               so3_log)
from jointgeo.losses import rotation_equivariance_error, total_loss
from jointgeo.nets.pose_net import PoseNet
from jointgeo_truth import render_truth, truth_predictions
from vo_core.pose import relative_pose
from vo_core.synthetic import SyntheticConfig, SyntheticWorld

pytestmark = pytest.mark.usefixtures("one_torch_thread")  # tests/conftest.py

K = torch.tensor([[[120.0, 0.0, 63.5], [0.0, 120.0, 31.5], [0.0, 0.0, 1.0]]])


def yaw(deg: float) -> torch.Tensor:
    return so3_exp(torch.tensor([[0.0, math.radians(deg), 0.0]]))


def test_turned_view_moves_a_column_by_f_tan_theta():
    # A bright column at u0 = cx + fx tan(θ): the camera turned by yaw θ (towards +x) sees it at cx.
    theta = 4.0
    u0 = 63.5 + 120.0 * math.tan(math.radians(theta))
    image = torch.zeros(1, 1, 64, 128)
    image[..., round(u0)] = 1.0
    view, valid = rotated_view(image, K, yaw(theta))
    profile = view[0, 0, 31]  # the centre row: no vertical shift there
    assert abs(float((profile * torch.arange(128)).sum() / profile.sum()) - 63.5 - (round(u0) - u0)) < 0.01
    assert valid[0, 0, 31, :5].sum() == 5 and valid[0, 0, 31, -3:].sum() == 0  # it looks past the right edge


def test_turned_view_is_the_depth_warp_of_a_pure_rotation_whatever_the_depth():
    t = render_truth(width=128, height=64)
    R = so3_exp(torch.tensor([[0.01, -0.04, 0.02]]))
    T_view_cam = torch.eye(4)[None].clone()  # the real camera in the turned one: R's transpose
    T_view_cam[:, :3, :3] = R.transpose(1, 2)
    view, valid = rotated_view(t.images[2], t.K, R)
    for depth in (t.depth[1], torch.full_like(t.depth[1], 3.0)):
        pixels, _ = reproject(depth, t.K, T_view_cam)
        warped, _ = sample_at(t.images[2], pixels)
        assert torch.allclose(view * valid, warped * valid, atol=1e-4)


def test_random_rotations_stay_within_their_bounds():
    R = random_rotations(500, (1.0, 3.0, 0.5), torch.Generator().manual_seed(0))
    w = np.degrees(so3_log(R).numpy())
    assert np.all(np.abs(w) <= np.array([1.0, 3.0, 0.5]) + 1e-4)
    assert np.abs(w).max(0)[1] > 2.8  # the bound is reached, not a fixed rotation


def poses(yaw_deg: float, translation=(0.1, 0.0, 1.0)) -> torch.Tensor:
    T = torch.eye(4)[None].clone()
    T[:, :3, :3] = yaw(yaw_deg)
    T[:, :3, 3] = torch.tensor(translation)
    return T


def test_error_is_zero_at_the_truth_and_the_turn_when_it_is_ignored():
    T_prev, T_next, R = poses(-1.0, (0, 0, -1.0)), poses(1.5), yaw(2.0)
    turned = T_next.clone()
    turned[:, :3, :3] = T_next[:, :3, :3] @ R
    assert float(rotation_equivariance_error(T_prev, T_next, T_prev, turned, R)) < 1e-6
    ignored = rotation_equivariance_error(T_prev, T_next, T_prev, T_next, R)  # PoseNet blind to the turn
    assert float(ignored) == pytest.approx(math.radians(2.0), rel=1e-4)


def test_only_the_turned_motions_are_trained():
    T_prev, T_next = poses(-1.0).requires_grad_(), poses(1.0).requires_grad_()
    T_prev_turned, T_turned = poses(0.0).requires_grad_(), poses(0.0).requires_grad_()
    rotation_equivariance_error(T_prev, T_next, T_prev_turned, T_turned, yaw(2.0)).sum().backward()
    assert T_prev.grad is None and T_next.grad is None
    assert T_turned.grad.abs().sum() > 0 and T_prev_turned.grad.abs().sum() > 0


def test_total_loss_adds_the_term_and_refuses_to_run_it_without_the_turned_poses():
    t = render_truth(width=128, height=64)
    pred = truth_predictions(t)
    config = LossConfig(rotation_equivariance_weight=2.0)
    with pytest.raises(ValueError, match="turned view"):
        total_loss(t.images, t.K, pred, config, LossWeights())
    R = yaw(2.0)
    pred.pose_bwd_turned, pred.pose_fwd_turned, pred.rotation_aug = pred.pose_bwd, pred.pose_fwd, R
    with_term = total_loss(t.images, t.K, pred, config, LossWeights())
    without = total_loss(t.images, t.K, pred, LossConfig(), LossWeights())
    assert "rotation_equivariance" not in without.terms
    assert float(with_term.terms["rotation_equivariance"]) == pytest.approx(math.radians(2.0), rel=1e-3)
    assert float(with_term.total - without.total) == pytest.approx(2.0 * math.radians(2.0), rel=1e-3)


def yaw_gain(net: PoseNet, triplets, K_net, generator) -> float:
    """Slope through the origin of the yaw PoseNet adds for the turned view against the turn's."""
    prev, cur, nxt = triplets
    R = random_rotations(prev.shape[0], (0.0, 3.0, 0.0), generator)
    turned, _ = rotated_view(nxt, K_net.expand(prev.shape[0], 3, 3), R)
    with torch.no_grad():
        _, T = net(prev, cur, nxt)
        _, T_turned = net(prev, cur, turned)
    added = so3_log(T[:, :3, :3].transpose(1, 2) @ T_turned[:, :3, :3])[:, 1]
    applied = so3_log(R)[:, 1]
    return float((added * applied).sum() / (applied * applied).sum())


def network_units(T: torch.Tensor) -> torch.Tensor:
    """``[t, w]`` of ``B×4×4`` poses, translations of metre-long frames in PoseNet's units (~0.02)."""
    v = pose_mat_to_vec(T)
    return torch.cat([0.02 * v[:, :3], v[:, 3:]], dim=1)


def test_posenet_trained_with_the_term_learns_to_report_turns():
    # The unturned motions are anchored to the truth here, as the photometric terms anchor them in training
    # (the term alone chases its own detached targets: nothing fixes what the unturned motion is).
    world = SyntheticWorld(SyntheticConfig(num_frames=40, seed=3))
    views = [world.render(j, 128, 64) for j in range(40)]
    frames = torch.stack([torch.from_numpy(np.ascontiguousarray(v.image[..., ::-1])) for v in views])
    frames = frames.permute(0, 3, 1, 2).float() / 255
    K_net = torch.from_numpy(views[0].K).float()[None]
    gt = torch.from_numpy(np.stack([relative_pose(world.pose(j), world.pose(j + d))
                                    for j in range(1, 39) for d in (-1, 1)])).float().reshape(38, 2, 4, 4)

    def triplets(index):
        index = torch.as_tensor(index)
        return frames[index - 1], frames[index], frames[index + 1]

    torch.manual_seed(0)
    net = PoseNet()
    g = torch.Generator().manual_seed(1)
    held_out = triplets(range(30, 38))
    before = yaw_gain(net, held_out, K_net, torch.Generator().manual_seed(2))
    optimizer = torch.optim.Adam(net.parameters(), lr=1e-3)
    # Turns up to 10 deg: ~13 px at this width, what 3 deg are at 416 px; PoseNet needs ~150 iterations
    # before any turn registers (measured: +-3 deg at this size, nothing in 300).
    for _ in range(250):
        index = torch.randint(1, 28, (6,), generator=g)
        prev, cur, nxt = triplets(index)
        R = random_rotations(6, (0.0, 10.0, 0.0), g)
        turned, _ = rotated_view(nxt, K_net.expand(6, 3, 3), R)
        T_bwd, T_fwd = net(torch.cat([prev, prev]), torch.cat([cur, cur]), torch.cat([nxt, turned]))
        anchor = sum((pose_mat_to_vec(T[:6]) - network_units(gt[index - 1, k])).abs().sum(1)
                     for k, T in enumerate((T_bwd, T_fwd)))
        loss = anchor.mean() + rotation_equivariance_error(T_bwd[:6], T_fwd[:6], T_bwd[6:], T_fwd[6:], R).mean()
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    after = yaw_gain(net, held_out, K_net, torch.Generator().manual_seed(2))
    assert abs(before) < 0.2  # untrained: the turn barely registers
    assert after > 0.5, (before, after)  # 1 reads every turn as it is, on frames it never trained on


def test_the_crop_keeps_only_real_pixels_and_zooms_the_camera_consistently():
    t = render_truth(width=128, height=64)
    R = random_rotations(3, (1.0, 3.0, 1.0), torch.Generator().manual_seed(5))
    images = t.images[2].expand(3, -1, -1, -1)
    K3 = t.K.expand(3, 3, 3)
    view, valid = rotated_view(images, K3, R)
    mx, my = valid_centre_crop(valid)
    assert 0 < mx < 20 and valid[..., my:64 - my, mx:128 - mx].min() == 1
    assert valid[..., my:64 - my, mx - 1:128 - mx + 1].min() == 0 or valid[..., my - 1:64 - my + 1, :].min() == 0
    cropped, K_crop = centre_crop(torch.stack([images, view], 1), K3, mx, my)
    # The crop of the turned view is the turned view of the crop: the same camera, zoomed.
    turned_crop, valid_crop = rotated_view(cropped[:, 0], K_crop, R)
    assert valid_crop.mean() > 0.7
    error = ((turned_crop - cropped[:, 1]).abs() * valid_crop).sum() / (valid_crop.sum() * 3)
    wrong_K, _ = rotated_view(cropped[:, 0], K3, R)  # the un-zoomed intrinsics would not fit
    wrong = ((wrong_K - cropped[:, 1]).abs() * valid_crop).sum() / (valid_crop.sum() * 3)
    assert error < 0.01 and error < 0.6 * wrong, (float(error), float(wrong))  # 0.0038 against 0.0073


def test_training_with_the_crop_takes_targets_from_the_cropped_triplet(tmp_path):
    from jointgeo.train import JointNetworks
    from jointgeo.factory import build_networks

    nets = build_networks("lite")
    model = JointNetworks(nets["depth"], nets["pose"], nets["flow"]).eval()
    t = render_truth(width=128, height=64)
    triplet = torch.stack(t.images, 1)                                   # 1×3×3×H×W
    with torch.no_grad():
        plain = model(triplet)
        four = torch.cat([triplet, t.images[2][:, None]], 1)             # the "turned" view is t+1 itself
        cropped = model(triplet, four)
    assert torch.allclose(cropped.pose_fwd, plain.pose_fwd, atol=1e-6)  # the main motions are the uncropped
    assert torch.allclose(cropped.pose_fwd_target, cropped.pose_fwd_turned, atol=1e-6)
