"""A folder of images (``--images DIR``), sorted by file name.

Two layouts:

* a plain folder of images (``.png``, ``.jpg``, …), natural-sorted (``img2`` before ``img10``);
  intrinsics from ``--calib``/``--fov``, timestamps from ``--times FILE``, ground truth from
  ``--gt FILE`` (KITTI poses, one line per image);
* a KITTI-style clip folder (``image_0/`` or ``image_2/``, ``times.txt``, ``poses.txt``,
  ``calib.txt`` or ``calib_*.txt`` beside them, as in ``shared/data/kitti00_f000-150_gray``):
  the same, with the files beside the images used when not given explicitly.

Every image's size is read from its header (PNG/JPEG; others are decoded) before the first frame,
so a folder of mixed sizes (or an unreadable image) fails up front, naming the first odd file.
Distorted cameras (a ``--calib`` YAML with radial-tangential or equidistant coefficients) are
undistorted to the pinhole camera with the same K, like EuRoC's frames.
"""

from __future__ import annotations

import re
import struct
from pathlib import Path

import cv2
import numpy as np

from ..calib import CameraSpec, Undistorter, load_camera, resolve_camera, unreadable
from ..camera import Camera
from ..errors import InputError
from .base import FrameSource, SourceOptions, read_frame_poses

__all__ = ["ImageFolderSource", "ListedFramesSource", "IMAGE_SUFFIXES", "list_images", "natural_key", "image_size",
           "read_times", "read_image"]

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm", ".ppm", ".webp")


def natural_key(name: str) -> tuple:
    """Sort key that orders digit runs by value: ``frame2.png`` < ``frame10.png``."""
    return tuple(int(tok) if tok.isdigit() else tok.lower() for tok in re.split(r"(\d+)", name))


def list_images(folder: Path) -> list[Path]:
    """Image files directly in ``folder``, natural-sorted by file name."""
    try:
        files = [p for p in Path(folder).iterdir() if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES]
    except PermissionError:
        raise unreadable(folder, "image folder") from None
    return sorted(files, key=lambda p: natural_key(p.name))


def _open_image(path: Path):
    try:
        return open(path, "rb")
    except PermissionError:
        raise unreadable(path, "image") from None


def _jpeg_size(f) -> tuple[int, int] | None:
    f.seek(2)
    while True:
        byte = f.read(1)
        while byte == b"\xff":
            byte = f.read(1)
        if not byte:
            return None
        marker = byte[0]
        if marker in (0xD8, 0x01) or 0xD0 <= marker <= 0xD7:  # markers without a length
            continue
        seg = f.read(2)
        if len(seg) < 2:
            return None
        length = struct.unpack(">H", seg)[0]
        if marker in (0xC0, 0xC1, 0xC2, 0xC3, 0xC5, 0xC6, 0xC7, 0xC9, 0xCA, 0xCB, 0xCD, 0xCE, 0xCF):
            data = f.read(5)
            if len(data) < 5:
                return None
            h, w = struct.unpack(">HH", data[1:5])
            return w, h
        f.seek(length - 2, 1)


def image_size(path: Path) -> tuple[int, int]:
    """``(width, height)`` of an image, from the PNG/JPEG header when possible (no decoding)."""
    path = Path(path)
    with _open_image(path) as f:
        head = f.read(24)
        if head[:8] == b"\x89PNG\r\n\x1a\n" and head[12:16] == b"IHDR":
            return struct.unpack(">II", head[16:24])
        if head[:2] == b"\xff\xd8":
            size = _jpeg_size(f)
            if size is not None:
                return size
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise InputError(f"cannot read image {path}", "remove or replace the broken file")
    return img.shape[1], img.shape[0]


def read_image(path: Path) -> np.ndarray:
    """H×W or H×W×3 (BGR) uint8; 16-bit images are scaled down, alpha dropped."""
    with _open_image(path) as f:  # read here, not by cv2.imread, so a denied read is reported as such
        data = np.frombuffer(f.read(), dtype=np.uint8)
    img = cv2.imdecode(data, cv2.IMREAD_UNCHANGED) if data.size else None
    if img is None:
        raise InputError(f"cannot read image {path}", "remove or replace the broken file")
    if img.dtype == np.uint16:
        img = (img >> 8).astype(np.uint8)
    elif img.dtype != np.uint8:
        raise InputError(f"{path} has pixel type {img.dtype}", "convert the images to 8-bit")
    if img.ndim == 3 and img.shape[2] == 4:
        img = cv2.cvtColor(img, cv2.COLOR_BGRA2BGR)
    elif img.ndim == 3 and img.shape[2] == 1:
        img = img[..., 0]
    return img


def _as_float(tok: str) -> float | None:
    try:
        return float(tok)
    except ValueError:
        return None


def read_times(path: Path, names: list[str]) -> np.ndarray:
    """Timestamps (s) for ``names`` from a times file.

    Lines are either one timestamp each (line k = image k, KITTI ``times.txt``) or two tokens,
    an image name and a timestamp in either order (``000001.png 0.10``, or TUM's
    ``1341847980.72 rgb/1341847980.72.png``); names match by file name or stem.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"times file not found: {path}", "check the --times path")
    plain: list[float] = []
    named: dict[str, float] = {}
    for n, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        toks = line.replace(",", " ").split()
        vals = [_as_float(t) for t in toks]
        if len(toks) == 1 and vals[0] is not None:
            plain.append(vals[0])
        elif len(toks) == 2 and (vals[0] is None) != (vals[1] is None):
            name, t = (toks[0], vals[1]) if vals[0] is None else (toks[1], vals[0])
            named[Path(name).name] = t
            named.setdefault(Path(name).stem, t)
        else:
            raise InputError(f"{path}:{n} is neither a timestamp nor 'name timestamp'",
                             "write one timestamp per line, or 'image_name timestamp'")
    if plain and named:
        raise InputError(f"{path} mixes bare timestamps and 'name timestamp' lines", "use one form for all lines")
    if named:
        out = []
        for name in names:
            t = named.get(name, named.get(Path(name).stem))
            if t is None:
                raise InputError(f"{path} has no timestamp for image {name}", "add a line for every image")
            out.append(t)
        times = np.array(out, dtype=np.float64)
    else:
        if len(plain) != len(names):
            raise InputError(f"{path} has {len(plain)} timestamps but the folder has {len(names)} images",
                             "pass the times file of these images (one line per image)")
        times = np.array(plain, dtype=np.float64)
    if len(times) > 1 and np.any(np.diff(times) <= 0):
        k = int(np.argmax(np.diff(times) <= 0)) + 1
        raise InputError(f"{path}: timestamps are not increasing at image {names[k]}",
                         "images are taken in file-name order; rename them or fix the times file")
    return times


def _kitti_clip_calib(folder: Path) -> Path | None:
    for name in ("calib.txt", *sorted(p.name for p in folder.glob("calib*.txt"))):
        if (folder / name).is_file():
            return folder / name
    return None


class ListedFramesSource(FrameSource):
    """Base of sources whose frames are a list of image files with timestamps (a folder, EuRoC, TUM).

    Subclasses fill, in their ``__init__``: ``files`` (paths, time order), ``_t`` (seconds per file),
    ``_cam_raw`` (intrinsics of the raw images), ``undistort`` and ``_undistorter`` (None when the
    images are used as they are; :class:`~vo_core.sources.base.FrameSource` applies it), and ``_gt``
    (N×4×4 ``T_world_cam`` per file, or None).
    """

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


class ImageFolderSource(ListedFramesSource):
    """Images of one folder, in natural file-name order.

    Args:
        folder: the image folder, or a KITTI-style clip folder holding ``image_{cam}/``.
        camera: a :class:`Camera`, a ``(w, h) -> Camera`` spec (``--fov``, a bare K), or None to use
            the clip's calibration file; None without one raises :class:`InputError`.
        options: stride / max-frames / resize.
        times: times file (see :func:`read_times`); else the clip's ``times.txt``; else the frame
            index is the timestamp.
        gt: KITTI pose file (12 numbers per line and image, or 13 with the frame index first);
            else the clip's ``poses.txt``. Poses are ``T_world_cam`` of these images.
        cam: which ``image_{cam}`` of a clip folder, and which calibration line.
    """

    name = "images"

    def __init__(self, folder, camera: CameraSpec | None = None, options: SourceOptions | None = None,
                 times=None, gt=None, cam: int = 0):
        super().__init__(options)
        folder = Path(folder)
        if not folder.is_dir():
            raise InputError(f"image folder not found: {folder}", "check the --images path")
        files = list_images(folder)
        clip = None
        if not files and (folder / f"image_{cam}").is_dir():
            clip, folder = folder, folder / f"image_{cam}"
            files = list_images(folder)
        if not files:
            raise InputError(f"no images in {folder}",
                             f"pass a folder holding {'/'.join(s[1:] for s in IMAGE_SUFFIXES[:3])} images")
        self.folder = folder
        self.files = files
        self.clip_dir = clip
        self.cam_index = int(cam)
        w, h = image_size(files[0])
        for p in files[1:]:
            ww, hh = image_size(p)
            if (ww, hh) != (w, h):
                raise InputError(f"images in {folder} have mixed sizes: {p.name} is {ww}x{hh}, "
                                 f"{files[0].name} is {w}x{h}",
                                 "put only frames of one camera in the folder (or resize them all alike)")
        if camera is None and clip is not None and _kitti_clip_calib(clip) is not None:
            camera = load_camera(_kitti_clip_calib(clip), cam, (w, h))
        self._cam_raw = resolve_camera(camera, w, h, f"--images {folder}")
        self._undistorter = Undistorter(self._cam_raw) if self._cam_raw.distorted else None
        self.undistort = self._undistorter is not None
        names = [p.name for p in files]
        if times is None and clip is not None and (clip / "times.txt").is_file():
            times = clip / "times.txt"
        self.times_path = None if times is None else Path(times)
        self._t = np.arange(len(files), dtype=np.float64) if times is None else read_times(times, names)
        if gt is None and clip is not None and (clip / "poses.txt").is_file():
            gt = clip / "poses.txt"
        self.gt_path = None if gt is None else Path(gt)
        self._gt = None if gt is None else read_frame_poses(gt, len(files), f"the folder has {len(files)} images")

    def describe(self) -> dict:
        return {**super().describe(), "folder": str(self.folder),
                "times": None if self.times_path is None else str(self.times_path),
                "ground_truth": None if self.gt_path is None else str(self.gt_path)}
