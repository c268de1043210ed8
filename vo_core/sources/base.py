"""Frame sources: one base class with a documented contract.

Contract of every :class:`FrameSource`:

* iterating yields :class:`~vo_core.frame.Frame` objects in time order; ``Frame.index`` is the frame's
  position in the *full* underlying sequence (before ``stride``/``max_frames``), so trajectories
  and ground truth line up by index;
* ``Frame.camera.K`` is valid for ``Frame.image`` as yielded (after ``resize``; undistorted sources
  carry zero distortion) — see :mod:`vo_core.camera`;
* ``ground_truth()`` returns the N×4×4 ``T_world_cam`` of the yielded frames when the source has it
  (re-based so the first yielded frame is the identity), else None;
* ``len(source)`` is the number of frames that will be yielded (best effort for video);
* ``image(index)`` gives one frame's image as iteration would, by full-sequence index;
* problems with the input raise :class:`~vo_core.errors.InputError` *before* the first frame.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Iterator

import cv2
import numpy as np

from ..camera import Camera
from ..errors import InputError
from ..frame import Frame
from ..pose import rebase_to_first
from ..trajectory import frame_indices, poses_of, read_kitti


@dataclass
class SourceOptions:
    """Options every source accepts (``vo-run --stride/--max-frames/--resize``)."""

    stride: int = 1
    max_frames: int | None = None
    resize: tuple[int, int] | None = None  # (width, height)
    start: int = 0

    def __post_init__(self):
        if self.stride < 1:
            raise InputError(f"--stride must be >= 1, got {self.stride}")
        if self.max_frames is not None and self.max_frames < 1:
            raise InputError(f"--max-frames must be >= 1, got {self.max_frames}")
        if self.resize is not None and (self.resize[0] < 8 or self.resize[1] < 8):
            raise InputError(f"--resize {self.resize[0]}x{self.resize[1]} is too small", "use e.g. --resize 640x192")

    def selected(self, n_total: int) -> list[int]:
        """Indices of the full sequence that will be yielded."""
        idx = list(range(self.start, n_total, self.stride))
        return idx if self.max_frames is None else idx[: self.max_frames]


class FrameSource(ABC):
    """Base class; subclasses set ``name`` and implement ``_indices``, ``_load`` and ``_camera``."""

    name: str = "source"
    #: Whether the camera rides on a road vehicle, so the road under it stays at one height (what a road
    #: prior assumes: ``gtsam-ba``'s ``ground_sigma_rel``). A dashcam video or KITTI is; EuRoC (a MAV) and
    #: TUM (hand-held) are not.
    vehicle_camera: bool = True
    #: Set by sources whose raw images are distorted (a :class:`~vo_core.calib.Undistorter`); frames
    #: are remapped through it and the yielded camera has zero distortion.
    _undistorter = None

    def __init__(self, options: SourceOptions | None = None):
        self.options = options or SourceOptions()

    # --- to implement -------------------------------------------------------------------------
    @abstractmethod
    def _num_total(self) -> int:
        """Frames in the full underlying sequence."""

    @abstractmethod
    def _load(self, index: int) -> np.ndarray:
        """Raw image (uint8, H×W or H×W×3 BGR) of full-sequence frame ``index``."""

    @abstractmethod
    def _raw_camera(self) -> Camera:
        """Intrinsics of the raw images."""

    def _timestamp(self, index: int) -> float:
        return float(index)

    def _gt_raw(self) -> np.ndarray | None:
        """N_total×4×4 T_world_cam of the full sequence (any world frame), or None."""
        return None

    def _extras(self, index: int) -> dict:
        return {}

    def _undistort(self, image: np.ndarray) -> np.ndarray:
        return self._undistorter(image) if self._undistorter is not None else image

    # --- provided -----------------------------------------------------------------------------
    @property
    def indices(self) -> list[int]:
        return self.options.selected(self._num_total())

    @property
    def num_total(self) -> int:
        """Frames in the full underlying sequence (before stride/max-frames)."""
        return self._num_total()

    def __len__(self) -> int:
        return len(self.indices)

    @property
    def camera(self) -> Camera:
        """Intrinsics valid for the yielded images (resized, undistorted)."""
        cam = self._raw_camera().undistorted() if self._undistorts() else self._raw_camera()
        if self.options.resize is not None:
            cam = cam.rescaled(*self.options.resize)
        return cam

    def _undistorts(self) -> bool:
        return self._undistorter is not None

    def distortion(self) -> dict:
        """The raw images' distortion model and coefficients, and whether frames are undistorted
        (recorded in ``summary.json``)."""
        raw = self._raw_camera()
        return {"model": raw.dist_model if raw.distorted else "none", "coefficients": raw.dist.tolist(),
                "undistorted": self._undistorts() and raw.distorted}

    def warnings(self) -> list[str]:
        """One-line warnings about the input found while iterating (e.g. a video shorter than its
        container says); read them after the run."""
        return []

    def ground_truth(self) -> np.ndarray | None:
        gt = self._gt_raw()
        if gt is None:
            return None
        return rebase_to_first(np.asarray(gt)[self.indices])

    def timestamps(self) -> np.ndarray:
        return np.array([self._timestamp(i) for i in self.indices])

    def describe(self) -> dict:
        return {"source": self.name, "frames": len(self)}

    def image(self, index: int) -> np.ndarray:
        """The image of full-sequence frame ``index`` exactly as iteration yields it (undistorted,
        resized), for random access (training samples): cheap for image folders and data sets, a
        seek for video."""
        return self._image(index, self.camera)

    def _image(self, index: int, cam: Camera) -> np.ndarray:
        img = self._undistort(self._load(index))
        if self.options.resize is not None and (img.shape[1], img.shape[0]) != tuple(self.options.resize):
            img = cv2.resize(img, self.options.resize, interpolation=cv2.INTER_AREA)
        if (img.shape[1], img.shape[0]) != (cam.width, cam.height):
            raise InputError(
                f"{self.name}: frame {index} is {img.shape[1]}x{img.shape[0]} but the sequence is {cam.width}x{cam.height}",
                "all frames of a sequence must have one size (or pass --resize WxH)")
        return img

    def __iter__(self) -> Iterator[Frame]:
        cam = self.camera
        gt = self.ground_truth()
        for k, i in enumerate(self.indices):
            img = self._image(i, cam)
            yield Frame(index=i, timestamp=self._timestamp(i), image=img, camera=cam,
                        T_world_cam=None if gt is None else gt[k], extras=self._extras(i))


def read_frame_poses(path, num_frames: int, what: str) -> np.ndarray:
    """N×4×4 poses of a KITTI pose file holding exactly one line per frame of a source.

    ``what`` names the source's frames in the error (``"the folder has 51 images"``).
    """
    traj = read_kitti(path)
    P = poses_of(traj)
    if len(P) != num_frames or not np.array_equal(frame_indices(traj), np.arange(len(P))):
        raise InputError(f"{path} has poses for {len(P)} frames but {what}",
                         "pass the pose file of exactly these frames (one KITTI line per frame)")
    return P
