"""A video file (``--video PATH``): anything OpenCV's bundled FFmpeg decodes.

Frames are streamed (one decoded frame in memory at a time); ``stride`` skips with ``grab()``
(no colour conversion of skipped frames). Timestamps are the container's presentation times
(``CAP_PROP_POS_MSEC``), falling back to ``index / fps`` where the container gives none.
``len()`` comes from the container's frame count and is a best effort: some containers do not
store it exactly, and iteration stops at the real end of the stream. A stream that ends before the
frames the container promised (a truncated or damaged file) is reported: ``warnings()`` after the
run, and ``container_frames``/``frames_decoded``/``truncated`` in ``describe()``.
A distorted ``--calib`` camera is undistorted (:class:`~vo_core.calib.Undistorter`), maps built once.

The file is opened and its first frame decoded in the constructor, so an unreadable or empty video
fails before the first frame with an :class:`~vo_core.errors.InputError`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterator

import cv2
import numpy as np

from ..calib import CameraSpec, Undistorter, resolve_camera, unreadable
from ..camera import Camera
from ..errors import InputError
from ..frame import Frame
from .base import FrameSource, SourceOptions, read_frame_poses

__all__ = ["VideoSource"]


class VideoSource(FrameSource):
    """Frames of a video file.

    Args:
        path: the video file.
        camera: a :class:`Camera` (fitted to the video size: rescaled for the same aspect ratio),
            a ``(w, h) -> Camera`` spec (``--fov``/``--calib``), or None, which raises
            :class:`InputError` asking for one: a video carries no intrinsics.
        options: stride / max-frames / resize.
    """

    name = "video"

    def __init__(self, path, camera: CameraSpec | None, options: SourceOptions | None = None, gt=None):
        super().__init__(options)
        path = Path(path)
        if not path.is_file():
            raise InputError(f"video not found: {path}", "check the --video path")
        try:  # OpenCV reports a denied read as "cannot open"; say what it is
            with open(path, "rb") as f:
                head = f.read(4096)
        except PermissionError:
            raise unreadable(path, "video") from None
        if _looks_like_text(head):
            # FFmpeg's tty demuxer "decodes" any text file as a video of rendered characters.
            raise InputError(f"{path} is a text file, not a video",
                             "pass a video file (mp4, avi, mkv, ...) to --video, or frames with --images DIR")
        self.path = path
        cap = self._open()
        try:
            ok, first = cap.read()
            if not ok or first is None:
                raise InputError(f"{path} has no decodable frame (empty or not a video OpenCV can read)",
                                 "re-encode it (e.g. ffmpeg -i IN -c:v libx264 OUT.mp4) or extract the frames "
                                 "and use --images DIR")
            self.fps = float(cap.get(cv2.CAP_PROP_FPS) or 0.0)
            count = int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
            #: frames the container says it holds (None: it stores no count)
            self.container_frames = count if count > 0 else None
            if count <= 0:
                # Some streams (raw .h264, some .mkv) store no count: count by grabbing once.
                count = 1
                while cap.grab():
                    count += 1
        finally:
            cap.release()
        self._size = (first.shape[1], first.shape[0])
        self._frame_count = count
        #: frames the last iteration got from the stream (read or skipped), None before one
        self.frames_decoded: int | None = None
        self.truncated = False
        self._cam = resolve_camera(camera, *self._size, f"--video {path}")
        #: KITTI poses of the video's frames (one line per frame, frame i of the video on line i)
        self.gt_path = None if gt is None else Path(gt)
        self._gt = None if gt is None else read_frame_poses(self.gt_path, self._frame_count,
                                                             f"the video {self.path} has {self._frame_count}")
        self._undistorter = Undistorter(self._cam) if self._cam.distorted else None

    def _gt_raw(self):
        return self._gt

    def _open(self) -> cv2.VideoCapture:
        cap = cv2.VideoCapture(str(self.path))
        if not cap.isOpened():
            cap.release()
            raise InputError(f"cannot open video {self.path} (unknown or corrupt format)",
                             "re-encode it (e.g. ffmpeg -i IN -c:v libx264 OUT.mp4) or use --images DIR")
        return cap

    # FrameSource hooks (random access is not how videos are read; see __iter__).
    def _num_total(self) -> int:
        return self._frame_count

    def _load(self, index: int) -> np.ndarray:
        cap = self._open()
        try:
            cap.set(cv2.CAP_PROP_POS_FRAMES, index)
            ok, img = cap.read()
        finally:
            cap.release()
        if not ok:
            raise InputError(f"{self.path}: cannot decode frame {index}", "re-encode the video")
        return img

    def _raw_camera(self) -> Camera:
        return self._cam

    def _timestamp(self, index: int) -> float:
        return index / self.fps if self.fps > 0 else float(index)

    def __iter__(self) -> Iterator[Frame]:
        cam = self.camera
        wanted = self.indices
        if not wanted:
            return
        wanted_set, last = set(wanted), wanted[-1]
        gt, wanted_pos = self.ground_truth(), {idx: k for k, idx in enumerate(wanted)}
        cap = self._open()
        i, stream_ended = 0, False
        self.truncated = False
        try:
            prev_t = -np.inf
            while i <= last:
                if i not in wanted_set:
                    if not cap.grab():
                        stream_ended = True
                        break
                    i += 1
                    continue
                ok, img = cap.read()
                if not ok:
                    stream_ended = True
                    break
                if self._undistorter is not None and (img.shape[1], img.shape[0]) != self._size:
                    # the remap would force any size to the maps' size
                    raise InputError(f"{self.path}: frame {i} is {img.shape[1]}x{img.shape[0]}, "
                                     f"the video started at {self._size[0]}x{self._size[1]}",
                                     "re-encode the video at one frame size (the calibration is for one size)")
                img = self._undistort(img)
                t_ms = cap.get(cv2.CAP_PROP_POS_MSEC)
                # Containers without timing report 0 for every frame; keep time increasing.
                t = t_ms / 1000.0 if t_ms and t_ms / 1000.0 > prev_t else self._timestamp(i)
                prev_t = t
                if self.options.resize is not None:
                    img = cv2.resize(img, self.options.resize, interpolation=cv2.INTER_AREA)
                if (img.shape[1], img.shape[0]) != (cam.width, cam.height):
                    raise InputError(f"{self.path}: frame {i} is {img.shape[1]}x{img.shape[0]}, "
                                     f"the video started at {self._size[0]}x{self._size[1]}",
                                     "pass --resize WxH to bring all frames to one size")
                yield Frame(index=i, timestamp=t, image=img, camera=cam,
                            T_world_cam=None if gt is None else gt[wanted_pos[i]])
                i += 1
        finally:
            cap.release()
            self.frames_decoded = i
            # The stream ended before the last wanted frame: fewer frames than the container promised.
            self.truncated = stream_ended and i < self._frame_count

    def warnings(self) -> list[str]:
        if not self.truncated:
            return []
        return [f"{self.path}: the container promised {self._frame_count} frames but only {self.frames_decoded} "
                f"decoded (the file is truncated or damaged); the run covers frames 0-{self.frames_decoded - 1} only"]

    def describe(self) -> dict:
        return {**super().describe(), "path": str(self.path), "fps": self.fps,
                "size": list(self._size), "container_frames": self.container_frames,
                "frames_decoded": self.frames_decoded, "truncated": self.truncated,
                "ground_truth": None if self.gt_path is None else str(self.gt_path)}


def _looks_like_text(head: bytes) -> bool:
    """True for the start of a text file: every container and raw stream OpenCV reads holds binary
    (NUL or non-UTF-8) bytes in its first kilobytes."""
    if not head or b"\x00" in head:
        return False
    try:
        head.decode("utf-8")
    except UnicodeDecodeError as err:
        if err.start < len(head) - 4:  # not just a character cut at the end of the read
            return False
    return True
