"""The one pose convention of monovo, written once and used everywhere.

* A pose is a 4×4 float64 homogeneous matrix ``T_a_b`` that maps points expressed in
  frame ``b`` into frame ``a``: ``X_a = T_a_b @ X_b``.
* Trajectories store ``T_world_cam`` (camera-to-world) for every frame; the world frame is the
  first frame's camera, so the first pose is the identity.
* Cameras follow the OpenCV/KITTI optical convention: x right, y down, z forward.
* The *relative pose* between frames i and j is ``T_i_j = inv(T_world_i) @ T_world_j``: the pose of
  camera j in camera i. It maps points of camera j into camera i. A front end that estimates the
  motion from frame i to frame j reports ``T_i_j``; composing is ``T_world_j = T_world_i @ T_i_j``.
* OpenCV's ``recoverPose`` returns ``(R, t)`` with ``X_j = R X_i + t``, i.e. ``T_j_i``; invert it.
* Rotations as vectors are axis-angle (so(3)); :func:`so3_exp` / :func:`so3_log` are exact.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "identity", "make_pose", "invert", "compose", "relative_pose", "rebase_to_first",
    "so3_exp", "so3_log", "pose_from_vector", "pose_to_vector", "rotation_angle_deg", "skew",
    "project_to_so3",
]


def identity() -> np.ndarray:
    return np.eye(4)


def make_pose(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """4×4 pose from a 3×3 rotation and a translation (3,)."""
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = np.asarray(t, dtype=np.float64).reshape(3)
    return T


def invert(T: np.ndarray) -> np.ndarray:
    """Inverse of a rigid (or similarity-free) pose, ``...×4×4``; exact for SE(3)."""
    T = np.asarray(T, dtype=np.float64)
    R = T[..., :3, :3]
    t = T[..., :3, 3:]
    Ti = np.zeros_like(T)
    Rt = np.swapaxes(R, -1, -2)
    Ti[..., :3, :3] = Rt
    Ti[..., :3, 3:] = -Rt @ t
    Ti[..., 3, 3] = 1.0
    return Ti


def compose(*poses: np.ndarray) -> np.ndarray:
    """``compose(A, B, C) = A @ B @ C``."""
    out = np.eye(4)
    for p in poses:
        out = out @ p
    return out


def relative_pose(T_world_i: np.ndarray, T_world_j: np.ndarray) -> np.ndarray:
    """``T_i_j = inv(T_world_i) @ T_world_j``: camera j expressed in camera i."""
    return invert(T_world_i) @ np.asarray(T_world_j, dtype=np.float64)


def rebase_to_first(poses: np.ndarray) -> np.ndarray:
    """Re-express N×4×4 ``T_world_cam`` so that the first pose is the identity."""
    poses = np.asarray(poses, dtype=np.float64)
    return invert(poses[0])[None] @ poses


def skew(v: np.ndarray) -> np.ndarray:
    """``[v]×`` for v of shape (3,)."""
    x, y, z = np.asarray(v, dtype=np.float64).reshape(3)
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def so3_exp(w: np.ndarray) -> np.ndarray:
    """Rodrigues' formula, exact; w is an axis-angle vector (3,), angle = |w| in radians."""
    w = np.asarray(w, dtype=np.float64).reshape(3)
    theta = float(np.linalg.norm(w))
    W = skew(w)
    if theta < 1e-8:
        return np.eye(3) + W + 0.5 * W @ W  # second-order Taylor, exact to float64 here
    return np.eye(3) + np.sin(theta) / theta * W + (1 - np.cos(theta)) / theta**2 * W @ W


def project_to_so3(R: np.ndarray) -> np.ndarray:
    """Nearest rotation (SVD); real pose files are often slightly non-orthonormal."""
    U, _, Vt = np.linalg.svd(np.asarray(R, dtype=np.float64))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    return U @ D @ Vt


def so3_log(R: np.ndarray) -> np.ndarray:
    """Axis-angle vector of a rotation, robust near 0 and π and to slight non-orthonormality."""
    R = project_to_so3(R)
    cos = np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)
    theta = float(np.arccos(cos))
    vee = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if theta < 1e-6:
        return 0.5 * vee
    if np.pi - theta < 1e-4:
        # Near π the antisymmetric part vanishes; read the axis from the symmetric part.
        B = (R + np.eye(3)) / 2.0
        axis = np.sqrt(np.clip(np.diag(B), 0.0, None))
        k = int(np.argmax(axis))
        axis = B[k] / axis[k]
        axis /= np.linalg.norm(axis)
        if np.dot(axis, vee) < 0:
            axis = -axis
        return theta * axis
    return theta / (2.0 * np.sin(theta)) * vee


def rotation_angle_deg(R: np.ndarray) -> float:
    """Rotation angle of R in degrees (robust, never NaN): :func:`rotation_angles_deg` of one."""
    return float(rotation_angles_deg(R)[0])


def rotation_angles_deg(R: np.ndarray) -> np.ndarray:
    """(M,) rotation angles in degrees of M×3×3 (or one 3×3) rotations, the norm of
    :func:`so3_log`'s rotation vector of each, in one batch (a 1591-pair RPE took 0.37 s one matrix
    at a time)."""
    R = np.asarray(R, dtype=np.float64).reshape(-1, 3, 3)
    U, _, Vt = np.linalg.svd(R)
    flip = np.sign(np.linalg.det(U @ Vt))
    U = U.copy()
    U[:, :, 2] *= flip[:, None]  # U @ diag(1, 1, det) @ Vt, the nearest rotation
    R = U @ Vt
    theta = np.arccos(np.clip((np.trace(R, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0))
    vee = np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], axis=1)
    # As so3_log: below 1e-6 rad the angle is read from the antisymmetric part (arccos is coarse there).
    return np.degrees(np.where(theta < 1e-6, 0.5 * np.linalg.norm(vee, axis=1), theta))


def pose_from_vector(v: np.ndarray) -> np.ndarray:
    """6-vector ``[tx, ty, tz, wx, wy, wz]`` (translation, axis-angle) → 4×4 pose."""
    v = np.asarray(v, dtype=np.float64).reshape(6)
    return make_pose(so3_exp(v[3:]), v[:3])


def pose_to_vector(T: np.ndarray) -> np.ndarray:
    """4×4 pose → ``[tx, ty, tz, wx, wy, wz]``."""
    T = np.asarray(T, dtype=np.float64)
    return np.concatenate([T[:3, 3], so3_log(T[:3, :3])])
