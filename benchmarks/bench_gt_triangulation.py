"""How much scale a clip's tracks carry from one baseline to the next when the poses are exact.

``python benchmarks/bench_gt_triangulation.py [--clips kitti00 kitti01 synth25] [--gap 4] [--focal-scale 0.977]``

Protocol, per start frame i of the clip (the clips of ``bench_real_clips.py``): Shi-Tomasi corners of
frame i are followed by pyramidal Lucas-Kanade (21 px window, 4 levels, forward-backward 0.5 px)
through frame i + 2·gap; those alive are triangulated from the **ground-truth** poses of frames i and
i + gap (``cv2.triangulatePoints``; kept under 1 px reprojection in both and 1° of parallax); frame
i + 2·gap is posed from them by PnP-RANSAC (1 px) started at frame i + gap; its step from frame i + gap
is compared with the ground truth's. A ratio of 1 means the tracks and the ground truth agree on the
scale; every map-based estimator (orb-map, the bundle-adjustment back end) chains exactly this step,
so a clip whose median ratio sits above 1 inflates their scale whatever the estimator. The rotation
error of the PnP pose against ground truth is printed beside it. ``--focal-scale S`` triangulates and
poses with the clip's fx and fy × S (COLMAP's self-calibration puts KITTI 00 / 01 at 0.972 / 0.977 of the
published fx): a ratio that comes to 1 there was the focal length's, not the tracks'.
Nothing is asserted here.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import cv2
import numpy as np

from bench_real_clips import CLIPS, SYNTHETIC_CLIPS, default_data_dir, open_clip
from baselines.local_ba import scale_focal
from baselines.local_map import project
from baselines.opencv_vo import track_klt
from vo_core.pose import invert, make_pose, rotation_angle_deg


def step_ratios(frames, gt: np.ndarray, K: np.ndarray, gap: int) -> tuple[np.ndarray, np.ndarray]:
    """(PnP step / ground-truth step, PnP rotation error in degrees) per usable start frame."""
    gray = [f.gray for f in frames]
    ratios, rot_err = [], []
    for i in range(len(gray) - 2 * gap):
        pts = cv2.goodFeaturesToTrack(gray[i], 2000, 0.01, 8)
        if pts is None:
            continue
        track = [pts.reshape(-1, 2)]
        alive = np.ones(len(track[0]), dtype=bool)
        for k in range(i, i + 2 * gap):
            nxt, ok = track_klt(gray[k], gray[k + 1], track[-1], window_px=21, levels=4, iterations=30,
                                fb_threshold_px=0.5)
            track.append(nxt)
            alive &= ok
        a, b, c = track[0][alive], track[gap][alive], track[2 * gap][alive]
        T_a, T_b, T_c = gt[i], gt[i + gap], gt[i + 2 * gap]  # T_world_cam
        P_a, P_b = K @ invert(T_a)[:3], K @ invert(T_b)[:3]
        Xh = cv2.triangulatePoints(P_a, P_b, a.T.astype(np.float64), b.T.astype(np.float64))
        X = (Xh[:3] / Xh[3]).T
        (uv_a, z_a), (uv_b, z_b) = project(X, T_a, K), project(X, T_b, K)
        ray_a, ray_b = X - T_a[:3, 3], X - T_b[:3, 3]
        cos = np.sum(ray_a * ray_b, axis=1) / (np.linalg.norm(ray_a, axis=1) * np.linalg.norm(ray_b, axis=1))
        good = ((np.linalg.norm(uv_a - a, axis=1) < 1.0) & (np.linalg.norm(uv_b - b, axis=1) < 1.0) & (z_a > 0)
                & (z_b > 0) & (np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))) > 1.0))
        if good.sum() < 30:
            continue
        T_cw = invert(T_b)
        rvec, _ = cv2.Rodrigues(T_cw[:3, :3])
        ok, rvec, tvec, _ = cv2.solvePnPRansac(X[good], c[good].astype(np.float64), K, None, rvec,
                                               T_cw[:3, 3].copy(), True, 200, 1.0, 0.999)
        if not ok:
            continue
        R, _ = cv2.Rodrigues(rvec)
        T_est = invert(make_pose(R, tvec.ravel()))
        ratios.append(np.linalg.norm(T_est[:3, 3] - T_b[:3, 3]) / np.linalg.norm(T_c[:3, 3] - T_b[:3, 3]))
        rot_err.append(rotation_angle_deg(T_est[:3, :3].T @ T_c[:3, :3]))
    return np.array(ratios), np.array(rot_err)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--clips", nargs="+", default=["kitti00", "kitti01", "synth25"], choices=[*CLIPS, *SYNTHETIC_CLIPS])
    p.add_argument("--gap", type=int, default=4, help="frames between the triangulating views and to the posed one")
    p.add_argument("--max-frames", type=int, default=80, help="start frames come from the clip's first N frames")
    p.add_argument("--data", type=Path, default=default_data_dir())
    p.add_argument("--focal-scale", type=float, default=1.0, help="fx and fy of the clip's K x this")
    args = p.parse_args(argv)
    cv2.setNumThreads(1)
    print(f"gap {args.gap}: PnP step / ground-truth step from points triangulated on ground-truth poses; "
          f"K's focal x{args.focal_scale}")
    print(f"{'clip':8s} {'n':>4s} {'median':>8s} {'mean':>8s} {'p10':>7s} {'p90':>7s} {'rot err [deg]':>14s}")
    for name in args.clips:
        clip = open_clip(name, args.data, args.max_frames)
        gt = clip.ground_truth()
        if gt is None:
            print(f"{name:8s} no ground truth")
            continue
        K = scale_focal(clip.frames[0].camera.K, args.focal_scale)
        ratios, rot = step_ratios(clip.frames, np.asarray(gt), K, args.gap)
        if len(ratios) == 0:
            print(f"{name:8s} no usable start frame")
            continue
        print(f"{name:8s} {len(ratios):4d} {np.median(ratios):8.4f} {ratios.mean():8.4f} "
              f"{np.percentile(ratios, 10):7.3f} {np.percentile(ratios, 90):7.3f} {np.median(rot):14.3f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
