"""jointgeo.masks against the synthetic world's exact ground truth (occlusion, moving objects)."""

import math

import pytest
import torch

from jointgeo.geometry import reproject, rigid_flow, warp_with_flow
from jointgeo.losses import photometric_error
from jointgeo.masks import dynamic_mask, flow_validity_mask, occlusion_masks, validity_mask
from jointgeo_truth import iou, render_truth, truth  # noqa: F401 (fixtures)

pytestmark = pytest.mark.usefixtures("one_torch_thread")  # tests/conftest.py




def gt_errors(t):
    """Per-pixel photometric errors E_b, E_f of the centre frame reconstructed with the GT flows."""
    prev, cur, nxt = t.images
    warped_b, _ = warp_with_flow(prev, t.flow_bwd)
    warped_f, _ = warp_with_flow(nxt, t.flow_fwd)
    return photometric_error(warped_b, cur), photometric_error(warped_f, cur)


def test_validity_mask_marks_exactly_the_pixels_that_leave_the_image():
    flow = torch.zeros(1, 2, 8, 12)
    flow[:, 0] = 3.0  # everything moves 3 px right: the last 3 columns land outside
    m = flow_validity_mask(flow)
    assert m[..., :9].eq(1).all() and m[..., 9:].eq(0).all()
    flow[:, 0] = 0.0
    flow[:, 1] = -2.5  # 2.5 px up: rows 0..2 land above row 0 (row 2 → -0.5)
    m = flow_validity_mask(flow)
    assert m[..., :3, :].eq(0).all() and m[..., 3:, :].eq(1).all()


def test_validity_mask_rejects_points_behind_the_other_camera():
    depth = torch.full((1, 1, 4, 4), 2.0)
    K = torch.tensor([[4.0, 0, 1.5], [0, 4.0, 1.5], [0, 0, 1]])
    T = torch.eye(4)[None]
    T[0, 2, 3] = 5.0  # the other camera stands 5 m ahead: every point is behind it
    pix, z = reproject(depth, K, T)
    assert validity_mask(pix, 4, 4, z).eq(0).all()
    T[0, 2, 3] = 0.5
    pix, z = reproject(depth, K, T)
    assert validity_mask(pix, 4, 4, z)[..., 1:3, 1:3].eq(1).all()  # centre pixels stay inside


def test_occlusion_rule_on_known_errors():
    small, large = torch.full((1, 1, 1, 1), 0.02), torch.full((1, 1, 1, 1), 0.30)
    m_b, m_f = occlusion_masks(small, large)  # forward error much larger: forward occluded
    assert (m_b.item(), m_f.item()) == (1.0, 0.0)
    m_b, m_f = occlusion_masks(large, small)
    assert (m_b.item(), m_f.item()) == (0.0, 1.0)
    # δ = 0.48 < 0.5: a tie is kept in neither direction; a lead of more than 0.08·τ keeps one.
    m_b, m_f = occlusion_masks(small, small.clone())
    assert (m_b.item(), m_f.item()) == (0.0, 0.0)
    tau = 1 / 255
    m_b, m_f = occlusion_masks(small, small + 0.1 * tau, temperature=tau)
    assert (m_b.item(), m_f.item()) == (1.0, 0.0)
    m_b, m_f = occlusion_masks(small, small + 0.06 * tau, temperature=tau)
    assert (m_b.item(), m_f.item()) == (0.0, 0.0)


def test_occlusion_mask_recovers_the_gt_occlusion(truth):
    e_b, e_f = gt_errors(truth)
    m_b, m_f = occlusion_masks(e_b, e_f)
    occ_f, occ_b = truth.occlusion_fwd, truth.occlusion_bwd
    pred_f, pred_b = m_f == 0, m_b == 0
    iou_f, iou_b = iou(pred_f, occ_f), iou(pred_b, occ_b)
    recall_f = float((pred_f & occ_f).sum() / occ_f.sum())
    recall_b = float((pred_b & occ_b).sum() / occ_b.sum())
    # A mask of the same coverage drawn at random would have IoU p·q/(p + q − p·q).
    p, q = float(pred_f.float().mean()), float(occ_f.float().mean())
    chance_f = p * q / (p + q - p * q)
    print(f"occlusion IoU fwd {iou_f:.3f} (chance {chance_f:.3f}, recall {recall_f:.3f}), "
          f"bwd {iou_b:.3f} (recall {recall_b:.3f}); GT occluded fwd {q:.3f}")
    assert recall_f > 0.75 and recall_b > 0.6
    assert iou_f > 1.3 * chance_f
    # Pixels visible in both neighbours keep (at least) one direction: the signal is not thrown away.
    visible = ~occ_f & ~occ_b & ~truth.sky
    kept = (m_f + m_b).clamp(max=1)[visible].mean()
    assert kept > 0.85


def test_occlusion_mask_on_raw_errors_discards_almost_everything(truth):
    """The documented reason for τ = 1/255: with τ = 1 on [0, 1] errors the softmax is nearly flat
    and δ = 0.48 masks most pixels in both directions."""
    e_b, e_f = gt_errors(truth)
    m_b, m_f = occlusion_masks(e_b, e_f, temperature=1.0)
    both = float(((m_b == 0) & (m_f == 0)).float().mean())
    m_b8, m_f8 = occlusion_masks(e_b, e_f)
    both8 = float(((m_b8 == 0) & (m_f8 == 0)).float().mean())
    print(f"masked in both directions: tau=1 {both:.3f}, tau=1/255 {both8:.3f}")
    assert both > 0.7 and both8 < 0.3
    w = torch.sigmoid(e_f - e_b)
    assert 0.27 <= float(w.min()) and float(w.max()) <= 0.73


@pytest.mark.parametrize("size", [(416, 128), (208, 64)])
def test_dynamic_mask_flags_the_moving_cars(size):
    t = render_truth(index=15, width=size[0], height=size[1])
    rig = rigid_flow(t.depth[1], t.K, t.pose_fwd)
    static = dynamic_mask(rig, t.flow_fwd)
    moving = static == 0
    score = iou(moving, t.dynamic)
    false_pos = float(moving[~t.dynamic].float().mean())
    print(f"dynamic IoU at {size[0]}x{size[1]}: {score:.3f}, static pixels flagged {false_pos:.4f}, "
          f"GT dynamic {int(t.dynamic.sum())} px")
    assert t.dynamic.sum() > 50
    assert score > (0.6 if size[0] == 416 else 0.5)
    assert false_pos < 0.01


def test_dynamic_mask_thresholds_are_relative_plus_absolute():
    rig = torch.zeros(1, 2, 1, 3)
    net = torch.zeros(1, 2, 1, 3)
    rig[0, 0] = torch.tensor([0.0, 10.0, 10.0])
    net[0, 0] = torch.tensor([0.6, 10.5, 12.0])
    # |d|² = 0.36 < 0.5 (absolute); 0.25 < 0.01·(100 + 110.25) + 0.5; 4 > 0.01·244 + 0.5
    assert dynamic_mask(rig, net)[0, 0, 0].tolist() == [1.0, 1.0, 0.0]
    assert math.isclose(float(dynamic_mask(rig, net, alpha1=0.0, alpha2=0.3)[0, 0, 0, 0]), 0.0)


def test_masks_carry_no_gradient(truth):
    flow = truth.flow_fwd.clone().requires_grad_(True)
    depth = truth.depth[1].clone().requires_grad_(True)
    rig = rigid_flow(depth, truth.K, truth.pose_fwd)
    for m in (dynamic_mask(rig, flow), flow_validity_mask(flow), *occlusion_masks(flow[:, :1], flow[:, 1:])):
        assert not m.requires_grad
