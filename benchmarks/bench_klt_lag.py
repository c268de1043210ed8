"""Does Lucas-Kanade read the flow short at highway speed? klt's tracking against the synthetic world's truth.

``python benchmarks/bench_klt_lag.py [--speed 2.5] [--frames 12] [--size 1241 376]``

Protocol: the synthetic drive (seed 3) rendered at ``--size`` (KITTI's by default, the same 82° field of
view) at ``--speed`` metres a frame (2.5: KITTI 01's highway at 10 fps). Shi-Tomasi corners of each frame
are tracked into the next by :func:`baselines.opencv_vo.track_klt` with the klt preset's window, levels,
iterations and forward-backward check, and with the variants below. The truth is each corner's own depth
(nearest pixel, where the depth varies < 5 % within 2 px) through the exact poses. The error is split along the true flow:
< 0 means the track lags (reads the flow short), which a bundle adjustment over such tracks reads as a
shorter step. Medians and means in pixels; tracks more than 3 px off are left out as lost.
Nothing is asserted here.
"""

from __future__ import annotations

import argparse
import sys

import cv2
import numpy as np
from bench_map_scale import true_depth_at

from baselines.opencv_vo import KltConfig, load_config, track_klt
from vo_core.sources.synthetic import SyntheticSource
from vo_core.synthetic import SyntheticConfig
from vo_core.threads import configure_threads


def true_positions(frames, i: int, j: int, uv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Where the N×2 pixels ``uv`` of frame i are in frame j by their depth (:func:`bench_map_scale.true_depth_at`)
    and the exact poses, and which lie on a smooth surface in front of both cameras."""
    z, smooth = true_depth_at(frames[i], uv)
    K = frames[i].camera.K
    X = (np.c_[uv, np.ones(len(uv))] @ np.linalg.inv(K).T) * z[:, None]
    T_j_i = np.linalg.inv(frames[j].T_world_cam) @ frames[i].T_world_cam
    Y = X @ T_j_i[:3, :3].T + T_j_i[:3, 3]
    q = Y @ K.T
    return q[:, :2] / q[:, 2:3], smooth & (Y[:, 2] > 0.5)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--speed", type=float, default=2.5, help="metres a frame")
    p.add_argument("--frames", type=int, default=12)
    p.add_argument("--size", type=int, nargs=2, default=[1241, 376], metavar=("W", "H"))
    args = p.parse_args(argv)
    configure_threads(1, 1)
    W, H = args.size
    frames = list(SyntheticSource(SyntheticConfig(num_frames=args.frames, seed=3, width=W, height=H,
                                                  speed=args.speed), with_flow=False))
    cfg = load_config(KltConfig, preset_for="klt")
    variants = {
        f"klt preset ({cfg.lk_window_px} px, {cfg.lk_levels} levels)": {},
        "100 iterations": dict(iterations=100),
        "15 px window": dict(window_px=15),
        "21 px window": dict(window_px=21),
        f"{cfg.lk_levels + 1} levels": dict(levels=cfg.lk_levels + 1),
    }
    rows: dict[str, list[np.ndarray]] = {name: [] for name in variants}
    for i in range(len(frames) - 1):
        gray0, gray1 = frames[i].gray, frames[i + 1].gray
        corners = cv2.goodFeaturesToTrack(gray0, cfg.max_corners, cfg.corner_quality, 8)
        if corners is None:
            continue
        p0 = corners.reshape(-1, 2).astype(np.float64)
        truth, valid = true_positions(frames, i, i + 1, p0)
        flow = truth - p0
        length = np.linalg.norm(flow, axis=1)
        for name, override in variants.items():
            lk = dict(window_px=cfg.lk_window_px, levels=cfg.lk_levels, iterations=cfg.lk_iterations,
                      fb_threshold_px=cfg.fb_threshold_px) | override
            p1, ok = track_klt(gray0, gray1, p0, **lk)
            err = p1 - truth
            keep = valid & ok & (np.linalg.norm(err, axis=1) < 3.0) & (length > 1.0)
            along = np.sum(err[keep] * flow[keep], axis=1) / length[keep]
            rows[name].append(np.c_[along, length[keep]])
    print(f"synthetic drive {W}x{H}, {args.speed} m a frame, {args.frames} frames: KLT error along the true flow [px]")
    print(f"{'variant':32s} {'tracks':>6s} {'median':>8s} {'mean':>8s}   flow > 15 px: {'tracks':>6s} {'median':>8s} {'mean':>8s}")
    for name, parts in rows.items():
        r = np.concatenate(parts) if parts else np.zeros((0, 2))
        big = r[:, 1] > 15
        print(f"{name:32s} {len(r):6d} {np.median(r[:, 0]):+8.3f} {r[:, 0].mean():+8.3f}   {'':13s}{big.sum():6d} "
              f"{np.median(r[big, 0]):+8.3f} {r[big, 0].mean():+8.3f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
