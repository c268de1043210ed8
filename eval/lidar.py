"""Sparse depth maps from KITTI Velodyne scans.

A Velodyne point ``X_velo`` (homogeneous 4-vector) projects into the left colour camera (cam 2) as
``x = P2 · R0_rect · Tr_velo_to_cam · X_velo`` (KITTI object/raw devkit, ``readme.txt``), with the
pixel ``(x₀/x₂, x₁/x₂)`` and depth ``x₂`` (``P2``'s third row is ``[0 0 1 t]``, so ``x₂`` is the
rectified camera-2 depth plus a few mm).

Pixel convention: rounded to the nearest pixel with origin at the centre of the top-left pixel
(:mod:`vo_core.camera`). monodepth2's ``generate_depth_map`` subtracts a further 1 (a leftover of
MATLAB's 1-based indexing); ``index_shift=-1`` reproduces its maps. Where several points land in one
pixel the nearest is kept (as monodepth2 does); points behind the sensor (``x_velo < 0``) or with
non-positive depth are dropped.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vo_core.errors import InputError

__all__ = ["read_kitti_calib", "read_velodyne", "velo_to_image_matrix", "project_velodyne", "lidar_depth_map"]


def read_kitti_calib(path) -> dict[str, np.ndarray]:
    """``KEY: numbers`` lines of a KITTI calibration file → flat float64 arrays."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"calibration file not found: {path}", "check the path")
    out = {}
    for line in path.read_text().splitlines():
        if ":" not in line:
            continue
        key, vals = line.split(":", 1)
        try:
            out[key.strip()] = np.array([float(x) for x in vals.split()], dtype=np.float64)
        except ValueError:
            continue  # e.g. calib_time in raw-drive files
    return out


def read_velodyne(path) -> np.ndarray:
    """N×4 float32 ``(x, y, z, reflectance)`` of a KITTI ``velodyne/*.bin``."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"Velodyne scan not found: {path}", "check the path")
    data = np.fromfile(path, dtype=np.float32)
    if data.size % 4:
        raise InputError(f"{path} has {data.size} floats, not a multiple of 4", "pass a KITTI velodyne .bin")
    return data.reshape(-1, 4)


def _as4x4(flat: np.ndarray, what: str) -> np.ndarray:
    """A 3×3 (9 numbers) or 3×4 (12 numbers) calibration entry as a 4×4 matrix."""
    if flat.size not in (9, 12):
        raise InputError(f"calibration entry {what} has {flat.size} numbers, not 9 or 12", "pass a KITTI calib file")
    M = np.eye(4)
    if flat.size == 9:
        M[:3, :3] = flat.reshape(3, 3)
    else:
        M[:3, :4] = flat.reshape(3, 4)
    return M


def velo_to_image_matrix(calib: dict, cam: int = 2) -> np.ndarray:
    """3×4 ``P_cam · R0_rect · Tr_velo_to_cam`` from a parsed KITTI object calibration."""
    keys = (f"P{cam}", "R0_rect", "Tr_velo_to_cam")
    missing = [k for k in keys if k not in calib]
    if missing:
        raise InputError(f"calibration lacks {', '.join(missing)}", "pass a KITTI object/raw calib with P2, R0_rect, Tr_velo_to_cam")
    if calib[keys[0]].size != 12:
        raise InputError(f"calibration entry {keys[0]} has {calib[keys[0]].size} numbers, not 12", "pass a KITTI calib file")
    P = calib[keys[0]].reshape(3, 4)
    return P @ _as4x4(calib["R0_rect"], "R0_rect") @ _as4x4(calib["Tr_velo_to_cam"], "Tr_velo_to_cam")


def project_velodyne(points: np.ndarray, P_velo_to_img: np.ndarray) -> np.ndarray:
    """N×3 ``(u, v, depth)`` of the N×(3|4) Velodyne points in front of the sensor (x_velo ≥ 0)."""
    pts = np.asarray(points, dtype=np.float64)[:, :3]
    pts = pts[pts[:, 0] >= 0.0]
    x = np.concatenate([pts, np.ones((len(pts), 1))], axis=1) @ np.asarray(P_velo_to_img, dtype=np.float64).T
    x = x[x[:, 2] > 0.0]
    return np.stack([x[:, 0] / x[:, 2], x[:, 1] / x[:, 2], x[:, 2]], axis=1)


def lidar_depth_map(points: np.ndarray, P_velo_to_img: np.ndarray, width: int, height: int,
                    index_shift: int = 0) -> np.ndarray:
    """H×W float64 sparse depth (m), 0 where no point projects; the nearest point wins per pixel
    (monodepth2 ``kitti_utils.generate_depth_map``, up to its ``-1`` pixel shift: ``index_shift``)."""
    uvz = project_velodyne(points, P_velo_to_img)
    u = np.round(uvz[:, 0]).astype(np.int64) + index_shift
    v = np.round(uvz[:, 1]).astype(np.int64) + index_shift
    ok = (u >= 0) & (v >= 0) & (u < width) & (v < height)
    u, v, z = u[ok], v[ok], uvz[ok, 2]
    depth = np.full((height, width), np.inf)
    np.minimum.at(depth, (v, u), z)
    depth[np.isinf(depth)] = 0.0
    return depth
