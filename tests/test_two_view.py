"""baselines.two_view: relative pose, triangulation and scale against exact synthetic answers."""

import numpy as np
import pytest

from baselines.two_view import (depth_scale_ratio, estimate_relative_pose, median_flow_px, opencv_to_T_i_j,
                                transfer_px, triangulate)
from vo_core.pose import invert, make_pose, rotation_angle_deg, so3_exp

K = np.array([[718.856, 0.0, 607.1928], [0.0, 718.856, 185.2157], [0.0, 0.0, 1.0]])  # KITTI P0
WIDTH, HEIGHT = 1241, 376


def project(X_cam: np.ndarray) -> np.ndarray:
    uvw = X_cam @ K.T
    return uvw[:, :2] / uvw[:, 2:3]


def scene(T_i_j: np.ndarray, n: int = 600, seed: int = 0, noise_px: float = 0.3, outliers: float = 0.1):
    """Points in front of camera i seen by both cameras; returns pts_i, pts_j, X_i, outlier mask."""
    rng = np.random.default_rng(seed)
    X_i = np.c_[rng.uniform(-15, 15, n), rng.uniform(-2, 2, n), rng.uniform(6, 60, n)]
    T_j_i = invert(T_i_j)
    X_j = X_i @ T_j_i[:3, :3].T + T_j_i[:3, 3]
    pts_i, pts_j = project(X_i), project(X_j)
    keep = (pts_j[:, 0] > 0) & (pts_j[:, 0] < WIDTH) & (pts_j[:, 1] > 0) & (pts_j[:, 1] < HEIGHT) & (X_j[:, 2] > 1)
    keep &= (pts_i[:, 0] > 0) & (pts_i[:, 0] < WIDTH) & (pts_i[:, 1] > 0) & (pts_i[:, 1] < HEIGHT)
    pts_i, pts_j, X_i = pts_i[keep], pts_j[keep], X_i[keep]
    pts_j = pts_j + rng.normal(0.0, noise_px, pts_j.shape)
    bad = rng.random(len(pts_i)) < outliers
    pts_j[bad] += rng.uniform(-40, 40, (int(bad.sum()), 2))
    return pts_i, pts_j, X_i, bad


# A forward drive with a turn: 1.2 m mostly along +z, 3° of yaw (KITTI-like, well conditioned).
T_TURN = make_pose(so3_exp([0.004, np.radians(3.0), -0.002]), [0.15, -0.02, 1.2])


def direction_error_deg(a: np.ndarray, b: np.ndarray) -> float:
    c = np.dot(a, b) / (np.linalg.norm(a) * np.linalg.norm(b))
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


def test_opencv_pose_is_converted_to_T_i_j():
    # OpenCV: X_j = R X_i + t. A point at the origin of camera i is then at t in camera j, and
    # camera j's centre in camera i is -R^T t: that is what T_i_j's translation must hold.
    R = so3_exp([0.1, -0.2, 0.05])
    t = np.array([0.3, 0.1, -0.9])
    T_i_j = opencv_to_T_i_j(R, t)
    np.testing.assert_allclose(T_i_j[:3, 3], -R.T @ t, atol=1e-12)
    X_i = np.array([1.0, 2.0, 10.0])
    X_j = R @ X_i + t
    np.testing.assert_allclose(T_i_j[:3, :3] @ X_j + T_i_j[:3, 3], X_i, atol=1e-12)


@pytest.mark.parametrize("method", ["ransac", "usac_accurate"])
def test_relative_pose_recovers_rotation_direction_and_inliers(method):
    pts_i, pts_j, _, bad = scene(T_TURN)
    res = estimate_relative_pose(pts_i, pts_j, K, threshold_px=1.0, method=method)
    assert res.ok, res.reason
    # Rotation to a few hundredths of a degree, direction to about a degree at 0.3 px noise.
    assert rotation_angle_deg(res.T_i_j[:3, :3].T @ T_TURN[:3, :3]) < 0.1
    assert direction_error_deg(res.T_i_j[:3, 3], T_TURN[:3, 3]) < 1.5
    assert np.linalg.norm(res.T_i_j[:3, 3]) == pytest.approx(1.0)
    # The inverse convention (T_j_i) would be off by the full 3° and the mirrored direction.
    assert rotation_angle_deg(res.T_i_j[:3, :3] @ T_TURN[:3, :3]) > 5.0
    # Good points are kept; outliers farther than 3 px from the true epipolar line are rejected.
    assert res.inliers.shape == (len(pts_i),)
    assert res.inliers[~bad].mean() > 0.9
    far_off = bad & (epipolar_distance_px(pts_i, pts_j, T_TURN) > 3.0)
    assert far_off.sum() > 30 and res.inliers[far_off].mean() < 0.05


def epipolar_distance_px(pts_i, pts_j, T_i_j):
    """Distance (px) of pts_j to the epipolar lines of pts_i under the true pose."""
    T_j_i = invert(T_i_j)
    t = T_j_i[:3, 3]
    E = np.array([[0, -t[2], t[1]], [t[2], 0, -t[0]], [-t[1], t[0], 0]]) @ T_j_i[:3, :3]
    F = np.linalg.inv(K).T @ E @ np.linalg.inv(K)
    lines = np.c_[pts_i, np.ones(len(pts_i))] @ F.T
    return np.abs(np.sum(lines * np.c_[pts_j, np.ones(len(pts_j))], axis=1)) / np.linalg.norm(lines[:, :2], axis=1)


def test_relative_pose_fails_gracefully_on_degenerate_input():
    pts_i, _, _, _ = scene(T_TURN, outliers=0.0)
    few = estimate_relative_pose(pts_i[:4], pts_i[:4], K)
    assert not few.ok and "correspondences" in few.reason
    static = estimate_relative_pose(pts_i, pts_i.copy(), K)  # identical images: no translation
    assert not static.ok and static.reason
    noise = np.random.default_rng(1).uniform([0, 0], [WIDTH, HEIGHT], (300, 2))
    random = estimate_relative_pose(pts_i[:300], noise, K, min_inliers=60)
    assert not random.ok and random.reason


def test_triangulation_depths_and_reprojection():
    pts_i, pts_j, X_i, bad = scene(T_TURN, noise_px=0.0, outliers=0.0)
    tri = triangulate(pts_i, pts_j, K, T_TURN, max_reprojection_px=0.5)
    assert tri.valid.all()
    np.testing.assert_allclose(tri.X_i, X_i, rtol=1e-6)
    np.testing.assert_allclose(tri.depth_i, X_i[:, 2], rtol=1e-6)
    assert tri.rms_reprojection_px() < 1e-6
    # Triangulation angle: a point midway in front of a 1 m lateral baseline at depth d sees the
    # two centres under 2·atan(0.5 / d).
    lateral = make_pose(np.eye(3), [1.0, 0.0, 0.0])
    X = np.array([[0.5, 0.0, 4.0], [0.5, 0.0, 40.0]])
    tri_lat = triangulate(project(X), project(X - [1.0, 0.0, 0.0]), K, lateral)
    np.testing.assert_allclose(tri_lat.angle_deg, np.degrees(2 * np.arctan(0.5 / X[:, 2])), rtol=1e-6)
    # Points behind a camera, and mismatches, are flagged invalid.
    shifted = pts_j.copy()
    shifted[:10, 1] += 30.0
    tri2 = triangulate(pts_i, shifted, K, T_TURN, max_reprojection_px=2.0)
    assert not tri2.valid[:10].any() and tri2.valid[10:].all()
    tri3 = triangulate(pts_i, pts_j, K, T_TURN, min_angle_deg=5.0)
    assert np.array_equal(tri3.valid, tri.angle_deg >= 5.0)


def test_unit_baseline_reconstruction_scale_is_recovered_by_depth_ratio():
    pts_i, pts_j, X_i, _ = scene(T_TURN, noise_px=0.2, outliers=0.1)
    res = estimate_relative_pose(pts_i, pts_j, K)
    inl = res.inliers
    tri = triangulate(pts_i[inl], pts_j[inl], K, res.T_i_j)
    known = X_i[inl][:, 2]
    s, n = depth_scale_ratio(known[tri.valid], tri.depth_i[tri.valid])
    # The true baseline is |t| = 1.21 m; the unit-baseline depths are that much too small (up to
    # the ≈1° direction error of the estimated translation, which bends the depths by a few %).
    assert s == pytest.approx(np.linalg.norm(T_TURN[:3, 3]), rel=0.04)
    assert n > 0.8 * tri.n_valid


def test_depth_scale_ratio_is_robust_and_refuses_too_few_points():
    rng = np.random.default_rng(3)
    d = rng.uniform(5, 50, 200)
    new = d / 2.5 * np.exp(rng.normal(0, 0.02, 200))
    new[:40] *= rng.uniform(0.2, 5.0, 40)  # 20 % wild ratios
    s, n = depth_scale_ratio(d, new)
    assert s == pytest.approx(2.5, rel=0.01) and 150 <= n <= 200
    assert depth_scale_ratio(d[:5], new[:5], min_points=20) == (None, 5)
    s_neg, _ = depth_scale_ratio(-d, new, min_points=20)
    assert s_neg is None


def test_transfer_px_and_median_flow():
    pts_i, pts_j, X_i, _ = scene(T_TURN, noise_px=0.0, outliers=0.0)
    np.testing.assert_allclose(transfer_px(pts_i, X_i[:, 2], K, T_TURN), pts_j, atol=1e-6)
    # Behind camera j → NaN rather than a mirrored pixel.
    behind = transfer_px(pts_i[:1], np.array([0.5]), K, make_pose(np.eye(3), [0.0, 0.0, 2.0]))
    assert np.isnan(behind).all()
    assert median_flow_px(pts_i, pts_i + np.array([3.0, 4.0])) == pytest.approx(5.0)
    assert median_flow_px(np.zeros((0, 2)), np.zeros((0, 2))) == 0.0


def test_ground_plane_fit_recovers_the_road_under_outliers():
    """Road points 1.6 units below a camera pitched 3° down, with 30 % outliers (cars, poles): the
    RANSAC fit with the down-axis prior finds the height within 1 % and the normal within 0.5°."""
    from baselines.two_view import fit_ground_plane

    rng = np.random.default_rng(0)
    pitch = np.radians(3.0)
    R = np.array([[1, 0, 0], [0, np.cos(pitch), -np.sin(pitch)], [0, np.sin(pitch), np.cos(pitch)]])
    road = np.c_[rng.uniform(-4, 4, 140), np.full(140, 1.6), rng.uniform(4, 30, 140)]
    road += rng.normal(0, 0.01, road.shape)
    outliers = np.c_[rng.uniform(-4, 4, 60), rng.uniform(-1.0, 1.2, 60), rng.uniform(4, 30, 60)]
    X = np.vstack([road, outliers]) @ R.T
    plane = fit_ground_plane(X)
    assert plane is not None and abs(plane.height - 1.6) < 0.016
    assert np.degrees(np.arccos(np.clip(plane.normal @ (R @ [0, 1, 0]), -1, 1))) < 0.5
    assert plane.n_inliers >= 130
    # A wall (normal horizontal) is no road, and too few points give no plane.
    wall = np.c_[np.full(100, 3.0), rng.uniform(-2, 1.5, 100), rng.uniform(4, 30, 100)]
    assert fit_ground_plane(wall) is None
    assert fit_ground_plane(road[:5]) is None


def test_road_region_is_below_the_row_and_around_the_principal_column():
    from vo_core.ground_plane import road_region

    uv = np.array([[600.0, 300.0], [600.0, 200.0], [200.0, 300.0], [650.0, 225.6], [992.0, 376.0]])
    # A 1241×376 image, principal column 620: rows from 0.6 × 376 = 225.6 down, columns 620 ± 0.3 × 1241.
    assert road_region(uv, 620.0, 1241, 376, 0.6, 0.3).tolist() == [True, False, False, True, True]
    assert road_region(np.zeros((0, 2)), 620.0, 1241, 376, 0.6, 0.3).shape == (0,)


def _random_scene(K: np.ndarray, size: tuple[int, int], n: int, depth_range: tuple[float, float], seed: int):
    """``n`` pixels of view a uniform over a ``size`` (W, H) image at depths uniform in ``depth_range``, and
    ``view(T_a_b)``: where they are in a view b posed at ``T_a_b``."""
    rng = np.random.default_rng(seed)
    pts_a = rng.uniform([0, 0], size, size=(n, 2))
    X_a = np.hstack([pts_a, np.ones((n, 1))]) @ np.linalg.inv(K).T * rng.uniform(*depth_range, size=n)[:, None]

    def view(T_a_b):
        T_b_a = np.linalg.inv(T_a_b)
        h = (X_a @ T_b_a[:3, :3].T + T_b_a[:3, 3]) @ K.T
        return h[:, :2] / h[:, 2:3]

    return pts_a, view


def test_derotated_parallax_is_zero_for_pure_rotation_and_grows_with_translation():
    from baselines.two_view import derotated_parallax
    from vo_core.pose import make_pose, so3_exp

    K = np.array([[80.0, 0.0, 49.5], [0.0, 80.0, 29.5], [0.0, 0.0, 1.0]])
    pts_a, view = _random_scene(K, (100, 60), 200, (5, 30), seed=1)
    R = so3_exp([0.01, -0.03, 0.005])
    assert np.max(derotated_parallax(pts_a, view(make_pose(R, [0, 0, 0])), K, make_pose(R, [0, 0, 0]))) < 1e-9
    T = make_pose(R, [0.5, 0.0, 0.0])
    par = derotated_parallax(pts_a, view(T), K, T)
    # Sideways motion of 0.5 m: parallax = f · 0.5 / z_b, so between 80·0.5/30 and 80·0.5/5 px.
    assert par.min() > 1.0 and par.max() < 8.5
    # The raw flow is not the parallax: the rotation alone moves points by ~0.03 · 80 = 2.4 px.
    assert np.max(np.abs(np.linalg.norm(view(T) - pts_a, axis=1) - par)) > 1.0


def test_initial_parallax_is_not_inflated_by_a_wrong_rotation_and_is_derotated_in_a_turn():
    from baselines.two_view import derotated_parallax, initial_parallax
    from vo_core.pose import make_pose, so3_exp

    K = np.array([[240.0, 0.0, 207.5], [0.0, 240.0, 63.5], [0.0, 0.0, 1.0]])
    pts_a, view = _random_scene(K, (416, 128), 300, (15, 80), seed=3)
    # A 1 m step straight ahead: a couple of pixels of parallax. Posed with a rotation 2° off (what an essential
    # matrix can return at such parallax), the derotated parallax is the wrong rotation's ~8 px flow.
    straight = make_pose(np.eye(3), [0, 0, 1.0])
    pts_b = view(straight)
    wrong = make_pose(so3_exp([0.0, np.deg2rad(2.0), 0.0]), [0, 0, 1.0])
    parallax, derotated, raw = initial_parallax(pts_a, pts_b, K, wrong)
    true_parallax = float(np.median(derotated_parallax(pts_a, pts_b, K, straight)))
    assert abs(raw - true_parallax) < 1e-9  # no rotation: the raw displacement is the translation's parallax
    assert derotated > 3 * true_parallax and parallax == pytest.approx(1.5 * raw)  # capped at 1.5 x raw
    assert initial_parallax(pts_a, pts_b, K, wrong, max_over_raw=1.0)[0] == raw
    # In a turn (3° of yaw, 0.3 m) with the right pose, the rotation's flow is not parallax: the derotated one counts.
    turn = make_pose(so3_exp([0.0, np.deg2rad(3.0), 0.0]), [0.0, 0.0, 0.3])
    parallax, derotated, raw = initial_parallax(pts_a, view(turn), K, turn)
    assert parallax == derotated and raw > 5 * derotated
