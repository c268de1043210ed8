"""jointgeo.losses: every term at (or near) its minimum at the synthetic world's ground truth and
growing under perturbation; the epipolar term; which network each term's gradient reaches."""

import dataclasses
import math

import pytest
import torch

from jointgeo.config import LossConfig, LossWeights
from jointgeo.factory import build_networks
from jointgeo.geometry import reproject, rigid_flow, sample_at, warp_with_flow
from jointgeo.losses import (TERM_NAMES, depth_consistency_error, depth_flow_consistency_error,
                             epipolar_loss, flow_direction_consistency_error, masked_mean,
                             photometric_error, smoothness_loss, total_loss)
from jointgeo.masks import validity_mask
from jointgeo.train import JointNetworks
from jointgeo_truth import render_truth, truth, truth_predictions  # noqa: F401 (fixtures)
from vo_core.pose import pose_from_vector

pytestmark = pytest.mark.usefixtures("one_torch_thread")  # tests/conftest.py




def rotated(T: torch.Tensor, deg: float, axis: int = 1) -> torch.Tensor:
    w = [0.0, 0.0, 0.0]
    w[axis] = math.radians(deg)
    return T @ torch.from_numpy(pose_from_vector([0, 0, 0, *w])).float()[None]


def static_visible(t, direction="fwd"):
    occ = t.occlusion_fwd if direction == "fwd" else t.occlusion_bwd
    return (~occ & ~t.dynamic & ~t.sky).float()


def dp_photometric(t, depth, pose, direction="fwd"):
    src = t.images[2] if direction == "fwd" else t.images[0]
    pix, z = reproject(depth, t.K, pose)
    warped, _ = sample_at(src, pix)
    mask = validity_mask(pix, *depth.shape[-2:], z) * static_visible(t, direction)
    return masked_mean(photometric_error(warped, t.images[1]), mask)


def test_photometric_depth_pose_minimal_at_gt(truth):
    d, T = truth.depth[1], truth.pose_fwd
    gt = float(dp_photometric(truth, d, T))
    worse = {"depth ×1.3": dp_photometric(truth, d * 1.3, T),
             "depth noise 10 %": dp_photometric(truth, d * (1 + 0.1 * torch.randn(d.shape, generator=torch.Generator().manual_seed(0))), T),
             "rotation 0.5°": dp_photometric(truth, d, rotated(T, 0.5)),
             "translation ×0.7": dp_photometric(truth, d, T * torch.tensor([1, 1, 1, 0.7]).view(1, 1, 4))}
    print("L_ph^d at GT", round(gt, 4), {k: round(float(v), 4) for k, v in worse.items()})
    assert gt < 0.04
    for name, value in worse.items():
        assert float(value) > 1.3 * gt, name
    # Scaling depth and translation together is the monocular ambiguity: same reprojection.
    T2 = T.clone()
    T2[:, :3, 3] *= 2.0
    assert float(dp_photometric(truth, d * 2.0, T2)) == pytest.approx(gt, abs=1e-4)


def test_photometric_flow_minimal_at_gt(truth):
    cur, nxt = truth.images[1], truth.images[2]
    mask = static_visible(truth) + truth.dynamic.float() * (~truth.occlusion_fwd).float()

    def loss(flow):
        warped, valid = warp_with_flow(nxt, flow)
        return float(masked_mean(photometric_error(warped, cur), mask * valid))

    gt = loss(truth.flow_fwd)
    g = torch.Generator().manual_seed(1)
    shifted = truth.flow_fwd + torch.tensor([1.0, 0.0]).view(1, 2, 1, 1)
    noisy = truth.flow_fwd + torch.randn(truth.flow_fwd.shape, generator=g)
    print("L_ph^f at GT", round(gt, 4), "shift 1 px", round(loss(shifted), 4), "noise 1 px", round(loss(noisy), 4))
    assert gt < 0.04 and loss(shifted) > 1.5 * gt and loss(noisy) > 1.5 * gt


def test_photometric_error_is_the_weighted_sum_of_l1_and_ssim():
    g = torch.Generator().manual_seed(2)
    a, b = torch.rand(1, 3, 8, 8, generator=g), torch.rand(1, 3, 8, 8, generator=g)
    assert float(photometric_error(a, a).abs().max()) < 1e-6
    l1 = photometric_error(a, b, beta1=1.0, beta2=0.0)
    assert torch.allclose(l1, (a - b).abs().mean(1, keepdim=True))
    mix = photometric_error(a, b)
    ssim = photometric_error(a, b, beta1=0.0, beta2=1.0)
    assert torch.allclose(mix, 0.15 * l1 + 0.85 * ssim, atol=1e-6)


def test_smoothness_grows_with_noise_and_is_lowered_by_image_edges(truth):
    cur = truth.images[1]
    disp = 1.0 / truth.depth[1]
    disp = disp / disp.mean()
    g = torch.Generator().manual_seed(3)
    gt = float(smoothness_loss(disp, cur))
    noisy = float(smoothness_loss(disp * (1 + 0.05 * torch.randn(disp.shape, generator=g)), cur))
    flow_gt = float(smoothness_loss(truth.flow_fwd, cur))
    flow_noisy = float(smoothness_loss(truth.flow_fwd + 0.5 * torch.randn(truth.flow_fwd.shape, generator=g), cur))
    print("L_s^d GT/noisy", round(gt, 4), round(noisy, 4), "L_s^f GT/noisy", round(flow_gt, 4), round(flow_noisy, 4))
    assert noisy > 2 * gt and flow_noisy > 2 * flow_gt
    # A linear ramp has no second derivative; a step costs less where the image has an edge too.
    ramp = torch.arange(16.0).view(1, 1, 1, 16).expand(1, 1, 8, 16)
    flat = torch.full((1, 3, 8, 16), 0.5)
    assert float(smoothness_loss(ramp, flat)) == pytest.approx(0.0, abs=1e-7)
    step = (torch.arange(16.0) >= 8).float().view(1, 1, 1, 16).expand(1, 1, 8, 16)
    edge_image = step.expand(1, 3, 8, 16)
    assert float(smoothness_loss(step, edge_image)) < 0.1 * float(smoothness_loss(step, flat))


def test_depth_consistency_zero_at_gt_and_scale_invariant(truth):
    def loss(depth_cur, depth_next, T):
        pix, z = reproject(depth_cur, truth.K, T)
        sampled, _ = sample_at(depth_next, pix)
        mask = validity_mask(pix, *depth_cur.shape[-2:], z) * static_visible(truth)
        return float(masked_mean(depth_consistency_error(sampled, z), mask))

    d, dn, T = truth.depth[1], truth.depth[2], truth.pose_fwd
    gt = loss(d, dn, T)
    g = torch.Generator().manual_seed(4)
    noisy = loss(d * (1 + 0.1 * torch.randn(d.shape, generator=g)), dn, T)
    wrong_scale = loss(d, dn * 1.2, T)
    T3 = T.clone()
    T3[:, :3, 3] *= 3.0
    print("L_c^d GT", round(gt, 4), "noisy", round(noisy, 4), "next depth ×1.2", round(wrong_scale, 4))
    assert gt < 0.02 and noisy > 2 * gt and wrong_scale > 3 * gt
    assert loss(d * 3.0, dn * 3.0, T3) == pytest.approx(gt, rel=1e-3)


def test_depth_flow_consistency_zero_at_gt(truth):
    mask = static_visible(truth)

    def loss(depth, T, flow):
        return float(masked_mean(depth_flow_consistency_error(flow, rigid_flow(depth, truth.K, T)), mask))

    gt = loss(truth.depth[1], truth.pose_fwd, truth.flow_fwd)
    rot = loss(truth.depth[1], rotated(truth.pose_fwd, 0.5), truth.flow_fwd)
    deep = loss(truth.depth[1] * 1.5, truth.pose_fwd, truth.flow_fwd)
    print("L_c^df GT", round(gt, 4), "px; rotation 0.5°", round(rot, 3), "depth ×1.5", round(deep, 3))
    assert gt < 0.05 and rot > 1.0 and deep > 0.3


def test_flow_direction_consistency_unit_form_versus_paper_form(truth):
    mask = (static_visible(truth, "fwd") * static_visible(truth, "bwd"))
    f, b = truth.flow_fwd, truth.flow_bwd
    unit = lambda ff, bb: float(masked_mean(flow_direction_consistency_error(ff, bb, "unit"), mask))  # noqa: E731
    paper = lambda ff, bb: float(masked_mean(flow_direction_consistency_error(ff, bb, "paper"), mask))  # noqa: E731
    c, s = math.cos(math.radians(20)), math.sin(math.radians(20))
    turned = torch.stack([c * f[:, 0] - s * f[:, 1], s * f[:, 0] + c * f[:, 1]], 1)
    print("L_c^f unit GT", round(unit(f, b), 4), "forward turned 20°", round(unit(turned, b), 4),
          "| paper GT", round(paper(f, b), 4), "forward ×2", round(paper(2 * f, b), 4))
    assert unit(f, b) < 0.1 and unit(turned, b) > 3 * unit(f, b)
    # Opposite flows of different lengths: the unit form does not care, the printed form does.
    assert unit(2 * f, b) == pytest.approx(unit(f, b), abs=2e-3)
    assert paper(2 * f, b) > 1.3 * paper(f, b)
    x = torch.tensor([3.0, -4.0]).view(1, 2, 1, 1)
    assert float(flow_direction_consistency_error(x, -0.5 * x, "unit")) < 1e-3
    assert float(flow_direction_consistency_error(x, -x, "paper")) < 1e-6


def test_epipolar_loss_zero_for_gt_pose_and_growing_with_rotation(truth):
    mask = static_visible(truth)
    values = []
    for deg in (0.0, 0.25, 1.0, 3.0):
        loss, found = epipolar_loss(truth.flow_fwd, mask, rotated(truth.pose_fwd, deg), truth.K,
                                    generator=torch.Generator().manual_seed(0))
        assert bool(found.all())
        values.append(float(loss))
    print("L_g for rotations 0, 0.25, 1, 3 deg:", [round(v, 4) for v in values])
    assert values[0] < 2e-3
    assert values[0] < values[1] < values[2] < values[3]
    assert values[1] > 5 * values[0]


def test_epipolar_gradient_reaches_the_pose_and_never_the_flow(truth):
    flow = truth.flow_fwd.clone().requires_grad_(True)
    vec = torch.zeros(1, 6, requires_grad=True)
    from jointgeo.geometry import pose_vec_to_mat
    T = rotated(truth.pose_fwd, 1.0) @ pose_vec_to_mat(vec)
    loss, _ = epipolar_loss(flow, static_visible(truth), T, truth.K, generator=torch.Generator().manual_seed(0))
    loss.sum().backward()
    assert flow.grad is None
    assert vec.grad is not None and float(vec.grad.abs().sum()) > 0


def test_epipolar_loss_without_model_is_zero_and_says_so(truth):
    empty = torch.zeros_like(truth.depth[1])
    loss, found = epipolar_loss(truth.flow_fwd, empty, truth.pose_fwd, truth.K)
    assert not bool(found.any()) and float(loss) == 0.0


ALL_ON = LossWeights.from_value([1.0, 1.0, 0.1, 0.01, 1.0, 10.0, 0.5, 0.1])


def test_total_loss_lowest_at_ground_truth(truth):
    cfg = LossConfig()
    g = lambda: torch.Generator().manual_seed(0)  # noqa: E731
    gt = total_loss(truth.images, truth.K, truth_predictions(truth), cfg, ALL_ON, generator=g())
    assert set(gt.terms) == set(TERM_NAMES)
    print("total at GT", round(float(gt.total), 4), {k: round(float(v), 4) for k, v in gt.terms.items()})
    noise = torch.Generator().manual_seed(5)
    cases = {
        "depth noise": truth_predictions(truth, depth_scale=1.0 + 0.1 * torch.randn(1, generator=noise).abs().item()),
        "rotated poses": truth_predictions(truth, pose_bwd=rotated(truth.pose_bwd, 0.5), pose_fwd=rotated(truth.pose_fwd, 0.5)),
        "noisy flow": truth_predictions(truth, flow_fwd=truth.flow_fwd + torch.randn(truth.flow_fwd.shape, generator=noise),
                                        flow_bwd=truth.flow_bwd + torch.randn(truth.flow_bwd.shape, generator=noise)),
    }
    for name, pred in cases.items():
        out = total_loss(truth.images, truth.K, pred, cfg, ALL_ON, generator=g())
        print(name, round(float(out.total), 4))
        assert float(out.total) > 1.2 * float(gt.total), name
    # A flat depth map (the collapse of a badly balanced smoothness) must cost more than the truth.
    flat = [torch.full_like(d, float(d.median())) for d in truth_predictions(truth).depth_cur]
    flat_pred = truth_predictions(truth)
    flat_pred.depth_prev, flat_pred.depth_cur, flat_pred.depth_next = flat, flat, flat
    stage1 = LossWeights()
    gt1 = total_loss(truth.images, truth.K, truth_predictions(truth), cfg, stage1, use_dynamic_mask=False)
    flat1 = total_loss(truth.images, truth.K, flat_pred, cfg, stage1, use_dynamic_mask=False)
    print("stage-1 total: GT", round(float(gt1.total), 4), "flat depth", round(float(flat1.total), 4))
    assert float(flat1.total) > float(gt1.total) + 0.02
    # Depth and translation scaled together: the monocular ambiguity leaves every term unchanged.
    Tb, Tf = truth.pose_bwd.clone(), truth.pose_fwd.clone()
    Tb[:, :3, 3] *= 2.5
    Tf[:, :3, 3] *= 2.5
    scaled = total_loss(truth.images, truth.K, truth_predictions(truth, 2.5, Tb, Tf), cfg, ALL_ON, generator=g())
    assert float(scaled.total) == pytest.approx(float(gt.total), rel=1e-3)
    # At GT the dynamic mask finds the moving cars and little else.
    static = gt.masks["static_fwd"]
    assert float(static[truth.dynamic].mean()) < 0.5 and float(static[~truth.dynamic].mean()) > 0.98


def test_total_loss_skips_zero_weights_and_switched_off_terms(truth):
    stage1 = LossWeights()  # the paper's stage 1: λ_c^df = λ_g = 0
    out = total_loss(truth.images, truth.K, truth_predictions(truth), LossConfig(), stage1, use_dynamic_mask=False)
    assert "depth_flow_consistency" not in out.terms and "epipolar" not in out.terms
    assert float(out.masks["static_fwd"].min()) == 1.0  # no dynamic mask in stage 1
    off = LossConfig(epipolar=False, flow_direction_consistency=False, dynamic_mask=False)
    out = total_loss(truth.images, truth.K, truth_predictions(truth), off, ALL_ON)
    assert "epipolar" not in out.terms and "flow_consistency" not in out.terms
    assert float(out.masks["static_fwd"].min()) == 1.0
    expected = sum(getattr(ALL_ON, k) * float(v) for k, v in out.terms.items())
    assert float(out.total) == pytest.approx(expected, rel=1e-5)
    # M_o keeps at most one direction per pixel; without it on the flow term both are supervised.
    with_occ = total_loss(truth.images, truth.K, truth_predictions(truth), LossConfig(), stage1, use_dynamic_mask=False)
    no_occ = total_loss(truth.images, truth.K, truth_predictions(truth), LossConfig(occlusion_mask_flow=False),
                        stage1, use_dynamic_mask=False)
    assert with_occ.stats["keep_flow"] <= 0.5 < 0.8 < no_occ.stats["keep_flow"]
    assert with_occ.stats["keep_depth"] == no_occ.stats["keep_depth"]


@pytest.fixture(scope="module")
def small_setup():
    t = render_truth(index=8, width=128, height=64, num_frames=12)
    torch.manual_seed(0)
    nets = build_networks("lite")
    return t, JointNetworks(nets["depth"], nets["pose"], nets["flow"])


GRADIENT_REACH = {  # term → networks its gradient must reach (and no others)
    "photometric_depth": {"depth", "pose"},
    "photometric_flow": {"flow"},
    "depth_consistency": {"depth", "pose"},
    "flow_consistency": {"flow"},
    "depth_flow_consistency": {"depth", "pose"},  # the default: FlowNet's flow is its fixed target
    "smooth_depth": {"depth"},
    "smooth_flow": {"flow"},
    "epipolar": {"pose"},
}


@pytest.mark.parametrize("term", TERM_NAMES)
def test_each_term_sends_gradient_to_the_right_networks(small_setup, term):
    t, model = small_setup
    model.zero_grad(set_to_none=True)
    x = torch.stack(t.images, 1)
    pred = model(x)
    weights = LossWeights(**{name: (1.0 if name == term else 0.0) for name in TERM_NAMES})
    out = total_loss(t.images, t.K, pred, LossConfig(epipolar_min_points=10**9), weights,
                     use_dynamic_mask=True, generator=torch.Generator().manual_seed(0))
    assert set(out.terms) == {term}
    out.total.backward()
    reached = {name for name in ("depth", "pose", "flow")
               if any(p.grad is not None and float(p.grad.abs().sum()) > 0
                      for p in getattr(model, name).parameters())}
    assert reached == GRADIENT_REACH[term]


@pytest.mark.parametrize("detach, reach", [("none", {"depth", "pose", "flow"}), ("rigid", {"flow"}),
                                           ("flow", {"depth", "pose"})])
def test_depth_flow_consistency_detach_switch_picks_who_learns(small_setup, detach, reach):
    t, model = small_setup
    model.zero_grad(set_to_none=True)
    pred = model(torch.stack(t.images, 1))
    weights = LossWeights(**{name: (1.0 if name == "depth_flow_consistency" else 0.0) for name in TERM_NAMES})
    out = total_loss(t.images, t.K, pred, LossConfig(depth_flow_consistency_detach=detach), weights)
    out.total.backward()
    reached = {name for name in ("depth", "pose", "flow")
               if any(p.grad is not None and float(p.grad.abs().sum()) > 0 for p in getattr(model, name).parameters())}
    assert reached == reach


def test_paper_depth_flow_consistency_pays_for_shrinking_the_motion_and_the_relative_one_does_not(truth):
    """The collapse of the joint stages (config.py): |F_net − F_rig| in px is of degree 1 in the
    motion — shrinking both flows by c shrinks it by c, so zero motion wins — while the relative
    form is of degree 0 (up to its eps) and is the same for a slow and a fast camera."""
    mask = static_visible(truth)
    rigid = rigid_flow(truth.depth[1] * 1.2, truth.K, truth.pose_fwd)  # a depth 20 % off: they disagree
    flow = truth.flow_fwd

    def loss(form, c):
        return float(masked_mean(depth_flow_consistency_error(c * flow, c * rigid, form, eps=1e-6), mask))

    assert loss("paper", 0.25) == pytest.approx(0.25 * loss("paper", 1.0), rel=1e-4)
    assert loss("relative", 0.25) == pytest.approx(loss("relative", 1.0), rel=1e-3)
    assert 0.0 < loss("relative", 1.0) < 1.0
    assert LossConfig().depth_flow_consistency_form == "relative" and LossConfig().depth_flow_consistency_detach == "flow"


def test_depth_terms_take_their_occlusion_mask_from_the_flow_errors(truth):
    """A PoseNet answering one motion for both neighbours (right for t−1, reversed for t+1): with
    M_o from its own errors the wrong direction is hidden and costs little; with M_o from the
    flow's errors (the default) both directions are scored and the wrong one costs."""
    stage1 = LossWeights()
    pred = truth_predictions(truth)
    assert LossConfig().depth_occlusion_from == "flow"
    out = total_loss(truth.images, truth.K, pred, LossConfig(), stage1, use_dynamic_mask=False)
    for d in ("bwd", "fwd"):
        assert torch.equal(out.masks[f"occlusion_dp_{d}"], out.masks[f"occlusion_flow_{d}"])
    own = total_loss(truth.images, truth.K, pred, LossConfig(depth_occlusion_from="depth"), stage1,
                     use_dynamic_mask=False)
    assert not torch.equal(own.masks["occlusion_dp_fwd"], own.masks["occlusion_flow_fwd"])

    constant = truth_predictions(truth, pose_fwd=truth.pose_bwd.clone())
    photometric = {}
    for source in ("depth", "flow"):
        cfg = LossConfig(depth_occlusion_from=source)
        right = total_loss(truth.images, truth.K, pred, cfg, stage1, use_dynamic_mask=False)
        wrong = total_loss(truth.images, truth.K, constant, cfg, stage1, use_dynamic_mask=False)
        photometric[source] = (float(right.terms["photometric_depth"]), float(wrong.terms["photometric_depth"]))
    print("photometric_depth (GT poses, constant motion):", photometric)
    own_right, own_wrong = photometric["depth"]
    flow_right, flow_wrong = photometric["flow"]
    assert flow_wrong - flow_right > 3 * (own_wrong - own_right)
    with pytest.raises(Exception, match="depth_occlusion_from"):
        LossConfig(depth_occlusion_from="pose")


# --- the total loss's structure: which input each term reads, λ, masks -------------------------

@pytest.fixture(scope="module")
def small_truth():
    return render_truth(index=8, width=128, height=64, num_frames=12)


def _perturbed(t, part):
    """GT predictions with one part wrong: the current depth, the poses or the flows."""
    g = torch.Generator().manual_seed(9)
    pred = truth_predictions(t)
    if part == "depth":
        pred.depth_cur = [d * (1 + 0.2 * torch.rand(d.shape, generator=g)) for d in pred.depth_cur]
    elif part == "pose":
        pred.pose_bwd, pred.pose_fwd = rotated(pred.pose_bwd, 1.0), rotated(pred.pose_fwd, -1.0)
    elif part == "flow":
        pred.flow_bwd = [f + torch.randn(f.shape, generator=g) for f in pred.flow_bwd]
        pred.flow_fwd = [f + torch.randn(f.shape, generator=g) for f in pred.flow_fwd]
    return pred


READS = {  # term → the predictions it depends on (M_o from each framework's own errors, no M_d)
    "photometric_depth": {"depth", "pose"},
    "photometric_flow": {"flow"},
    "depth_consistency": {"depth", "pose"},
    "flow_consistency": {"flow"},
    "depth_flow_consistency": {"depth", "pose", "flow"},
    "smooth_depth": {"depth"},
    "smooth_flow": {"flow"},
    "epipolar": {"pose", "flow"},
}


@pytest.mark.parametrize("part", ["depth", "pose", "flow"])
def test_each_term_reacts_to_the_predictions_it_reads_and_to_no_other(small_truth, part):
    cfg = LossConfig(depth_occlusion_from="depth", depth_flow_consistency_detach="none")

    def run(pred):
        return total_loss(small_truth.images, small_truth.K, pred, cfg, ALL_ON, use_dynamic_mask=False,
                          generator=torch.Generator().manual_seed(0)).terms
    gt, wrong = run(truth_predictions(small_truth)), run(_perturbed(small_truth, part))
    assert set(gt) == set(wrong) == set(TERM_NAMES)
    for name in TERM_NAMES:
        changed = abs(float(wrong[name]) - float(gt[name])) > 1e-6 * max(abs(float(gt[name])), 1e-6)
        assert changed == (part in READS[name]), (name, float(gt[name]), float(wrong[name]))
        if changed and name != "epipolar":  # the wrong prediction costs more
            assert float(wrong[name]) > float(gt[name]), name


def test_total_is_the_weighted_sum_and_a_zero_weight_term_is_absent_not_zero(small_truth):
    pred = truth_predictions(small_truth)
    g = lambda: torch.Generator().manual_seed(0)  # noqa: E731
    full = total_loss(small_truth.images, small_truth.K, pred, LossConfig(), ALL_ON, generator=g())
    assert float(full.total) == pytest.approx(sum(getattr(ALL_ON, k) * float(v) for k, v in full.terms.items()),
                                              rel=1e-6)
    for name in TERM_NAMES:
        without = dataclasses.replace(ALL_ON, **{name: 0.0})
        out = total_loss(small_truth.images, small_truth.K, pred, LossConfig(), without, generator=g())
        assert name not in out.terms and set(out.terms) == set(TERM_NAMES) - {name}
        for other, value in out.terms.items():  # the others are not affected by one λ
            assert float(value) == pytest.approx(float(full.terms[other]), rel=1e-6, abs=1e-9), (name, other)
        assert float(out.total) == pytest.approx(float(full.total) - getattr(ALL_ON, name) * float(full.terms[name]),
                                                 rel=1e-5, abs=1e-7), name
        # Twice the λ: the term itself unchanged, counted twice.
        doubled = dataclasses.replace(ALL_ON, **{name: 2 * getattr(ALL_ON, name)})
        twice = total_loss(small_truth.images, small_truth.K, pred, LossConfig(), doubled, generator=g())
        assert float(twice.terms[name]) == pytest.approx(float(full.terms[name]), rel=1e-6)
        assert float(twice.total) == pytest.approx(float(full.total) + getattr(ALL_ON, name) * float(full.terms[name]),
                                                   rel=1e-5, abs=1e-7), name


def test_nothing_computed_gives_a_zero_total_and_no_terms(small_truth):
    none = LossWeights.from_value([0.0] * 8)
    out = total_loss(small_truth.images, small_truth.K, truth_predictions(small_truth), LossConfig(), none)
    assert out.terms == {} and float(out.total) == 0.0
    assert set(out.masks) == {f"{m}_{d}" for m in ("valid_dp", "valid_flow", "occlusion_dp", "occlusion_flow", "static")
                              for d in ("bwd", "fwd")}


def _finest_maps(t, pred):
    """Per-pixel errors of the finest scale from the equations (both directions), ``B×1×H×W`` each."""
    grid_maps = {}
    for d, src, depth_src, pose, flow in (("bwd", t.images[0], pred.depth_prev[0], pred.pose_bwd, pred.flow_bwd[0]),
                                          ("fwd", t.images[2], pred.depth_next[0], pred.pose_fwd, pred.flow_fwd[0])):
        pix, z = reproject(pred.depth_cur[0], t.K, pose)
        warped_dp, _ = sample_at(src, pix)
        warped_f, _ = warp_with_flow(src, flow)
        sampled, _ = sample_at(depth_src, pix)
        rigid = rigid_flow(pred.depth_cur[0], t.K, pose)
        grid_maps[d] = {"photometric_depth": photometric_error(warped_dp, t.images[1]),
                        "photometric_flow": photometric_error(warped_f, t.images[1]),
                        "depth_consistency": depth_consistency_error(sampled, z.clamp_min(1e-3)),
                        "depth_flow_consistency": depth_flow_consistency_error(flow, rigid, "relative")}
    return grid_maps


@pytest.mark.parametrize("occlusion_mask_flow", [True, False])
def test_each_term_is_the_mean_under_its_masks_of_the_equation(small_truth, occlusion_mask_flow):
    """At one scale: L_ph^d and L_c^d under M_v M_o M_d, L_ph^f under M_v M_o (M_v alone when
    switched off), L_c^df under both M_v, the flow's M_o and M_d; the masks are those exported."""
    t = small_truth
    pred = _perturbed(t, "depth")  # not the truth: the masks keep a mixture
    cfg = LossConfig(num_scales=1, occlusion_mask_flow=occlusion_mask_flow)
    out = total_loss(t.images, t.K, pred, cfg, ALL_ON, generator=torch.Generator().manual_seed(0))
    m = out.masks
    assert float(m["static_fwd"].mean()) < 0.99 and float(m["valid_dp_fwd"].mean()) < 1.0  # masks do mask
    maps = _finest_maps(t, pred)
    masks = {
        "photometric_depth": {d: m[f"valid_dp_{d}"] * m[f"occlusion_dp_{d}"] * m[f"static_{d}"] for d in maps},
        "photometric_flow": {d: m[f"valid_flow_{d}"] * (m[f"occlusion_flow_{d}"] if occlusion_mask_flow else 1.0)
                             for d in maps},
        "depth_flow_consistency": {d: m[f"valid_dp_{d}"] * m[f"valid_flow_{d}"] * m[f"occlusion_flow_{d}"]
                                   * m[f"static_{d}"] for d in maps},
    }
    masks["depth_consistency"] = masks["photometric_depth"]
    for name, by_dir in masks.items():
        expected = masked_mean(torch.cat([maps["bwd"][name], maps["fwd"][name]], 1),
                               torch.cat([by_dir["bwd"], by_dir["fwd"]], 1))
        unmasked = torch.cat([maps["bwd"][name], maps["fwd"][name]], 1).mean()
        assert float(out.terms[name]) == pytest.approx(float(expected), rel=1e-5), name
        assert float(out.terms[name]) != pytest.approx(float(unmasked), rel=1e-3), name
    fc = flow_direction_consistency_error(pred.flow_fwd[0], pred.flow_bwd[0])
    assert float(out.terms["flow_consistency"]) == pytest.approx(
        float(masked_mean(fc, m["static_bwd"] * m["static_fwd"])), rel=1e-5)
    assert out.stats["keep_depth"] == pytest.approx(float(torch.cat(list(masks["photometric_depth"].values())).mean()))
    assert out.stats["keep_flow"] == pytest.approx(float(torch.cat(list(masks["photometric_flow"].values())).mean()))


def test_total_loss_rejects_malformed_inputs_as_a_programmer_error(small_truth):
    t = small_truth
    pred = truth_predictions(t)
    with pytest.raises(ValueError, match="triplet"):
        total_loss(t.images[:2], t.K, pred, LossConfig(), ALL_ON)
    with pytest.raises(ValueError, match="B×3×H×W"):
        total_loss((t.images[0], t.images[1][:, :1], t.images[2]), t.K, pred, LossConfig(), ALL_ON)
    pred.depth_cur = pred.depth_cur[:2]
    with pytest.raises(ValueError, match="4 scales"):
        total_loss(t.images, t.K, pred, LossConfig(), ALL_ON)
