"""Alignment modes (kitti-odom-eval definitions) on known transforms."""

import numpy as np
import pytest

from eval.alignment import ALIGN_MODES, Alignment, fit_alignment, least_squares_scale, rebase_on
from vo_core.errors import InputError
from vo_core.pose import make_pose, so3_exp


def _path(n=40):
    k = np.arange(n, dtype=float)
    return np.stack([3.0 * np.sin(0.1 * k), 0.2 * np.cos(0.3 * k), k], axis=1)


R_TRUE = so3_exp([0.1, -0.4, 0.25])
T_TRUE = np.array([2.0, -1.0, 0.5])


def test_7dof_recovers_a_known_similarity():
    est = _path()
    gt = 2.5 * est @ R_TRUE.T + T_TRUE
    a = fit_alignment(gt, est, "7dof")
    assert a.scale == pytest.approx(2.5, rel=1e-10)
    assert np.allclose(a.rotation, R_TRUE, atol=1e-10) and np.allclose(a.translation, T_TRUE, atol=1e-9)
    poses = np.tile(np.eye(4), (len(est), 1, 1))
    poses[:, :3, 3] = est
    assert np.allclose(a.apply(poses)[:, :3, 3], gt, atol=1e-9)
    assert np.allclose(a.apply(poses)[:, :3, :3], R_TRUE, atol=1e-10)  # rotations are rotated too


def test_6dof_keeps_scale_and_scale_7dof_keeps_orientation():
    est = _path()
    gt = 2.5 * est @ R_TRUE.T + T_TRUE
    assert fit_alignment(gt, est, "6dof").scale == 1.0
    a = fit_alignment(gt, est, "scale_7dof")
    assert a.scale == pytest.approx(2.5, rel=1e-10)
    poses = np.tile(np.eye(4), (len(est), 1, 1))
    poses[:, :3, 3] = est
    assert np.allclose(a.apply(poses)[:, :3, 3], 2.5 * est)  # only scaled, not moved


def test_scale_mode_is_the_uncentred_least_squares_scale():
    est = _path()
    assert fit_alignment(0.5 * est, est, "scale").scale == pytest.approx(0.5, rel=1e-14)
    gt = est + np.array([0.0, 0.0, 1.0])  # an offset is not removed: s = Σ gt·est / Σ est·est
    assert least_squares_scale(gt, est) == pytest.approx(np.sum(gt * est) / np.sum(est * est), rel=1e-15)
    assert fit_alignment(gt, est, "none").scale == 1.0


def test_rebase_is_rigid_even_for_a_non_orthonormal_first_pose():
    P = np.tile(np.eye(4), (30, 1, 1))
    P[:, :3, 3] = _path(30)
    P[:, :3, :3] = so3_exp([0.0, 0.3, 0.0])
    P[0, :3, :3] *= 1.0 + 1e-6  # as printed pose files have
    Q = rebase_on(P, 0)
    assert np.allclose(Q[0], np.eye(4), atol=1e-5)
    d_before = np.linalg.norm(P[1:, :3, 3] - P[:-1, :3, 3], axis=1)
    d_after = np.linalg.norm(Q[1:, :3, 3] - Q[:-1, :3, 3], axis=1)
    assert np.allclose(d_before, d_after, rtol=1e-14)
    # re-basing on a later frame (an estimate starting at frame 5)
    assert np.allclose(rebase_on(P, 5)[5], np.eye(4), atol=1e-12)


def test_bad_modes_and_degenerate_fits_are_input_errors():
    est = _path()
    with pytest.raises(InputError, match="unknown alignment"):
        fit_alignment(est, est, "sim3")
    line = np.zeros((20, 3))
    line[:, 2] = np.arange(20)
    with pytest.raises(InputError, match="line or a point"):
        fit_alignment(line, line, "7dof")
    with pytest.raises(InputError, match="does not move"):
        fit_alignment(line, np.zeros((20, 3)), "scale")
    assert ALIGN_MODES == ("none", "scale", "scale_7dof", "6dof", "7dof")


def test_apply_order_is_scale_then_transform():
    a = Alignment("7dof", scale=2.0, rotation=so3_exp([0, 0, np.pi / 2]), translation=np.array([1.0, 0, 0]))
    T = make_pose(np.eye(3), [1.0, 0.0, 0.0])
    # scale first: (2, 0, 0); then rotate 90° about z: (0, 2, 0); then translate: (1, 2, 0)
    assert np.allclose(a.apply(T)[:3, 3], [1.0, 2.0, 0.0])
