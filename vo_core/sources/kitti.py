"""KITTI odometry (``--kitti ROOT --seq NN``).

Layout (the official ``data_odometry_{gray,color,calib,poses}`` archives unpacked into one root)::

    ROOT/sequences/NN/image_0/000000.png …   (image_1 right gray, image_2/3 colour)
    ROOT/sequences/NN/calib.txt               P0: … P3: (rectified 3×4 projections)
    ROOT/sequences/NN/times.txt               one timestamp (s) per frame
    ROOT/poses/NN.txt                         ground truth, seqs 00-10 only

KITTI's poses are ``T_world_cam0`` of the left gray camera. For another camera N the rectified
projection ``P_N = K [I | t_N]`` gives the offset ``X_camN = X_cam0 + t_N``, so
``T_world_camN = T_world_cam0 @ T_cam0_camN`` with ``T_cam0_camN = [I | −t_N]`` (most peers use
cam0's poses for image_2 unchanged; the 6 cm lever arm is small but not zero).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..calib import load_camera, read_keyed_matrices
from ..errors import InputError
from .base import SourceOptions, read_frame_poses
from .images import ImageFolderSource, image_size, list_images

__all__ = ["KittiOdometrySource", "camera_offset_from_projection", "calibrated_camera"]


def camera_offset_from_projection(P: np.ndarray) -> np.ndarray:
    """``T_cam0_camN`` (4×4) of a rectified KITTI camera with projection ``P`` (3×4)."""
    P = np.asarray(P, dtype=np.float64).reshape(3, 4)
    t = np.linalg.solve(P[:, :3], P[:, 3])  # X_camN = X_cam0 + t
    T = np.eye(4)
    T[:3, 3] = -t
    return T


def calibrated_camera(image_dir: Path, calib: Path, cam: int, no_calib: str, no_calib_fix: str,
                      no_images_fix: str):
    """The camera of KITTI calibration file ``calib``'s line for ``cam``, sized like the first image
    of ``image_dir``; a missing ``calib`` is ``InputError(no_calib, no_calib_fix)``, a folder without
    images ``no images in DIR`` with ``no_images_fix`` (odometry sequences and raw drives alike)."""
    if not calib.is_file():
        raise InputError(no_calib, no_calib_fix)
    files = list_images(image_dir)
    if not files:
        raise InputError(f"no images in {image_dir}", no_images_fix)
    return load_camera(calib, cam, image_size(files[0]))


class KittiOdometrySource(ImageFolderSource):
    """Frames of one KITTI odometry sequence, with ``calib.txt``, ``times.txt`` and GT when present.

    Args:
        root: dataset root holding ``sequences/`` (and ``poses/``).
        seq: sequence number, ``"00"`` or ``0``.
        cam: 0 (left gray, default), 1 (right gray), 2 (left colour), 3 (right colour).
        options: stride / max-frames / resize.
    """

    name = "kitti"

    def __init__(self, root, seq, cam: int = 0, options: SourceOptions | None = None):
        root = Path(root)
        if not root.is_dir():
            raise InputError(f"KITTI root not found: {root}", "check the --kitti path")
        try:
            seq = f"{int(seq):02d}"
        except (TypeError, ValueError):
            raise InputError(f"--seq must be a sequence number like 00, got {seq!r}") from None
        seq_dir = root / "sequences" / seq
        if not seq_dir.is_dir():
            have = sorted(p.name for p in (root / "sequences").glob("*") if p.is_dir()) \
                if (root / "sequences").is_dir() else []
            raise InputError(f"no sequence {seq} under {root / 'sequences'}",
                             f"pass --seq one of {', '.join(have)}" if have
                             else "pass the root that holds sequences/NN/image_0 (KITTI odometry layout)")
        image_dir = seq_dir / f"image_{cam}"
        if not image_dir.is_dir():
            raise InputError(f"{image_dir} not found",
                             "unpack the images of that camera, or pick --cam 0 (gray) / 2 (colour)")
        calib = seq_dir / "calib.txt"
        camera = calibrated_camera(image_dir, calib, cam, f"{seq_dir} has no calib.txt",
                                   "unpack KITTI's data_odometry_calib archive into the same root",
                                   "unpack the sequence's images there")
        times = seq_dir / "times.txt"
        super().__init__(image_dir, camera, options, times=times if times.is_file() else None, cam=cam)
        self.root, self.seq, self.cam_index = root, seq, int(cam)
        gt_path = root / "poses" / f"{seq}.txt"
        if gt_path.is_file():
            gt = read_frame_poses(gt_path, len(self.files), f"the sequence has {len(self.files)} images")
            if cam != 0:
                T_cam0_camN = camera_offset_from_projection(read_keyed_matrices(calib)[f"P{cam}"])
                gt = gt @ T_cam0_camN[None]
            self.gt_path, self._gt = gt_path, gt

    def describe(self) -> dict:
        return {**super().describe(), "root": str(self.root), "seq": self.seq,
                "cam": self.cam_index}
