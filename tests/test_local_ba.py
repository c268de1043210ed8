"""Local bundle adjustment (:func:`baselines.local_ba.local_bundle_adjustment`) on a synthetic window.

A forward-driving window like orb-map's (10 keyframes 1.4 m apart, the oldest 2 held), its points
triangulated 5 % too near (the near bias of a triangulation-angle cut) and the free keyframes placed
at a 5 % shorter stride: the window has to be pulled back to the held keyframes' scale. Three
Levenberg-Marquardt iterations (orb-map's old default) leave part of the error although the cost is
within 0.1 % of its minimum (the scale is the window's weakest direction); the window converges
with more, and ``rel_tol`` stops once it has.
"""

from __future__ import annotations

import numpy as np
import pytest

from baselines.local_ba import local_bundle_adjustment
from vo_core.pose import make_pose

K = np.array([[718.0, 0.0, 607.0], [0.0, 718.0, 185.0], [0.0, 0.0, 1.0]])


def _observe(poses: dict, X: np.ndarray, rng) -> tuple:
    """The P points ``X`` seen by each camera of ``poses`` (``T_world_cam``) in a 1241×376 image through
    K, with 0.5 px noise: ``(keep (P,) points seen twice or more, obs_point rows of X[keep], obs_cam,
    obs_uv M×2)``."""
    obs_p, obs_c, obs_uv = [], [], []
    for c, T in poses.items():
        Xc = (X - T[:3, 3]) @ T[:3, :3]  # R^T (X - t), as rows
        uv = Xc[:, :2] / Xc[:, 2:3] * K[0, 0] + K[:2, 2]
        seen = (Xc[:, 2] > 1) & (uv[:, 0] >= 0) & (uv[:, 0] < 1241) & (uv[:, 1] >= 0) & (uv[:, 1] < 376)
        for p in np.flatnonzero(seen):
            obs_p.append(p), obs_c.append(c), obs_uv.append(uv[p] + rng.normal(0, 0.5, 2))
    obs_p, obs_c, obs_uv = np.array(obs_p), np.array(obs_c), np.array(obs_uv)
    keep = np.bincount(obs_p, minlength=len(X)) >= 2
    rows = np.cumsum(keep) - 1
    sel = keep[obs_p]
    return keep, rows[obs_p[sel]], obs_c[sel], obs_uv[sel]


def _window(seed: int = 0):
    rng = np.random.default_rng(seed)
    n_kf, stride = 10, 1.4
    poses = {c: make_pose(np.eye(3), np.array([0.05 * np.sin(c), 0.0, stride * c])) for c in range(n_kf)}
    # Points beside and ahead of the road, 6-60 m ahead of the first keyframe.
    P = 400
    X = np.c_[rng.uniform(-15, 15, P), rng.uniform(-3, 1.5, P), rng.uniform(6, 60, P) + stride * n_kf]
    keep, obs_p, obs_c, obs_uv = _observe(poses, X, rng)
    # The start: points 5 % near (along the ray from keyframe 0), free keyframes 5 % short of truth.
    c0 = poses[0][:3, 3]
    X0 = c0 + 0.95 * (X[keep] - c0)
    start = {c: make_pose(np.eye(3), T[:3, 3] * (0.95 if c >= 2 else 1.0)) for c, T in poses.items()}
    return poses, start, X0, obs_p, obs_c, obs_uv


def _stride_error(result_poses, truth) -> float:
    est = np.linalg.norm(result_poses[9][:3, 3] - result_poses[1][:3, 3])
    return est / np.linalg.norm(truth[9][:3, 3] - truth[1][:3, 3]) - 1.0


def test_window_converges_back_to_the_held_scale():
    truth, start, X0, obs_p, obs_c, obs_uv = _window()
    errs = {}
    for n in (3, 10):
        res = local_bundle_adjustment(start, {0, 1}, X0, obs_p, obs_c, obs_uv, K, iterations=n)
        assert res.cost_after < res.cost_before
        errs[n] = abs(_stride_error(res.poses, truth))
    # Measured when written (seed 0): −0.85 % after 3 iterations, +0.18 % after 10.
    assert errs[10] < 0.005, errs  # converged: within 0.5 % of the held keyframes' scale
    assert errs[3] > 0.005, errs  # the old default stops short, on the shrunk side


def test_rel_tol_stops_once_converged():
    truth, start, X0, obs_p, obs_c, obs_uv = _window(1)
    full = local_bundle_adjustment(start, {0, 1}, X0, obs_p, obs_c, obs_uv, K, iterations=20)
    early = local_bundle_adjustment(start, {0, 1}, X0, obs_p, obs_c, obs_uv, K, iterations=20, rel_tol=1e-4)
    assert early.iterations < full.iterations
    assert early.cost_after == pytest.approx(full.cost_after, rel=0.01)
    assert abs(_stride_error(early.poses, truth)) < 0.005


def test_observation_weights_enter_the_solve():
    """Unit weights are the unweighted solve; down-weighting the keyframes 2-5's views (a coarse
    octave) moves the solution, and the cost reported is the weighted one."""
    _, start, X0, p, c, uv = _window()
    plain = local_bundle_adjustment(start, {0, 1}, X0, p, c, uv, K, iterations=5)
    ones = local_bundle_adjustment(start, {0, 1}, X0, p, c, uv, K, iterations=5, obs_weight=np.ones(len(p)))
    np.testing.assert_allclose(ones.X, plain.X, rtol=0, atol=1e-9)
    for key in plain.poses:
        np.testing.assert_allclose(ones.poses[key], plain.poses[key], rtol=0, atol=1e-9)
    w = np.where((c >= 2) & (c <= 5), 0.01, 1.0)
    weighted = local_bundle_adjustment(start, {0, 1}, X0, p, c, uv, K, iterations=5, obs_weight=w)
    assert weighted.cost_before < 0.9 * plain.cost_before
    assert np.abs(weighted.X - plain.X).max() > 1e-4


def test_refine_pose_recovers_the_camera_and_its_weights_discount_noisy_points():
    """Motion-only refinement from a pose 0.5 m and 1 deg off: exact points give the pose back; with
    half the observations 3 px noisy (a coarse pyramid level), weighting them 1/4 (ORB-SLAM's
    1 / 1.2^(2 octave) for octave ~4) lands nearer the truth than weighting all alike."""
    from baselines.local_ba import refine_pose
    from vo_core.pose import invert, so3_exp

    rng = np.random.default_rng(3)
    T_true = make_pose(so3_exp(np.array([0.01, -0.02, 0.005])), np.array([0.3, -0.1, 2.0]))  # T_world_cam
    X = np.c_[rng.uniform(-10, 10, 300), rng.uniform(-3, 2, 300), rng.uniform(8, 50, 300)] + T_true[:3, 3]
    Xc = (X - T_true[:3, 3]) @ T_true[:3, :3]  # camera coordinates: R^T (X - t)
    uv = Xc[:, :2] / Xc[:, 2:3] * K[0, 0] + K[:2, 2]
    T_start = T_true @ make_pose(so3_exp(np.radians([1.0, 0.0, 0.0])), np.array([0.5, 0.0, 0.0]))
    exact = refine_pose(T_start, X, uv, K, np.ones(len(X)))
    np.testing.assert_allclose(exact, T_true, atol=1e-7)

    noisy = uv.copy()
    coarse = np.arange(len(X)) % 2 == 1
    noisy[coarse] += rng.normal(0.0, 3.0, (coarse.sum(), 2))
    noisy[~coarse] += rng.normal(0.0, 0.5, ((~coarse).sum(), 2))
    err = {}
    for name, w in (("alike", np.ones(len(X))), ("weighted", np.where(coarse, 0.25, 1.0))):
        T = refine_pose(T_start, X, noisy, K, w)
        err[name] = np.linalg.norm(T[:3, 3] - T_true[:3, 3])
    assert err["weighted"] < err["alike"], err
    assert invert(exact).shape == (4, 4)


def test_refine_pose_takes_2x2_information_and_it_discounts_noise_along_one_direction():
    """Scalar weights w and matrices w·I give the same pose; with half the points 4 px noisy along u
    only, information that discounts u for them (as a depth uncertainty along a horizontal flow would)
    lands nearer the truth than the isotropic weight that ignores the direction."""
    from baselines.local_ba import refine_pose
    from vo_core.pose import so3_exp

    rng = np.random.default_rng(5)
    T_true = make_pose(so3_exp(np.array([0.01, -0.02, 0.005])), np.array([0.3, -0.1, 2.0]))
    X = np.c_[rng.uniform(-10, 10, 300), rng.uniform(-3, 2, 300), rng.uniform(8, 50, 300)] + T_true[:3, 3]
    Xc = (X - T_true[:3, 3]) @ T_true[:3, :3]
    uv = Xc[:, :2] / Xc[:, 2:3] * K[0, 0] + K[:2, 2]
    T_start = T_true @ make_pose(so3_exp(np.radians([1.0, 0.0, 0.0])), np.array([0.5, 0.0, 0.0]))
    w = rng.uniform(0.3, 1.0, len(X))
    np.testing.assert_allclose(refine_pose(T_start, X, uv + 0.3, K, w),
                               refine_pose(T_start, X, uv + 0.3, K, w[:, None, None] * np.eye(2)), atol=1e-9)

    noisy = uv + rng.normal(0.0, 0.3, uv.shape)
    bad = np.arange(len(X)) % 2 == 1
    noisy[bad, 0] += rng.normal(0.0, 4.0, bad.sum())
    directional = np.repeat(np.eye(2)[None], len(X), axis=0)
    directional[bad, 0, 0] = 1.0 / 16.0
    err = {name: np.linalg.norm(refine_pose(T_start, X, noisy, K, info)[:3, 3] - T_true[:3, 3])
           for name, info in (("isotropic", np.ones(len(X))), ("directional", directional))}
    assert err["directional"] < 0.7 * err["isotropic"], err


def _turning_window(seed: int = 0):
    """Ten keyframes 1.4 m apart turning 2 deg each (KITTI 01's on-ramp), 600 points 6-60 m ahead,
    observed with 0.5 px noise through K."""
    from vo_core.pose import so3_exp

    rng = np.random.default_rng(seed)
    poses = {c: make_pose(so3_exp(np.array([0.0, np.radians(2.0 * c), 0.0])), np.array([0.0, 0.0, 1.4 * c]))
             for c in range(10)}
    P = 600
    X = np.c_[rng.uniform(-25, 25, P), rng.uniform(-3, 1.5, P), rng.uniform(20, 74, P)]
    keep, obs_p, obs_c, obs_uv = _observe(poses, X, rng)
    return poses, X[keep], obs_p, obs_c, obs_uv


def test_focal_length_is_recovered_when_refined_and_held_when_not():
    """Given a K 3 % too long, the free focal multiplier goes back to the truth (718 px) within 0.3 %
    and fits the observations better than the held K can; held (focal_sigma 0) it stays 1."""
    from baselines.local_ba import scale_focal

    poses, X, p, c, uv = _turning_window()
    K_long = scale_focal(K, 1.03)
    held = local_bundle_adjustment(poses, {0, 1}, X, p, c, uv, K_long, iterations=20)
    free = local_bundle_adjustment(poses, {0, 1}, X, p, c, uv, K_long, iterations=20, focal_sigma=0.1)
    assert held.focal_scale == 1.0
    # Measured when written (seed 0): 717.0 px.
    assert 1.03 * free.focal_scale == pytest.approx(1.0, abs=0.003)
    assert free.cost_after < 0.95 * held.cost_after
    # Given the true K, the refined focal length stays at it.
    tight = local_bundle_adjustment(poses, {0, 1}, X, p, c, uv, K, iterations=20, focal_sigma=0.01)
    assert tight.focal_scale == pytest.approx(1.0, abs=0.002)


def test_a_range_prior_holds_the_scale_with_one_keyframe_fixed():
    """One keyframe held and the first baseline's length held (orb-map's young map): the window goes back
    to the true scale as with two held keyframes; without the prior the scale is free and does not."""
    truth, start, X0, p, c, uv = _window()
    length = float(np.linalg.norm(truth[1][:3, 3] - truth[0][:3, 3]))
    held = local_bundle_adjustment(start, {0}, X0, p, c, uv, K, iterations=20, range_prior=(0, 1, length, 1e-3 * length))
    # Measured when written: +0.21 % (two held keyframes: +0.18 %).
    assert abs(_stride_error(held.poses, truth)) < 0.005
    assert np.linalg.norm(held.poses[1][:3, 3] - held.poses[0][:3, 3]) == pytest.approx(length, rel=1e-3)
    free = local_bundle_adjustment(start, {0}, X0, p, c, uv, K, iterations=20)
    assert _stride_error(free.poses, truth) < -0.04  # measured: −5.0 %, where the start put it
    with pytest.raises(ValueError):
        local_bundle_adjustment(start, {0, 1}, X0, p, c, uv, K, range_prior=(0, 1, length, 0.01))
