"""jointgeo.geometry against closed forms, an independent numpy path (vo_core.pose) and OpenCV.

Synthetic-world checks (exact GT depth, pose and flow) are at the end of the module.
"""

import numpy as np
import pytest
import torch

from jointgeo import geometry as G
from vo_core import pose as P
from vo_core.camera import Camera
from vo_core.errors import InputError

H, W = 48, 64
K_NP = np.array([[60.0, 0.0, 31.7], [0.0, 58.0, 23.2], [0.0, 0.0, 1.0]])


def _k(dtype=torch.float64):
    return torch.tensor(K_NP, dtype=dtype)


def _random_depth(seed=0, lo=3.0, hi=30.0, b=1, dtype=torch.float64):
    g = torch.Generator().manual_seed(seed)
    return (lo + (hi - lo) * torch.rand(b, 1, H, W, generator=g, dtype=dtype))


def _pose(t, w):
    return torch.from_numpy(P.pose_from_vector(np.r_[t, w]))[None]


def _numpy_rigid_flow(depth, K, T_world_ref, T_world_other):
    """Independent path: world points from the reference camera, projected into the other camera."""
    v, u = np.mgrid[0:depth.shape[0], 0:depth.shape[1]].astype(np.float64)
    rays = np.linalg.inv(K) @ np.stack([u.ravel(), v.ravel(), np.ones(u.size)])
    X_ref = rays * depth.ravel()
    X_world = T_world_ref[:3, :3] @ X_ref + T_world_ref[:3, 3:]
    T_other_world = P.invert(T_world_other)
    X_other = T_other_world[:3, :3] @ X_world + T_other_world[:3, 3:]
    p = K @ X_other
    p = p[:2] / p[2]
    return np.stack([p[0] - u.ravel(), p[1] - v.ravel()]).reshape(2, *depth.shape)


# ---------------------------------------------------------------- so(3) / SE(3)

def test_so3_exp_matches_numpy_rodrigues_including_tiny_and_large_angles():
    rng = np.random.default_rng(1)
    axes = rng.normal(size=(6, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = np.array([0.0, 1e-9, 1e-4, 0.3, 2.0, np.pi - 1e-6])
    w = axes * angles[:, None]
    R = G.so3_exp(torch.from_numpy(w)).numpy()
    for i in range(len(w)):
        np.testing.assert_allclose(R[i], P.so3_exp(w[i]), atol=1e-12)
        np.testing.assert_allclose(R[i] @ R[i].T, np.eye(3), atol=1e-12)


def test_so3_log_inverts_exp_and_is_robust_near_pi():
    rng = np.random.default_rng(2)
    axes = rng.normal(size=(8, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = np.array([0.0, 1e-7, 1e-3 * 0.5, 0.1, 1.5, 3.0, np.pi - 5e-3, np.pi - 1e-7])
    w = torch.from_numpy(axes * angles[:, None])
    # float64: the vector itself comes back at every angle; 1e-7 from π the antisymmetric part that
    # gives the axis its sign (2 sin θ ≈ 2e-7) is still nine orders above float64's rounding.
    w_back = G.so3_log(G.so3_exp(w))
    np.testing.assert_allclose(w_back.numpy(), w.numpy(), atol=1e-9)
    # float32 stores R to ~6e-8, so within ~1e-6 of π the sign of the axis is rounding noise (and
    # π − 1e-7 itself rounds to π ± 1.2e-7): there ±θn are both right answers. What holds on every
    # machine: exp(log R) = R, the angle (folded into [0, π]), and the vector itself away from π.
    w32 = w.float()
    R32 = G.so3_exp(w32)
    back32 = G.so3_log(R32).double()
    np.testing.assert_allclose(G.so3_exp(back32).numpy(), R32.double().numpy(), atol=1e-5)
    theta32 = w32.double().norm(dim=-1)
    folded = torch.minimum(theta32, 2 * np.pi - theta32)
    np.testing.assert_allclose(back32.norm(dim=-1).numpy(), folded.numpy(), atol=2e-5)
    far = angles < np.pi - 1e-3
    np.testing.assert_allclose(back32[far].numpy(), w32[far].double().numpy(), atol=2e-5)
    for i in np.flatnonzero(~far):  # near π: the axis up to sign
        n = back32[i] / back32[i].norm()
        axis = torch.from_numpy(axes[i])
        assert min(float((n - axis).norm()), float((n + axis).norm())) < 1e-3


def test_so3_exp_gradient_is_finite_and_exact_at_zero():
    # dR/dw_k at w = 0 is the generator [e_k]×; the 0/0 of sin θ/θ must not leak into autograd.
    jac = torch.autograd.functional.jacobian(G.so3_exp, torch.zeros(3, dtype=torch.float64))
    for k in range(3):
        np.testing.assert_allclose(jac[..., k].numpy(), P.skew(np.eye(3)[k]), atol=1e-12)
    w = torch.tensor([0.3, -0.2, 0.5], dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(G.so3_exp, (w,))


def test_pose_vector_matrix_inverse_and_compose_match_vo_app_pose():
    rng = np.random.default_rng(3)
    v = rng.normal(size=(4, 6))
    T = G.pose_vec_to_mat(torch.from_numpy(v))
    for i in range(4):
        np.testing.assert_allclose(T[i].numpy(), P.pose_from_vector(v[i]), atol=1e-12)
    np.testing.assert_allclose(G.pose_mat_to_vec(T).numpy()[:, :3], v[:, :3], atol=1e-12)
    np.testing.assert_allclose(G.pose_vec_to_mat(G.pose_mat_to_vec(T)).numpy(), T.numpy(), atol=1e-10)
    np.testing.assert_allclose(G.invert_pose(T).numpy(), P.invert(T.numpy()), atol=1e-12)
    np.testing.assert_allclose(G.compose_poses(T[:2], T[2:]).numpy(),
                               np.stack([P.compose(T[0].numpy(), T[2].numpy()),
                                         P.compose(T[1].numpy(), T[3].numpy())]), atol=1e-12)


# ---------------------------------------------------------------- projection and rigid flow

def test_back_project_and_project_round_trip_with_pixel_centres_at_integers():
    depth = _random_depth()
    pts = G.back_project(depth, _k())
    # pixel (row 5, col 7) is u=7, v=5: X = (u − cx)·d/fx, Y = (v − cy)·d/fy, Z = d
    d = depth[0, 0, 5, 7].item()
    np.testing.assert_allclose(pts[0, :, 5, 7].numpy(),
                               [(7 - 31.7) * d / 60.0, (5 - 23.2) * d / 58.0, d], rtol=1e-12)
    pix, z = G.project(pts, _k())
    np.testing.assert_allclose(pix.numpy(), G.pixel_grid(H, W, dtype=torch.float64).numpy(), atol=1e-9)
    np.testing.assert_allclose(z.numpy(), depth.numpy(), rtol=1e-12)


def test_rigid_flow_of_a_lateral_translation_is_minus_f_t_over_z():
    # Camera "other" sits 0.5 m to the right of the reference: points move left by fx·0.5/Z.
    depth = _random_depth()
    flow = G.rigid_flow(depth, _k(), _pose([0.5, 0, 0], [0, 0, 0]))
    np.testing.assert_allclose(flow[0, 0].numpy(), -60.0 * 0.5 / depth[0, 0].numpy(), atol=1e-9)
    np.testing.assert_allclose(flow[0, 1].numpy(), 0.0, atol=1e-9)


def test_rigid_flow_follows_the_project_pose_convention():
    # T_ref_other = relative_pose(T_world_ref, T_world_other), as PoseNet and vo_app report it.
    rng = np.random.default_rng(4)
    T_world_ref = P.pose_from_vector(rng.normal(scale=[1, 1, 1, 0.2, 0.2, 0.2]))
    T_world_other = T_world_ref @ P.pose_from_vector([0.2, -0.1, 1.0, 0.02, 0.05, -0.01])
    depth = _random_depth(seed=5)
    expected = _numpy_rigid_flow(depth[0, 0].numpy(), K_NP, T_world_ref, T_world_other)
    T_ref_other = torch.from_numpy(P.relative_pose(T_world_ref, T_world_other))[None]
    flow = G.rigid_flow(depth, _k(), T_ref_other)
    np.testing.assert_allclose(flow[0].numpy(), expected, atol=1e-8)
    # float32 in → float32 out, still well under 0.01 px
    flow32 = G.rigid_flow(depth.float(), _k(torch.float32), T_ref_other.float())
    assert flow32.dtype == torch.float32
    assert np.abs(flow32[0].numpy() - expected).max() < 1e-2
    # the depth of the moved point in the other camera
    _, z_other = G.reproject(depth, _k(), T_ref_other)
    X = G.transform_points(G.invert_pose(T_ref_other), G.back_project(depth, _k()))
    np.testing.assert_allclose(z_other.numpy(), X[:, 2:3].numpy(), atol=1e-12)


def test_scale_intrinsics_and_resize_flow_agree_with_the_camera_rescaling_convention():
    K_half = G.scale_intrinsics(_k(), 0.5, 0.5)
    cam = Camera(K_NP, W, H).rescaled(W // 2, H // 2)
    np.testing.assert_allclose(K_half.numpy(), cam.K, atol=1e-12)
    # Constant depth + in-plane rotation + lateral translation gives an affine flow field, which a
    # factor-2 bilinear resize reproduces exactly only if flow, K and resize share one convention.
    T = _pose([0.3, -0.2, 0.0], [0.0, 0.0, 0.05])
    flow_full = G.rigid_flow(torch.full((1, 1, H, W), 8.0, dtype=torch.float64), _k(), T)
    flow_half = G.rigid_flow(torch.full((1, 1, H // 2, W // 2), 8.0, dtype=torch.float64), K_half, T)
    np.testing.assert_allclose(G.resize_flow(flow_full, (H // 2, W // 2)).numpy(), flow_half.numpy(),
                               atol=1e-9)


def test_bad_intrinsics_shape_is_a_programmer_error():
    with pytest.raises(ValueError, match="3×3") as err:
        G.back_project(_random_depth(), torch.eye(4, dtype=torch.float64))
    assert not isinstance(err.value, InputError)  # a library misuse, not the user's input


# ---------------------------------------------------------------- warping

def test_warp_with_flow_reproduces_a_linear_image_exactly_and_flags_out_of_bounds():
    v, u = torch.meshgrid(torch.arange(H, dtype=torch.float64), torch.arange(W, dtype=torch.float64),
                          indexing="ij")
    image_other = (0.01 * u + 0.02 * v + 0.1)[None, None].repeat(1, 3, 1, 1)
    g = torch.Generator().manual_seed(6)
    flow = (torch.rand(1, 2, H, W, generator=g, dtype=torch.float64) - 0.5) * 6.0
    warped, valid = G.warp_with_flow(image_other, flow)
    tu, tv = u + flow[0, 0], v + flow[0, 1]
    inside = (tu >= 0) & (tu <= W - 1) & (tv >= 0) & (tv <= H - 1)
    np.testing.assert_array_equal(valid[0, 0].numpy().astype(bool), inside.numpy())
    expected = 0.01 * tu + 0.02 * tv + 0.1
    np.testing.assert_allclose(warped[0, 1].numpy()[inside.numpy()], expected.numpy()[inside.numpy()],
                               atol=1e-12)
    assert 0 < inside.float().mean() < 1


def test_integer_flow_warp_is_a_shift():
    g = torch.Generator().manual_seed(7)
    img = torch.rand(2, 3, H, W, generator=g)
    flow = torch.zeros(2, 2, H, W)
    flow[:, 0] = 3.0   # I'_ref(u, v) = I_other(u + 3, v − 2)
    flow[:, 1] = -2.0
    warped, valid = G.warp_with_flow(img, flow)
    np.testing.assert_allclose(warped[:, :, 2:, :-3].numpy(), img[:, :, :-2, 3:].numpy(), atol=1e-6)
    assert valid[:, :, 2:, :-3].all() and not valid[:, :, :2].any() and not valid[:, :, :, -3:].any()


# ---------------------------------------------------------------- image ops

def test_ssim_dissimilarity_matches_a_direct_3x3_computation():
    g = torch.Generator().manual_seed(8)
    x = torch.rand(1, 1, 12, 12, generator=g, dtype=torch.float64)
    y = (0.7 * x + 0.2 * torch.rand(1, 1, 12, 12, generator=g, dtype=torch.float64)).clamp(0, 1)
    d = G.ssim_dissimilarity(x, y)
    assert d.shape == x.shape and torch.all((d >= 0) & (d <= 1))
    np.testing.assert_allclose(G.ssim_dissimilarity(x, x).numpy(), 0.0, atol=1e-12)
    np.testing.assert_allclose(d.numpy(), G.ssim_dissimilarity(y, x).numpy(), atol=1e-12)
    px, py = x[0, 0, 4:7, 5:8].numpy(), y[0, 0, 4:7, 5:8].numpy()  # window of pixel (5, 6)
    mx, my = px.mean(), py.mean()
    vx, vy, cxy = px.var(), py.var(), ((px - mx) * (py - my)).mean()
    c1, c2 = 0.01 ** 2, 0.03 ** 2
    ssim = (2 * mx * my + c1) * (2 * cxy + c2) / ((mx ** 2 + my ** 2 + c1) * (vx + vy + c2))
    assert d[0, 0, 5, 6].item() == pytest.approx((1 - ssim) / 2, abs=1e-12)


def test_image_gradients_of_a_quadratic():
    v, u = torch.meshgrid(torch.arange(6.0), torch.arange(7.0), indexing="ij")
    img = (u ** 2 + 3 * u * v + 0.5 * v ** 2)[None, None]
    dx, dy = G.image_gradients(img)
    assert dx.shape == (1, 1, 6, 6) and dy.shape == (1, 1, 5, 7)
    np.testing.assert_allclose(dx[0, 0].numpy(), (2 * u[:, :-1] + 1 + 3 * v[:, :-1]).numpy())
    dxx, dyy, dxy = G.second_order_gradients(img)
    assert dxx.shape == (1, 1, 6, 5) and dyy.shape == (1, 1, 4, 7) and dxy.shape == (1, 1, 5, 6)
    np.testing.assert_allclose(dxx.numpy(), 2.0)
    np.testing.assert_allclose(dyy.numpy(), 1.0)
    np.testing.assert_allclose(dxy.numpy(), 3.0)


# ---------------------------------------------------------------- epipolar geometry

def _correspondences(T_ref_other, depth=None, seed=9):
    depth = _random_depth(seed=seed) if depth is None else depth
    flow = G.rigid_flow(depth, _k(), T_ref_other)
    x_ref = G.pixel_grid(H, W, dtype=torch.float64).reshape(2, -1).T
    x_other = x_ref + flow[0].reshape(2, -1).T
    return x_ref, x_other, flow


MOTION = ([0.1, -0.05, 1.0], [0.01, 0.03, -0.02])  # driving-like: mostly forward


def test_fundamental_from_pose_satisfies_the_epipolar_constraint():
    T = _pose(*MOTION)
    x_ref, x_other, _ = _correspondences(T)
    F = G.fundamental_from_pose(T, _k())
    assert G.sampson_distance(F, x_ref[None], x_other[None]).max() < 1e-9
    assert torch.linalg.matrix_rank(F[0]).item() == 2
    # the order is x_otherᵀ F x_ref: swapping the roles breaks it
    assert G.sampson_distance(F, x_other[None], x_ref[None]).median() > 1e-2


def test_normalized_form_has_unit_norm_and_a_fixed_sign():
    F = G.fundamental_from_pose(_pose(*MOTION), _k())
    Fn = G.normalize_fundamental(F)
    assert Fn.flatten().norm().item() == pytest.approx(1.0)
    np.testing.assert_allclose(G.normalize_fundamental(-3.0 * F).numpy(), Fn.numpy(), atol=1e-12)
    np.testing.assert_allclose(G.normalize_fundamental(-F, reference=F).numpy(), Fn.numpy() *
                               np.sign((Fn * F).sum().item()), atol=1e-12)
    assert G.fundamental_distance(F, -2 * F).item() < 1e-12


def test_eight_point_ransac_recovers_the_pose_fundamental_despite_outliers():
    T = _pose(*MOTION)
    x_ref, x_other, _ = _correspondences(T)
    rng = np.random.default_rng(10)
    x_other = x_other.numpy().copy()
    bad = rng.random(len(x_other)) < 0.2
    x_other[bad] += rng.uniform(-15, 15, size=(bad.sum(), 2))
    est = G.estimate_fundamental(x_ref.numpy(), x_other, threshold_px=0.5)
    assert est.F is not None and est.F.shape == (3, 3)
    F_cal = G.fundamental_from_pose(T, _k())[0]
    assert G.fundamental_distance(torch.from_numpy(est.F), F_cal).item() < 1e-4
    gross = bad & (G.sampson_distance(F_cal[None], x_ref[None], torch.from_numpy(x_other)[None])[0]
                   .numpy() > 2.0)
    assert not est.inliers[gross].any()
    assert est.inliers[~bad].mean() > 0.99


def test_estimate_from_flow_with_a_mask_matches_the_pose_fundamental():
    T = _pose(*MOTION)
    _, _, flow = _correspondences(T)
    mask = torch.zeros(1, 1, H, W)
    mask[..., ::2, :] = 1.0
    F_est, found = G.estimate_fundamental_from_flow(flow.repeat(2, 1, 1, 1), mask.repeat(2, 1, 1, 1),
                                                    max_points=500,
                                                    generator=torch.Generator().manual_seed(0))
    assert found.all() and F_est.shape == (2, 3, 3)
    F_cal = G.fundamental_from_pose(T, _k())
    assert (G.fundamental_distance(F_est, F_cal) < 1e-4).all()
    _, nothing = G.estimate_fundamental_from_flow(flow, torch.zeros(1, 1, H, W))
    assert not nothing.any()


def test_opencv_none_and_stacked_returns_are_handled():
    T = _pose(*MOTION)
    x_ref, x_other, _ = _correspondences(T)
    x_ref, x_other = x_ref.numpy(), x_other.numpy()
    assert G.estimate_fundamental(x_ref[:5], x_other[:5]).F is None            # too few points
    same = np.tile([[10.0, 10.0]], (20, 1))
    est = G.estimate_fundamental(same, same)                                   # degenerate
    assert est.F is None and est.num_inliers == 0
    # 7-point: OpenCV may stack up to three solutions (9×3); one 3×3 that fits the 7 points comes back
    idx = np.random.default_rng(11).choice(len(x_ref), 7, replace=False)
    est7 = G.estimate_fundamental(x_ref[idx], x_other[idx], method="7point")
    assert est7.F.shape == (3, 3)
    assert G.sampson_distance(torch.from_numpy(est7.F)[None], torch.from_numpy(x_ref[idx])[None],
                              torch.from_numpy(x_other[idx])[None]).max() < 1e-6


def test_stacked_solutions_are_reduced_to_the_one_that_fits():
    T = _pose(*MOTION)
    x_ref, x_other, _ = _correspondences(T)
    F_true = G.fundamental_from_pose(T, _k())[0].numpy()
    F_wrong = G.fundamental_from_pose(_pose([1.0, 0, 0.1], [0, 0.1, 0]), _k())[0].numpy()
    stack = np.concatenate([F_wrong, F_true, 2 * F_wrong.T])
    F = G.select_fundamental(stack, x_ref.numpy(), x_other.numpy())
    np.testing.assert_allclose(F, F_true)


def test_bad_correspondences_are_programmer_errors_not_input_errors():
    # A wrong array shape is a caller's bug, not a user's input: ValueError, never the CLIs' exit 2.
    with pytest.raises(ValueError, match="N×2") as err:
        G.estimate_fundamental(np.zeros((10, 3)), np.zeros((10, 3)))
    assert not isinstance(err.value, InputError)
    with pytest.raises(ValueError, match="differ in length"):
        G.estimate_fundamental(np.zeros((10, 2)), np.zeros((9, 2)))
    with pytest.raises(ValueError, match="method"):
        G.estimate_fundamental(np.zeros((10, 2)), np.zeros((10, 2)), method="5point")


# ---------------------------------------------------------------- on the synthetic world's exact GT

@pytest.fixture(scope="module")
def synthetic_pair():
    """Frames t and t+1 of a seeded drive at 416×128, as float64 torch tensors (B = 1)."""
    from vo_core.synthetic import SyntheticConfig, SyntheticWorld

    world = SyntheticWorld(SyntheticConfig(seed=3, num_frames=8, width=416, height=128))
    t = 4
    f0, f1 = world.render(t), world.render(t + 1)
    to_t = lambda a: torch.from_numpy(np.ascontiguousarray(a)).double()  # noqa: E731
    img = lambda f: to_t(f.image[..., ::-1].transpose(2, 0, 1) / 255.0)[None]  # noqa: E731
    static_t = ~f0.dynamic & ~f0.sky
    return {
        "image_t": img(f0), "image_t1": img(f1),
        "depth_t": to_t(f0.depth)[None, None], "depth_t1": to_t(f1.depth)[None, None],
        "flow_fwd": to_t(f0.flow_fwd.transpose(2, 0, 1))[None],
        "flow_bwd": to_t(f1.flow_bwd.transpose(2, 0, 1))[None],
        # T_t_{t+1}: what PoseNet must output for the pair (t, t+1)
        "T_t_t1": torch.from_numpy(P.relative_pose(f0.T_world_cam, f1.T_world_cam))[None],
        "K": torch.from_numpy(f0.K),
        "static_fwd": torch.from_numpy(static_t & ~f0.occlusion_fwd),
        "static_t": torch.from_numpy(static_t),
        "static_bwd_t1": torch.from_numpy(~f1.dynamic & ~f1.sky & ~f1.occlusion_bwd),
        "dynamic_t": torch.from_numpy(f0.dynamic),
    }


def test_synthetic_rigid_flow_from_gt_depth_and_pose_equals_gt_flow(synthetic_pair):
    s = synthetic_pair
    assert s["static_t"].float().mean() > 0.5 and s["dynamic_t"].any()
    fwd = G.rigid_flow(s["depth_t"], s["K"], s["T_t_t1"])
    err = (fwd - s["flow_fwd"])[0].norm(dim=0)
    assert err[s["static_t"]].max() < 0.05
    # backward: from t+1 into t with T_{t+1}_t = inv(T_t_{t+1})
    bwd = G.rigid_flow(s["depth_t1"], s["K"], G.invert_pose(s["T_t_t1"]))
    err_b = (bwd - s["flow_bwd"])[0].norm(dim=0)
    assert err_b[s["static_bwd_t1"]].max() < 0.05
    # on the moving car the rigid flow must be wrong: that is what the dynamic mask detects
    assert err[s["dynamic_t"]].median() > 0.5


def test_synthetic_inverse_warp_with_gt_flow_reproduces_the_target_on_visible_static_pixels(synthetic_pair):
    s = synthetic_pair
    warped, valid = G.warp_with_flow(s["image_t1"], s["flow_fwd"])
    visible = s["static_fwd"] & (valid[0, 0] > 0)
    assert visible.float().mean() > 0.4
    err = (warped - s["image_t"])[0].abs().mean(dim=0)
    assert err[visible].mean() * 255 < 2.0     # bilinear resampling of a band-limited texture
    assert err[visible].median() * 255 < 1.0
    # and the warp is informative: without the flow the error is many times larger
    assert (s["image_t1"] - s["image_t"])[0].abs().mean(0)[visible].mean() > 4 * err[visible].mean()
    # the photometric term's SSIM agrees: nearly zero where visible
    dssim = G.ssim_dissimilarity(warped, s["image_t"]).mean(1)[0]
    assert dssim[visible].median() < 0.02


def test_synthetic_fundamental_from_gt_pose_and_ransac_from_gt_flow_agree(synthetic_pair):
    s = synthetic_pair
    H_, W_ = s["depth_t"].shape[-2:]
    x_ref = G.pixel_grid(H_, W_, dtype=torch.float64).reshape(2, -1).T
    x_other = x_ref + s["flow_fwd"][0].reshape(2, -1).T
    sel = s["static_fwd"].reshape(-1)
    F_cal = G.fundamental_from_pose(s["T_t_t1"], s["K"])
    res = G.sampson_distance(F_cal, x_ref[sel][None], x_other[sel][None])[0]
    assert res.max() < 1e-3 and res.median() < 1e-4
    alg = G.epipolar_residual(G.normalize_fundamental(F_cal), x_ref[sel][None], x_other[sel][None])
    assert alg.abs().max() < 1e-4
    F_est, found = G.estimate_fundamental_from_flow(s["flow_fwd"], s["static_fwd"][None, None],
                                                    threshold_px=0.1,
                                                    generator=torch.Generator().manual_seed(0))
    assert found.all()
    F_est_n = G.normalize_fundamental(F_est, reference=F_cal)
    F_cal_n = G.normalize_fundamental(F_cal)
    assert (F_est_n - F_cal_n).flatten().norm() < 1e-4
    assert G.fundamental_distance(F_est, F_cal).item() < 1e-4
    # a wrong pose gives a clearly different normalised fundamental
    F_wrong = G.fundamental_from_pose(G.compose_poses(s["T_t_t1"], _pose([0.3, 0, 0], [0, 0.02, 0])),
                                      s["K"])
    assert G.fundamental_distance(F_est, F_wrong).item() > 10 * G.fundamental_distance(F_est, F_cal).item()


def test_synthetic_relative_pose_round_trips_through_log_and_exp(synthetic_pair):
    T = synthetic_pair["T_t_t1"]
    v = G.pose_mat_to_vec(T)
    np.testing.assert_allclose(v[0].numpy(), P.pose_to_vector(T[0].numpy()), atol=1e-12)
    np.testing.assert_allclose(G.pose_vec_to_mat(v).numpy(), T.numpy(), atol=1e-12)
    assert 0.8 < T[0, :3, 3].norm().item() < 1.2   # ~1 m per frame along the road


def test_batched_rotation_angles_equal_the_one_by_one_angle():
    from vo_core.pose import rotation_angle_deg, rotation_angles_deg, so3_exp

    rng = np.random.default_rng(3)
    axes = rng.normal(size=(60, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = np.r_[0.0, 1e-9, 1e-7, 1e-5, rng.uniform(0, np.pi, 50), np.pi - 1e-5, np.pi - 1e-9, np.pi, np.pi, 1e-3, 0.5]
    R = np.stack([so3_exp(a * w) for a, w in zip(angles, axes)])
    R[5] += 1e-4 * rng.normal(size=(3, 3))  # slightly non-orthonormal, as real pose files are
    batched = rotation_angles_deg(R)
    assert batched.shape == (60,)
    # so3_log is the independent one-matrix definition (near 0 and pi branches of its own).
    assert np.allclose(batched, [np.degrees(np.linalg.norm(P.so3_log(r))) for r in R], atol=1e-9)
    assert [rotation_angle_deg(r) for r in R] == list(batched)
    assert np.allclose(batched[6:54], np.degrees(angles[6:54]), atol=1e-6)
