"""Optical-flow files: the KITTI 2015 16-bit PNG and the Middlebury ``.flo``.

* KITTI PNG (devkit ``readme.txt``, ``io_flow.h``): 3-channel uint16, ``u = (R − 2¹⁵)/64``,
  ``v = (G − 2¹⁵)/64``, ``valid = B > 0``. OpenCV reads channels as BGR, hence the reversal below.
* ``.flo`` (Middlebury, Baker et al. 2011): float32 tag 202021.25 ('PIEH'), int32 width, int32
  height, then H×W×2 float32 (u, v) row-major, little-endian.

Flows are H×W×2 float64 arrays ``(u, v)`` in pixels; validity is an H×W bool mask.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from vo_core.errors import InputError

__all__ = ["read_kitti_flow_png", "write_kitti_flow_png", "read_flo", "write_flo", "FLO_TAG"]

FLO_TAG = 202021.25


def read_kitti_flow_png(path) -> tuple[np.ndarray, np.ndarray]:
    """(H×W×2 flow in px, H×W valid mask) from a KITTI flow PNG."""
    path = Path(path)
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise InputError(f"cannot read flow PNG {path}", "check the path")
    if img.dtype != np.uint16 or img.ndim != 3 or img.shape[2] != 3:
        raise InputError(f"{path} is not a KITTI flow PNG (need 3-channel 16-bit, got {img.dtype} {img.shape})",
                         "pass a KITTI 2015 flow_occ/flow_noc PNG")
    b, g, r = (img[..., c].astype(np.float64) for c in range(3))
    flow = np.stack([(r - 2.0 ** 15) / 64.0, (g - 2.0 ** 15) / 64.0], axis=-1)
    return flow, b > 0


def write_kitti_flow_png(path, flow: np.ndarray, valid: np.ndarray | None = None) -> None:
    """Write H×W×2 flow (px) as a KITTI PNG; values are rounded to 1/64 px and clipped to ±512 px."""
    flow = np.asarray(flow, dtype=np.float64)
    if flow.ndim != 3 or flow.shape[2] != 2:
        raise ValueError(f"flow must be H×W×2, got {flow.shape}")
    valid = np.all(np.isfinite(flow), axis=-1) if valid is None else np.asarray(valid, dtype=bool)
    enc = np.clip(np.round(np.nan_to_num(flow) * 64.0 + 2.0 ** 15), 0, 2 ** 16 - 1).astype(np.uint16)
    img = np.stack([valid.astype(np.uint16), enc[..., 1], enc[..., 0]], axis=-1)  # B, G, R
    if not cv2.imwrite(str(path), img):
        raise InputError(f"cannot write {path}", "check that the folder exists and is writable")


def read_flo(path) -> np.ndarray:
    """H×W×2 flow from a Middlebury ``.flo`` file."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f".flo file not found: {path}", "check the path")
    data = path.read_bytes()
    if len(data) < 12 or np.frombuffer(data[:4], "<f4")[0] != np.float32(FLO_TAG):
        raise InputError(f"{path} is not a .flo file (bad tag)", "pass a Middlebury .flo flow file")
    w, h = (int(x) for x in np.frombuffer(data[4:12], "<i4"))
    if w <= 0 or h <= 0 or len(data) != 12 + 8 * w * h:
        raise InputError(f"{path}: header says {w}x{h} but the file has {len(data) - 12} data bytes",
                         "the file is truncated or corrupt")
    return np.frombuffer(data[12:], "<f4").reshape(h, w, 2).astype(np.float64)


def write_flo(path, flow: np.ndarray) -> None:
    flow = np.asarray(flow)
    if flow.ndim != 3 or flow.shape[2] != 2:
        raise ValueError(f"flow must be H×W×2, got {flow.shape}")
    h, w = flow.shape[:2]
    Path(path).write_bytes(np.array([FLO_TAG], "<f4").tobytes() + np.array([w, h], "<i4").tobytes()
                           + np.ascontiguousarray(flow, dtype="<f4").tobytes())
