"""Refusing rotation blocks and quaternions that are not rotations, naming the file and the line.

Every metric projects or inverts rotations, so a scaled, sheared or reflected block (or a zero
quaternion, which evo silently turns into the identity) would give numbers that mean nothing.

Tolerance: real files are written with a few decimals. The worst measured here is 1.4e-6
(``|RᵀR − I|`` max entry, IMLS-SLAM's KITTI 09 poses; KITTI's own ground truth 2.8e-7); a file
written with 3 decimals reaches ~1e-3. ``ROTATION_TOL`` = 5e-3 accepts both and still refuses a
0.5 % scale or shear.
"""

from __future__ import annotations

import numpy as np

from vo_core.errors import InputError

__all__ = ["ROTATION_TOL", "check_rotation_blocks", "check_quaternions"]

ROTATION_TOL = 5e-3

_FIX_KITTI = "write proper rotations (orthonormal, det +1) in columns r11..r33 of each 3×4 pose"


def check_rotation_blocks(R: np.ndarray, line_numbers, path) -> None:
    """Raise :class:`InputError` at the first N×3×3 block that is not a rotation within ``ROTATION_TOL``."""
    R = np.asarray(R, dtype=np.float64).reshape(-1, 3, 3)
    ortho = np.abs(np.einsum("nji,njk->nik", R, R) - np.eye(3)).max(axis=(1, 2))
    det = np.linalg.det(R)
    bad = (ortho > ROTATION_TOL) | (np.abs(det - 1.0) > ROTATION_TOL)
    if bad.any():
        k = int(np.argmax(bad))
        what = "a reflection" if det[k] < 0 else ("all zeros" if not R[k].any() else "not a rotation")
        raise InputError(f"{path}:{int(line_numbers[k])}: the rotation block is {what} (max |RᵀR − I| = "
                         f"{ortho[k]:.3g}, det = {det[k]:.3g}; {int(bad.sum())} such line(s)); nothing was computed",
                         _FIX_KITTI)


def check_quaternions(q: np.ndarray, line_numbers, path) -> None:
    """Raise :class:`InputError` at the first quaternion (N×4) whose norm is not 1 within ``ROTATION_TOL``."""
    norm = np.linalg.norm(np.asarray(q, dtype=np.float64).reshape(-1, 4), axis=1)
    bad = np.abs(norm - 1.0) > ROTATION_TOL
    if bad.any():
        k = int(np.argmax(bad))
        raise InputError(f"{path}:{int(line_numbers[k])}: the quaternion has norm {norm[k]:.3g}, not 1, so it is not "
                         f"a rotation ({int(bad.sum())} such line(s)); nothing was computed",
                         "write unit quaternions qx qy qz qw")
