"""The naive speed floor: frame-to-frame ORB odometry in the fewest lines OpenCV allows.

What anyone writes first: ORB (2000 features) on every frame, brute-force Hamming matching with a
cross-check against the previous frame, 5-point RANSAC (``cv2.findEssentialMat``) and
``cv2.recoverPose``, unit translation per frame. No keyframes, no scale, no checks. It is the floor
that ``benchmarks/bench_frontends.py`` times in the same process as monovo's front ends: a front end
slower than this is paying for its bookkeeping, not for its geometry.
"""

from __future__ import annotations

import cv2
import numpy as np

__all__ = ["naive_orb_odometry"]


def naive_orb_odometry(grays: list[np.ndarray], K: np.ndarray, n_features: int = 2000) -> np.ndarray:
    """N×4×4 ``T_world_cam`` (unit steps) of gray frames ``grays`` (H×W uint8) with intrinsics ``K``."""
    orb = cv2.ORB_create(n_features)
    matcher = cv2.BFMatcher(cv2.NORM_HAMMING, crossCheck=True)
    poses = [np.eye(4)]
    prev_kp, prev_des = orb.detectAndCompute(grays[0], None)
    for gray in grays[1:]:
        kp, des = orb.detectAndCompute(gray, None)
        T = np.eye(4)
        if prev_des is not None and des is not None:
            matches = matcher.match(prev_des, des)
            if len(matches) >= 8:
                p0 = np.float64([prev_kp[m.queryIdx].pt for m in matches])
                p1 = np.float64([kp[m.trainIdx].pt for m in matches])
                E, mask = cv2.findEssentialMat(p0, p1, K, cv2.RANSAC, 0.999, 1.0)
                if E is not None and E.shape == (3, 3):
                    _, R, t, _ = cv2.recoverPose(E, p0, p1, K, mask=mask)
                    # recoverPose gives T_cur_prev; the step is its inverse, T_prev_cur.
                    T[:3, :3], T[:3, 3] = R.T, -R.T @ t.ravel()
        poses.append(poses[-1] @ T)
        prev_kp, prev_des = kp, des
    return np.stack(poses)
