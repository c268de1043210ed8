"""Base of sources whose frames are a list of image files with timestamps (EuRoC, TUM).

Subclasses fill, in their ``__init__``: ``files`` (paths, time order), ``_t`` (seconds per file),
``_cam_raw`` (intrinsics of the raw images), ``undistort`` and ``_undistorter`` (None when the
images are used as they are; :class:`~vo_core.sources.base.FrameSource` applies it), and ``_gt``
(N×4×4 ``T_world_cam`` per file, or None).
"""

from __future__ import annotations

import numpy as np

from ..camera import Camera
from .base import FrameSource
from .images import read_image


class ListedFramesSource(FrameSource):
    files: list
    _t: np.ndarray
    _cam_raw: Camera
    undistort: bool = False
    _gt: np.ndarray | None = None

    def _num_total(self) -> int:
        return len(self.files)

    def _load(self, index: int) -> np.ndarray:
        return read_image(self.files[index])

    def _raw_camera(self) -> Camera:
        return self._cam_raw

    def _timestamp(self, index: int) -> float:
        return float(self._t[index])

    def _gt_raw(self):
        return self._gt
