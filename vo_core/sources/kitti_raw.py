"""KITTI raw drives (``--kitti-raw DRIVE``) and the Eigen/Zhou split files used for training.

Layout of the raw archives (``<date>_drive_XXXX_sync.zip`` + ``<date>_calib.zip``)::

    <root>/<date>/calib_cam_to_cam.txt                 P_rect_0N, S_rect_0N (rectified size)
    <root>/<date>/<date>_drive_XXXX_sync/image_0N/data/0000000000.png …
    <root>/<date>/<date>_drive_XXXX_sync/image_0N/timestamps.txt   "2011-09-26 13:02:25.964389445"

Images of the ``_sync`` archives are rectified, so the camera is ``P_rect_0N``'s K with no
distortion. Ground truth is absent (OXTS poses are GPS/INS, not needed here).

Split files (monodepth2's ``splits/eigen_zhou/train_files.txt`` and the like) list one training
sample per line: ``2011_09_26/2011_09_26_drive_0001_sync 0000000005 l`` (``l`` = image_02,
``r`` = image_03).
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from ..errors import InputError
from .base import SourceOptions
from .images import ImageFolderSource
from .kitti import calibrated_camera

__all__ = ["KittiRawSource", "SplitEntry", "read_split", "parse_raw_timestamp"]


def parse_raw_timestamp(text: str) -> float:
    """``"2011-09-26 13:02:25.964389445"`` → seconds since the epoch (UTC; nanoseconds kept)."""
    text = text.strip()
    whole, _, frac = text.partition(".")
    try:
        base = datetime.strptime(whole, "%Y-%m-%d %H:%M:%S").replace(tzinfo=timezone.utc).timestamp()
        return base + (float("0." + frac) if frac else 0.0)
    except ValueError:
        raise InputError(f"cannot parse KITTI raw timestamp {text!r}",
                         "timestamps.txt lines look like '2011-09-26 13:02:25.964389445'") from None


class KittiRawSource(ImageFolderSource):
    """Rectified frames of one KITTI raw drive.

    Args:
        drive_dir: ``<root>/<date>/<date>_drive_XXXX_sync``.
        cam: 2 (left colour, default) or 3 (right colour); 0/1 for the gray pair.
        options: stride / max-frames / resize.
    """

    name = "kitti_raw"

    def __init__(self, drive_dir, cam: int = 2, options: SourceOptions | None = None):
        drive_dir = Path(drive_dir)
        if not drive_dir.is_dir():
            raise InputError(f"KITTI raw drive not found: {drive_dir}",
                             "pass <root>/<date>/<date>_drive_XXXX_sync to --kitti-raw")
        cam_dir = drive_dir / f"image_{int(cam):02d}"
        image_dir = cam_dir / "data"
        if not image_dir.is_dir():
            raise InputError(f"{image_dir} not found",
                             "pass a KITTI raw '_sync' drive folder (with image_02/data), or pick --cam")
        calib = drive_dir.parent / "calib_cam_to_cam.txt"
        camera = calibrated_camera(image_dir, calib, cam, f"{calib} not found",
                                   "unpack the date's calibration archive (<date>_calib.zip) beside the drive",
                                   "unpack the drive's images there")
        super().__init__(image_dir, camera, options, cam=cam)
        self.drive_dir, self.cam_index = drive_dir, int(cam)
        stamps = cam_dir / "timestamps.txt"
        if stamps.is_file():
            lines = [ln for ln in stamps.read_text().splitlines() if ln.strip()]
            if len(lines) != len(self.files):
                raise InputError(f"{stamps} has {len(lines)} lines but {image_dir} has {len(self.files)} images",
                                 "re-extract the drive (the archive is incomplete)")
            self._t = np.array([parse_raw_timestamp(ln) for ln in lines])
            self.times_path = stamps

    def describe(self) -> dict:
        return {**super().describe(), "drive": str(self.drive_dir), "cam": self.cam_index}


@dataclass(frozen=True)
class SplitEntry:
    """One line of a KITTI raw split file."""

    folder: str  # "2011_09_26/2011_09_26_drive_0001_sync"
    frame: int
    side: str  # "l" or "r"

    @property
    def cam(self) -> int:
        return 2 if self.side == "l" else 3

    def image_path(self, data_root, ext: str = ".png") -> Path:
        """``data_root/folder/image_0{2,3}/data/{frame:010d}{ext}``."""
        return Path(data_root) / self.folder / f"image_{self.cam:02d}" / "data" / f"{self.frame:010d}{ext}"

    def calib_path(self, data_root) -> Path:
        return Path(data_root) / Path(self.folder).parent / "calib_cam_to_cam.txt"


def read_split(path) -> list[SplitEntry]:
    """Parse a split file (``folder frame [l|r]`` per line; the side defaults to ``l``)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"split file not found: {path}", "check the path to e.g. splits/eigen_zhou/train_files.txt")
    out = []
    for n, line in enumerate(path.read_text().splitlines(), 1):
        toks = line.split()
        if not toks or toks[0].startswith("#"):
            continue
        side = toks[2] if len(toks) == 3 else "l"
        if len(toks) not in (2, 3) or not toks[1].isdigit() or side not in ("l", "r"):
            raise InputError(f"{path}:{n} is not a split line: {line.strip()!r}",
                             "lines look like '2011_09_26/2011_09_26_drive_0001_sync 0000000005 l'")
        out.append(SplitEntry(toks[0], int(toks[1]), side))
    if not out:
        raise InputError(f"split file {path} lists no samples", "pass a non-empty split file")
    return out
