"""Feature alignment against a warped reference patch (:mod:`baselines.patch_align`): known warps of a texture,
and the synthetic world's exact flow, where re-detected ORB keypoints drift and aligned ones do not."""

from __future__ import annotations

import cv2
import numpy as np

from baselines.patch_align import affine_from_depth, align_patches
from vo_core.pose import make_pose


def _texture(seed: int = 0, size: int = 240) -> np.ndarray:
    rng = np.random.default_rng(seed)
    noise = rng.random((size, size)).astype(np.float32)
    return np.clip(cv2.GaussianBlur(noise, (0, 0), 2.0) * 255 * 4 - 400, 0, 255).astype(np.uint8)


def _scaled(image: np.ndarray, scale: float, centre: np.ndarray, shift: np.ndarray) -> np.ndarray:
    """``image`` magnified by ``scale`` about ``centre`` and shifted: x_cur = centre + scale (x − centre) + shift,
    in pixel-centre coordinates (cv2.warpAffine's)."""
    M = np.c_[scale * np.eye(2), (1 - scale) * centre + shift]
    return cv2.warpAffine(image, M, image.shape[::-1], flags=cv2.INTER_CUBIC, borderMode=cv2.BORDER_REFLECT)


def test_a_magnified_patch_is_found_where_the_warp_puts_it_and_not_without_the_warp():
    ref = _texture()
    centre, shift, scale = np.array([120.0, 120.0]), np.array([0.3, -0.45]), 1.15
    cur = _scaled(ref, scale, centre, shift)
    g = np.arange(50.0, 191.0, 10.0)
    uv_ref = np.stack(np.meshgrid(g, g), axis=-1).reshape(-1, 2)
    truth = centre + scale * (uv_ref - centre) + shift
    start = truth + np.random.default_rng(1).uniform(-0.6, 0.6, truth.shape)
    warped = align_patches(ref, uv_ref, np.repeat(scale * np.eye(2)[None], len(uv_ref), 0), cur, start)
    plain = align_patches(ref, uv_ref, np.repeat(np.eye(2)[None], len(uv_ref), 0), cur, start)
    assert warped.ok.mean() > 0.9
    err = np.linalg.norm(warped.uv - truth, axis=1)[warped.ok]
    assert np.median(err) < 0.03, np.median(err)
    # Without the warp the template is the wrong size: it lands off and mismatches more.
    err_plain = np.linalg.norm(plain.uv - truth, axis=1)[plain.ok]
    assert np.median(err_plain) > 2 * np.median(err), (np.median(err_plain), np.median(err))
    assert np.median(plain.residual) > 2 * np.median(warped.residual)


def test_exposure_change_does_not_move_the_alignment():
    ref = _texture(2)
    cur = np.clip(ref.astype(np.int16) + 25, 0, 255).astype(np.uint8)
    uv = np.array([[60.0, 70.0], [120.0, 100.0], [170.0, 150.0]])
    out = align_patches(ref, uv, np.repeat(np.eye(2)[None], 3, 0), cur, uv + [0.5, -0.4])
    assert out.ok.all()
    np.testing.assert_allclose(out.uv, uv, atol=0.05)


def test_failures_keep_the_start():
    ref = _texture(3)
    blank = np.full_like(ref, 90)
    uv = np.array([[100.0, 100.0], [120.5, 80.25]])
    eye = np.repeat(np.eye(2)[None], 2, 0)
    flat = align_patches(blank, uv, eye, blank, uv + 0.3)
    assert not flat.ok.any()
    np.testing.assert_array_equal(flat.uv, uv + 0.3)
    # The patch is 3 px away: a search limited to 1 px refuses what it finds.
    far = align_patches(ref, uv, eye, _scaled(ref, 1.0, np.zeros(2), np.array([3.0, 0.0])), uv, max_shift_px=1.0)
    assert not far.ok.any()
    np.testing.assert_array_equal(far.uv, uv)
    assert align_patches(ref, np.zeros((0, 2)), np.zeros((0, 2, 2)), ref, np.zeros((0, 2))).uv.shape == (0, 2)


def test_affine_from_depth_is_the_magnification_of_a_forward_step():
    K = np.array([[300.0, 0, 200], [0, 300.0, 60], [0, 0, 1]])
    uv = np.array([[250.0, 80.0], [120.0, 30.0]])
    z = np.array([10.0, 20.0])
    T_cur_ref = make_pose(np.eye(3), np.array([0.0, 0.0, -2.0]))  # the camera moved 2 m forward
    A = affine_from_depth(uv, z, T_cur_ref, K)
    for a, depth in zip(A, z):
        np.testing.assert_allclose(a, depth / (depth - 2.0) * np.eye(2), atol=1e-9)


def test_on_the_synthetic_drive_aligned_keypoints_follow_the_exact_flow_where_detected_ones_read_long():
    """ORB keypoints re-detected two frames on read the flow long (median radial error > 0: the map made from
    them comes out near); the first frame's patches aligned into the second with the affine map from the true
    depth and pose do not. Measured when written (16 pairs, seed 1, 4895 matches): +0.027 against -0.0002 px,
    median |error| 0.31 against 0.14 px (benchmarks/bench_keypoint_bias.py's 35 pairs: +0.041 / +0.007)."""
    from baselines.hamming import knn2_hamming
    from baselines.orb_map import OrbMapFrontEnd
    from vo_core.pose import relative_pose
    from vo_core.sources.synthetic import SyntheticSource
    from vo_core.synthetic import SyntheticConfig

    frames = list(SyntheticSource(SyntheticConfig(num_frames=200, seed=1), with_flow=True))
    front = OrbMapFrontEnd()
    detected, aligned = [], []
    for t in range(150, 196, 3):
        pa, da, _ = front._detect(frames[t].gray, front._orb)
        pb, db, _ = front._detect(frames[t + 2].gray, front._orb)
        target, visible = pa.astype(np.float64), np.ones(len(pa), bool)
        for k in (t, t + 1):  # the exact flow chained over the two frames
            px = np.clip(np.round(target).astype(int), 0, [415, 127])
            visible &= ~frames[k].extras["occlusion_fwd"][px[:, 1], px[:, 0]]
            target = target + frames[k].extras["flow_fwd"][px[:, 1], px[:, 0]]
        dist, idx = knn2_hamming(da, db)
        i = np.flatnonzero(visible & (dist[:, 0] <= 40) & (dist[:, 0] < 0.8 * dist[:, 1]))
        j = idx[i, 0]
        right = np.linalg.norm(pb[j] - target[i], axis=1) <= 2.0
        i, j = i[right], j[right]
        K = frames[t].camera.K
        px = np.round(pa[i]).astype(int)
        depth = frames[t].extras["depth"][px[:, 1], px[:, 0]].astype(np.float64)
        A = affine_from_depth(pa[i].astype(np.float64), depth,
                              relative_pose(frames[t + 2].T_world_cam, frames[t].T_world_cam), K)
        res = align_patches(frames[t].gray, pa[i], A, frames[t + 2].gray, pb[j])
        away = target[i] - K[:2, 2]
        away /= np.linalg.norm(away, axis=1, keepdims=True)
        detected.append(np.sum((pb[j] - target[i]) * away, axis=1)[res.ok])
        aligned.append(np.sum((res.uv - target[i]) * away, axis=1)[res.ok])
    detected, aligned = np.concatenate(detected), np.concatenate(aligned)
    assert len(aligned) > 2000
    assert np.median(detected) > 0.015, np.median(detected)
    assert abs(np.median(aligned)) < min(0.01, np.median(detected) / 3), np.median(aligned)
    assert np.median(np.abs(aligned)) < 0.6 * np.median(np.abs(detected))
