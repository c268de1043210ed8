"""The three networks: shapes and scales at KITTI-like sizes, conventions, gradients, determinism,
and the config factory. (No trained weights exist, so behaviour is checked structurally and against
independent computations, not against accuracy.)"""

import dataclasses
import io
import warnings

import numpy as np
import pytest
import torch
import yaml

import jointgeo
from jointgeo import factory
from jointgeo.geometry import pose_mat_to_vec, pose_vec_to_mat, resize_flow
from jointgeo.nets import DepthNetConfig, FlowNetConfig, PoseNetConfig, disp_to_depth
from jointgeo.nets.correlation import cost_volume, cost_volume_blocked, cost_volume_per_displacement
from jointgeo.nets.resnet_encoder import BasicBlock
from vo_core.errors import InputError

SIZES = [(416, 128), pytest.param(640, 192, marks=pytest.mark.slow), (832, 256)]


@pytest.fixture(scope="module")
def nets():
    torch.manual_seed(0)
    return {"depth": jointgeo.DepthNet().eval(), "pose": jointgeo.PoseNet().eval(),
            "pose_plain": jointgeo.PoseNet(attention=False).eval(),
            "flow": jointgeo.FlowNet().eval(), "flow_lite": jointgeo.FlowNet(lite=True).eval()}


def _images(n, w, h, b=1, seed=0):
    g = torch.Generator().manual_seed(seed)
    return [torch.rand(b, 3, h, w, generator=g) for _ in range(n)]


def _assert_rigid(T):
    R = T[:, :3, :3]
    np.testing.assert_allclose((R @ R.transpose(1, 2)).numpy(), np.eye(3)[None].repeat(len(T), 0),
                               atol=1e-5)
    np.testing.assert_allclose(T[:, 3].numpy(), [[0, 0, 0, 1]] * len(T), atol=0)
    assert torch.all(torch.det(R) > 0)


# ---------------------------------------------------------------- shapes and scales

@pytest.mark.parametrize("w,h", SIZES)
def test_depth_net_gives_four_depths_finest_first_within_range(nets, w, h):
    (img,) = _images(1, w, h)
    with torch.no_grad():
        depths = nets["depth"](img)
    assert [tuple(d.shape) for d in depths] == [(1, 1, h // s, w // s) for s in jointgeo.DepthNet.scales]
    cfg = nets["depth"].config
    for d in depths:
        assert torch.isfinite(d).all() and d.min() > cfg.min_depth and d.max() < cfg.max_depth


@pytest.mark.parametrize("w,h", [(416, 128), (640, 192), (832, 256)])
@pytest.mark.parametrize("which", ["pose", "pose_plain"])
def test_pose_net_gives_two_rigid_motions_at_any_resolution(nets, which, w, h):
    prev, cur, nxt = _images(3, w, h)
    with torch.no_grad():
        T_back, T_fwd = nets[which](prev, cur, nxt)
    for T in (T_back, T_fwd):
        assert T.shape == (1, 4, 4)
        _assert_rigid(T)


@pytest.mark.parametrize("w,h", SIZES)
def test_flow_net_gives_flows_at_five_scales_finest_first(nets, w, h):
    img1, img2 = _images(2, w, h)
    with torch.no_grad():
        flows = nets["flow"](img1, img2)
    expected = [(1, 2, -(-h // s), -(-w // s)) for s in jointgeo.FlowNet.scales]
    assert [tuple(f.shape) for f in flows] == expected
    # the full-resolution output is the refined 1/4 flow upsampled, in pixels of H×W (×4 values)
    np.testing.assert_allclose(flows[0].numpy(), resize_flow(flows[1], (h, w)).numpy(), atol=1e-5)
    assert all(torch.isfinite(f).all() for f in flows)


@pytest.mark.parametrize("w,h", [(416, 128), pytest.param(832, 256, marks=pytest.mark.slow)])
def test_lite_flow_net_has_the_same_outputs_and_fewer_parameters(nets, w, h):
    img1, img2 = _images(2, w, h)
    with torch.no_grad():
        flows = nets["flow_lite"](img1, img2)
    assert [tuple(f.shape) for f in flows] == [(1, 2, -(-h // s), -(-w // s))
                                               for s in jointgeo.FlowNet.scales]
    count = lambda m: sum(p.numel() for p in m.parameters())  # noqa: E731
    assert count(nets["flow_lite"]) < 0.6 * count(nets["flow"])


def test_sizes_not_divisible_by_the_network_strides_work(nets):
    # e.g. a dashcam frame resized to 330×100: outputs keep the documented ⌈H/s⌉×⌈W/s⌉ sizes
    w, h = 330, 100
    img1, img2, img3 = _images(3, w, h)
    with torch.no_grad():
        depths = nets["depth"](img1)
        flows = nets["flow_lite"](img1, img2)
        T_b, T_f = nets["pose"](img1, img2, img3)
    assert [tuple(d.shape[-2:]) for d in depths] == [(-(-h // s), -(-w // s)) for s in (1, 2, 4, 8)]
    assert [tuple(f.shape[-2:]) for f in flows] == [(-(-h // s), -(-w // s)) for s in (1, 4, 8, 16, 32)]
    _assert_rigid(T_f)


def test_parameter_counts_are_those_of_the_architectures(nets):
    count = lambda m: sum(p.numel() for p in m.parameters())  # noqa: E731
    assert 14.0e6 < count(nets["depth"]) < 14.6e6                  # ResNet18 (11.2 M) + DispNet decoder
    assert 1.55e6 < count(nets["pose_plain"]) < 1.62e6            # SfMLearner on pairs
    assert count(nets["pose"]) > count(nets["pose_plain"]) + 0.5e6  # + the attention module
    assert 3e6 < count(nets["flow"]) < 12e6                       # PWC-Net ~ 9 M


# ---------------------------------------------------------------- conventions and components

def test_disp_to_depth_maps_the_sigmoid_range_onto_the_depth_range():
    s = torch.tensor([0.0, 0.5, 1.0])
    disp, depth = disp_to_depth(s, 0.1, 100.0)
    np.testing.assert_allclose(depth[[0, 2]].numpy(), [100.0, 0.1], rtol=1e-6)
    np.testing.assert_allclose((disp * depth).numpy(), 1.0, rtol=1e-6)
    assert depth[1].item() == pytest.approx(1.0 / (0.01 + 0.5 * 9.99))


def test_untrained_depth_is_nearly_constant():
    # The disparity heads start near zero (see depth_decoder.py): a coherent initial depth, not noise.
    torch.manual_seed(0)
    with torch.no_grad():
        sig = jointgeo.DepthNet().eval().sigmoid_disparities(torch.rand(2, 3, 64, 208))
    for s in sig:  # (Kaiming-initialised heads: std 0.29)
        assert abs(float(s.mean()) - 0.5) < 0.03 and float(s.std()) < 0.01


def test_residual_blocks_start_as_identity():
    # zero-γ on each block's last BN: at init a block passes (non-negative) input through unchanged
    block = jointgeo.DepthNet().encoder.layer3[1].eval()
    x = torch.rand(1, 256, 4, 6)
    assert torch.equal(block(x), x)
    assert all(torch.count_nonzero(m.bn2.weight) == 0 for m in jointgeo.DepthNet().modules()
               if isinstance(m, BasicBlock))


def test_pairwise_pose_is_the_triplet_with_both_pairs_equal(nets):
    a, b, c = _images(3, 416, 128, b=2)
    net = nets["pose"]
    with torch.no_grad():
        _perturb_attention(net)
        T_ab = net.pairwise(a, b)
        vec = net.motion_vectors([(a, b), (a, b)])  # attention over two equal tokens = one token
        T_back, T_fwd = net(a, b, c)
        vec_triplet = net.motion_vectors([(a, b), (b, c)])
    _assert_rigid(T_ab)
    np.testing.assert_allclose(T_ab.numpy(), pose_vec_to_mat(vec[:, 0]).numpy(), atol=1e-6)
    np.testing.assert_allclose(T_ab.numpy(), pose_vec_to_mat(vec[:, 1]).numpy(), atol=1e-6)
    # The triplet runs the pairs in temporal order and inverts the backward one: T_b_a = inv(T_a_b).
    np.testing.assert_allclose((T_back @ pose_vec_to_mat(vec_triplet[:, 0])).numpy(),
                               np.eye(4)[None].repeat(2, 0), atol=1e-5)
    np.testing.assert_allclose(T_fwd.numpy(), pose_vec_to_mat(vec_triplet[:, 1]).numpy(), atol=1e-6)


def _perturb_attention(net):
    """Give the zero-initialised last attention conv weights, as after some training."""
    g = torch.Generator().manual_seed(3)
    last = net.attention.convs[-1]
    last.weight.copy_(0.05 * torch.randn(last.weight.shape, generator=g))


def test_attention_starts_neutral_then_corrects_with_convex_weights():
    torch.manual_seed(1)
    net = jointgeo.PoseNet().eval()
    plain = jointgeo.PoseNet(attention=False).eval()
    plain.load_state_dict(net.state_dict(), strict=False)  # same encoder and base head
    prev, cur, nxt = _images(3, 416, 128, b=2, seed=4)
    with torch.no_grad():
        for T_att, T_plain in zip(net(prev, cur, nxt), plain(prev, cur, nxt)):
            assert torch.equal(T_att, T_plain)  # zero-initialised last conv: correction is exactly 0
        _perturb_attention(net)
        changed = net(prev, cur, nxt)
        base = net.config.output_scale * net.pose_head(
            net.encoder(torch.cat([_norm(cur), _norm(nxt)], 1))).mean((2, 3))
        maps = net.encoder(torch.cat([torch.cat([_norm(cur), _norm(prev)], 1),
                                      torch.cat([_norm(cur), _norm(nxt)], 1)], 0))
        A, _ = net.attention.attention_weights(maps.reshape(2, 2, *maps.shape[1:]).transpose(0, 1))
    assert not torch.allclose(changed[1], plain(prev, cur, nxt)[1])
    # forward = exp(base + correction): log of the output minus the base is the scaled correction
    corr = pose_mat_to_vec(changed[1]) - base
    assert corr.abs().max() > 1e-6
    assert A.shape == (2, 2, 2)
    np.testing.assert_allclose(A.sum(-1).numpy(), 1.0, atol=1e-6)


def _norm(x):
    return jointgeo.nets.normalize_image(x)


@pytest.mark.parametrize("form", ["per_displacement", "blocked_4", "blocked_16", "blocked_1"])
def test_cost_volume_matches_a_direct_loop(form):
    """Both forms, the blocked one with blocks that split the 9 columns (4: two and a remainder), hold them
    all (16) and are narrower than the window's reach (1, widened to 2r)."""
    g = torch.Generator().manual_seed(5)
    f1 = torch.randn(2, 5, 7, 9, generator=g, dtype=torch.float64)
    f2 = torch.randn(2, 5, 7, 9, generator=g, dtype=torch.float64)
    r = 2
    if form == "per_displacement":
        cv = cost_volume_per_displacement(f1, f2, r)
    else:
        cv = cost_volume_blocked(f1, f2, r, block=int(form.split("_")[1]))
    assert cv.shape == (2, 25, 7, 9)
    for dy in range(-r, r + 1):
        for dx in range(-r, r + 1):
            expected = torch.zeros(2, 7, 9, dtype=torch.float64)
            for y in range(7):
                for x in range(9):
                    if 0 <= y + dy < 7 and 0 <= x + dx < 9:
                        expected[:, y, x] = (f1[:, :, y, x] * f2[:, :, y + dy, x + dx]).mean(1)
            np.testing.assert_allclose(cv[:, (dy + r) * (2 * r + 1) + dx + r].numpy(), expected.numpy(),
                                       atol=1e-12)


def test_cost_volume_gradients_agree_between_forms():
    g = torch.Generator().manual_seed(6)
    f1 = torch.randn(1, 8, 6, 21, generator=g, dtype=torch.float64)
    f2 = torch.randn(1, 8, 6, 21, generator=g, dtype=torch.float64)
    weight = torch.randn(1, 81, 6, 21, generator=g, dtype=torch.float64)
    grads = []
    for form in (cost_volume_per_displacement, cost_volume):
        a, b = f1.clone().requires_grad_(), f2.clone().requires_grad_()
        (form(a, b) * weight).sum().backward()
        grads.append((a.grad, b.grad))
    (ga, gb), (ha, hb) = grads
    torch.testing.assert_close(ga, ha, rtol=0, atol=1e-12)
    torch.testing.assert_close(gb, hb, rtol=0, atol=1e-12)


def test_the_onnx_export_builds_the_blocked_cost_volume():
    onnx = pytest.importorskip("onnx")

    class Volume(torch.nn.Module):
        def forward(self, a, b):
            return cost_volume(a, b)

    f1, f2 = torch.randn(1, 4, 5, 20), torch.randn(1, 4, 5, 20)
    buffer = io.BytesIO()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(Volume(), (f1, f2), buffer, dynamo=False, opset_version=18)
    ops = [node.op_type for node in onnx.load_from_string(buffer.getvalue()).graph.node]
    assert ops.count("MatMul") == 9 and "ReduceMean" not in ops  # one product per row offset, no 81 means


def test_bidirectional_flow_equals_two_calls_of_the_same_network(nets):
    img1, img2 = _images(2, 416, 128, seed=6)
    net = nets["flow_lite"]
    with torch.no_grad():
        fwd, bwd = net.bidirectional(img1, img2)
        fwd1, bwd1 = net(img1, img2), net(img2, img1)
    for a, b in zip(fwd + bwd, fwd1 + bwd1):
        # float32 convolutions pick batch-size-dependent kernels: equal to ~1e-5 relative
        np.testing.assert_allclose(a.numpy(), b.numpy(), atol=1e-4 * b.abs().max().item())
    assert not torch.allclose(fwd[0], bwd[0])


def test_flow_decoded_to_a_coarser_level_is_that_level_of_the_full_pass(nets):
    """``finest_level=3`` stops the coarse-to-fine pass early: its flow is the full pass's level-3 flow
    (levels 6 … 3 do not depend on what follows), upsampled; the context network is not run."""
    img1, img2 = _images(2, 416, 128, seed=7)
    net = nets["flow_lite"]
    with torch.no_grad():
        pyr1, pyr2 = net.features(img1), net.features(img2)
        full = net.decode(pyr1, pyr2, (128, 416))
        early = net.decode(pyr1, pyr2, (128, 416), finest_level=3)
    assert len(full) == 5 and len(early) == 4
    for a, b in zip(early[1:], full[2:]):  # levels 3, 4, 5
        np.testing.assert_array_equal(a.numpy(), b.numpy())
    np.testing.assert_allclose(early[0].numpy(), resize_flow(full[2], (128, 416)).numpy(), atol=1e-6)
    assert early[0].shape == full[0].shape and not torch.allclose(early[0], full[0])
    with pytest.raises(ValueError, match="finest_level 1"):
        net.decode(pyr1, pyr2, (128, 416), finest_level=1)


# ---------------------------------------------------------------- training-relevant behaviour

def _loss(name, net, imgs):
    if name == "depth":
        return sum(d.mean() for d in net(imgs[0]))
    if name == "pose":
        T_b, T_f = net(*imgs[:3])
        return (T_b[:, :3] ** 2).sum() + T_f[:, :3].sum()
    return sum(f.abs().mean() for f in net(imgs[0], imgs[1]))


@pytest.mark.parametrize("name,make", [
    ("depth", lambda: jointgeo.DepthNet()),
    ("pose", lambda: jointgeo.PoseNet()),
    ("flow", lambda: jointgeo.FlowNet(lite=True)),
    pytest.param("flow", lambda: jointgeo.FlowNet(), marks=pytest.mark.slow, id="flow-full"),
])
def test_gradients_reach_every_parameter(name, make):
    torch.manual_seed(2)
    net = make().train()
    imgs = _images(3, 128, 64, b=2, seed=7)
    # Zero-initialised parameters (the last BN γ of residual blocks, the last attention conv) block
    # the gradient of the layers before them at step 0 by design; one SGD step opens them.
    opt = torch.optim.SGD(net.parameters(), lr=1e-2)
    _loss(name, net, imgs).backward()
    opt.step()
    opt.zero_grad()
    _loss(name, net, imgs).backward()
    dead = [n for n, p in net.named_parameters()
            if p.grad is None or not torch.isfinite(p.grad).all() or p.grad.abs().max() == 0]
    assert dead == []


@pytest.mark.parametrize("which", ["depth", "pose", "flow_lite"])
def test_eval_forward_is_deterministic(nets, which):
    imgs = _images(3, 416, 128, seed=8)
    net = nets[which]
    args = imgs[:1] if which == "depth" else imgs if which == "pose" else imgs[:2]
    with torch.no_grad():
        a, b = net(*args), net(*args)
    for x, y in zip(a, b):
        assert torch.equal(x, y)


# ---------------------------------------------------------------- factory and configs

def test_default_yaml_mirrors_the_dataclass_defaults(repo_root):
    cfg = yaml.safe_load((repo_root / "configs/model/default.yaml").read_text())
    for section, cls in [("depth", DepthNetConfig), ("pose", PoseNetConfig), ("flow", FlowNetConfig)]:
        from_yaml = factory.config_from_dict(cls, cfg[section], section)
        assert from_yaml == cls(), section
        assert set(cfg[section]) == {f.name for f in dataclasses.fields(cls)}, section


def test_factory_builds_the_presets():
    nets = jointgeo.build_networks("lite")
    assert nets["flow"].config.lite and nets["pose"].config.attention_dim == 64
    assert isinstance(nets["depth"], jointgeo.DepthNet)
    net = jointgeo.build_pose_net({"attention": False})
    assert net.attention is None
    assert jointgeo.build_flow_net(None).config == FlowNetConfig()


@pytest.mark.parametrize("call,match", [
    (lambda: jointgeo.build_depth_net({"max_dpeth": 80}), "unknown key"),
    (lambda: jointgeo.build_depth_net({"min_depth": 5, "max_depth": 1}), "depth range"),
    (lambda: jointgeo.build_pose_net({"attention_dim": 100}), "multiple"),
    (lambda: jointgeo.build_flow_net({"search_range": 0}), "search_range"),
    (lambda: jointgeo.load_model_config("huge"), "not found"),
])
def test_bad_model_config_raises_input_error(call, match):
    with pytest.raises(InputError, match=match) as err:
        call()
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("call,match", [
    (lambda: jointgeo.nets.attention.MotionAttention(256, (2, 4), dim=100), "multiple"),
    (lambda: jointgeo.nets.attention.MotionAttention(8, (2, 2), dim=16)(torch.zeros(1, 8, 4, 4)), "B×N×C×h×w"),
    (lambda: jointgeo.nets.normalize_image(torch.zeros(1, 1, 8, 8)), "B×3×H×W"),
    (lambda: jointgeo.nets.normalize_image(np.zeros((1, 3, 8, 8))), "torch.Tensor"),
    (lambda: jointgeo.DepthNet()(torch.zeros(3, 64, 64)), "B×3×H×W"),
    (lambda: jointgeo.FlowNet(lite=True)(torch.zeros(1, 3, 64, 64), torch.zeros(1, 3, 64, 96)), "differ in shape"),
    (lambda: jointgeo.PoseNet().pairwise(torch.zeros(1, 3, 64, 64), torch.zeros(2, 3, 64, 64)), "differ in shape"),
])
def test_a_wrong_shape_or_argument_from_code_is_a_programmer_error(call, match):
    """What code passes the networks (a tensor, a module argument) is not the user's input: a
    ValueError/TypeError, never the InputError that the CLIs report as the user's mistake (exit 2)."""
    with pytest.raises((ValueError, TypeError), match=match) as err:
        call()
    assert not isinstance(err.value, InputError)


def test_pose_config_checks_the_attention_grid_only_with_attention():
    with pytest.raises(InputError, match="multiple"):
        PoseNetConfig(attention_dim=100)
    assert PoseNetConfig(attention=False, attention_dim=100).attention_dim == 100
    assert jointgeo.PoseNet(attention=False, attention_dim=100).attention is None
