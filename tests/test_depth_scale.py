"""vo_app.frontends.depth_scale: the depth ratio that carries the scale, on the synthetic world's exact GT."""

import numpy as np
import pytest

from vo_app.frontends.depth_scale import (anchored_scale, back_project, grid_pixels, implied_depth_ratio,
                                          project, sample_nearest)
from vo_core.pose import relative_pose
from vo_core.synthetic import SyntheticConfig, SyntheticWorld


@pytest.fixture(scope="module")
def pair():
    world = SyntheticWorld(SyntheticConfig(num_frames=6, num_moving_objects=0))
    a, b = world.render(2, flow=False), world.render(3, flow=False)
    return a, b, relative_pose(a.T_world_cam, b.T_world_cam)


def test_back_project_and_project_round_trip():
    K = np.array([[200.0, 0, 100.0], [0, 210.0, 60.0], [0, 0, 1]])
    pix = grid_pixels(200, 120, 7, border=3)
    depth = np.linspace(1.0, 50.0, len(pix))
    X = back_project(pix, depth, K)
    back, z = project(X, K)
    assert np.allclose(back, pix) and np.allclose(z, depth)
    assert pix[:, 0].min() == 3 and pix[:, 0].max() < 197
    bad, _ = project(np.array([[0.0, 0.0, -1.0]]), K)
    assert np.all(np.isnan(bad))


def test_sample_nearest_rounds_and_flags_outside():
    image = np.arange(12, dtype=float).reshape(3, 4)
    vals, inside = sample_nearest(image, np.array([[0.4, 0.4], [2.6, 1.2], [3.4, 2.4], [-0.6, 0.0], [np.nan, 1.0]]))
    assert list(inside) == [True, True, True, False, False]
    assert list(vals[:3]) == [0.0, 7.0, 11.0]


def test_exact_depths_and_pose_give_ratio_one(pair):
    a, b, T_a_b = pair
    k, n = implied_depth_ratio(a.depth, b.depth, a.K, T_a_b, max_depth=100.0)  # sky is at 1000
    assert n > 500
    assert k == pytest.approx(1.0, abs=2e-3)


def test_ratio_is_the_factor_that_makes_the_depths_agree(pair):
    a, b, T_a_b = pair
    # Frame b's depth map in units twice as large: k_b must halve it.
    k, _ = implied_depth_ratio(a.depth, 2.0 * b.depth, a.K, T_a_b, max_depth=200.0)
    assert k == pytest.approx(0.5, rel=3e-3)
    # Trajectory units three times the network's (k_a = 3, translation × 3): k_b = 3.
    T3 = T_a_b.copy()
    T3[:3, 3] *= 3.0
    k, _ = implied_depth_ratio(a.depth, b.depth, a.K, T3, k_a=3.0, max_depth=100.0)
    assert k == pytest.approx(3.0, rel=3e-3)


def test_ratio_measures_depth_scale_not_translation_length(pair):
    # Why the front ends take the translation from PoseNet or the essential matrix and use the ratio
    # only to carry the depth factor: on a forward-moving drive the ground looks alike after 1 m or
    # 3 m, so even a three times too long step moves the ratio by a few per cent only.
    a, b, T_a_b = pair
    T_wrong = T_a_b.copy()
    T_wrong[:3, 3] *= 3.0
    k, _ = implied_depth_ratio(a.depth, b.depth, a.K, T_wrong, max_depth=100.0)
    assert 0.9 < k < 0.995


def test_no_usable_depth_gives_none(pair):
    a, b, T_a_b = pair
    k, n = implied_depth_ratio(np.full_like(a.depth, 1000.0), b.depth, a.K, T_a_b, max_depth=100.0)
    assert k is None and n == 0
    k, n = implied_depth_ratio(np.full_like(a.depth, np.nan), b.depth, a.K, T_a_b)
    assert k is None and n == 0


def test_anchored_scale():
    assert anchored_scale(1.2, 0.0) == pytest.approx(1.2)
    assert anchored_scale(1.2, 1.0) == pytest.approx(1.0)
    assert anchored_scale(4.0, 0.5) == pytest.approx(2.0)
