"""Building a frame source from command-line arguments or keywords.

``vo-run`` (and every other command that reads frames) calls :func:`add_source_arguments` on its
parser and :func:`source_from_args` on the parsed arguments; scripts and tests call
:func:`open_source` with the same names as keywords. With no input given, the source is the
embedded synthetic drive.

All checks happen here or in the source constructors, so a bad input fails with one
:class:`~vo_core.errors.InputError` line before the first frame is read.

``--gt FILE`` belongs to the command (``vo-run`` defines it for its summary), so
:func:`add_source_arguments` adds it only when asked (``with_gt=True``). Where the parsed arguments
hold one, :func:`source_from_args` hands it to the sources that read ground truth in their own
layout: ``--images`` (KITTI poses, one line per image) and ``--euroc`` (body poses, converted to the
camera); for the other inputs the command evaluates it itself.
"""

from __future__ import annotations

import argparse
import re

from ..calib import camera_spec
from ..errors import InputError
from .association import load_association_config
from .base import FrameSource, SourceOptions

__all__ = ["add_source_arguments", "source_from_args", "open_source", "parse_size", "INPUT_KINDS", "GT_READERS"]

#: Input flags (argparse dest names), one of which may be given; none = the synthetic drive.
INPUT_KINDS = ("video", "images", "kitti", "kitti_raw", "euroc", "tum")
#: Default ``--cam`` per input kind (KITTI odometry's left gray camera, KITTI raw's left colour one).
_DEFAULT_CAM = {"kitti": 0, "kitti_raw": 2, "euroc": 0, "images": 0, "video": 0, "tum": 0}


def parse_size(text: str) -> tuple[int, int]:
    """``"640x192"`` → ``(640, 192)``."""
    m = re.fullmatch(r"\s*(\d+)\s*[xX×]\s*(\d+)\s*", str(text))
    if not m:
        raise InputError(f"--resize {text!r} is not WIDTHxHEIGHT", "write e.g. --resize 640x192")
    return int(m.group(1)), int(m.group(2))


#: Inputs whose source reads ``--gt`` itself (aligned to its frames, in its own frame convention).
GT_READERS = ("images", "euroc", "video")


def add_source_arguments(parser: argparse.ArgumentParser, with_gt: bool = False) -> None:
    """Add the input, intrinsics and frame-selection options to ``parser`` (``--gt`` too if asked)."""
    g = parser.add_argument_group("input (one of; none = the embedded synthetic drive)")
    x = g.add_mutually_exclusive_group()
    x.add_argument("--video", metavar="PATH", help="video file (anything OpenCV's FFmpeg decodes)")
    x.add_argument("--images", metavar="DIR",
                   help="folder of images sorted by name, or a KITTI-style clip folder with image_0/")
    x.add_argument("--kitti", metavar="ROOT", help="KITTI odometry root (with sequences/NN/); needs --seq")
    x.add_argument("--kitti-raw", metavar="DRIVE", help="KITTI raw drive folder <date>/<date>_drive_XXXX_sync")
    x.add_argument("--euroc", metavar="DIR", help="EuRoC sequence in the ASL layout (mav0/)")
    x.add_argument("--tum", metavar="DIR", help="TUM RGB-D sequence folder (rgb.txt, groundtruth.txt)")
    g.add_argument("--seq", metavar="NN", help="KITTI odometry sequence number (with --kitti)")
    g.add_argument("--times", metavar="FILE", help="timestamps of --images (one per line, or 'name timestamp')")
    if with_gt:
        g.add_argument("--gt", metavar="FILE",
                       help="ground truth: KITTI poses of --images, or body poses (ASL csv / TUM) of --euroc")
    c = parser.add_argument_group("intrinsics")
    c.add_argument("--calib", metavar="FILE",
                   help="KITTI calib.txt / projection lines / calib_cam_to_cam.txt, 3x3 K text, OpenCV or EuRoC YAML")
    c.add_argument("--cam", type=int, metavar="N",
                   help="camera index: P{N} of a KITTI calib, image_{N} (KITTI), cam{N} (EuRoC)")
    c.add_argument("--fov", type=float, metavar="DEG",
                   help="horizontal field of view to guess K for an uncalibrated video (10 < DEG < 170)")
    s = parser.add_argument_group("frame selection")
    s.add_argument("--stride", type=int, default=1, metavar="N", help="use every N-th frame")
    s.add_argument("--max-frames", type=int, metavar="N", help="stop after N frames")
    s.add_argument("--resize", metavar="WxH", help="resize frames (K is rescaled with them)")
    s.add_argument("--source-config", metavar="FILE",
                   help="YAML with the ground-truth association tolerances (configs/sources/default.yaml)")


def source_from_args(args: argparse.Namespace) -> FrameSource:
    """The :class:`FrameSource` that parsed ``args`` (from :func:`add_source_arguments`) ask for."""
    kwargs = {k: getattr(args, k, None) for k in
              (*INPUT_KINDS, "seq", "times", "calib", "cam", "fov", "stride", "max_frames",
               "resize", "source_config")}
    if any(kwargs.get(kind) is not None for kind in GT_READERS):
        kwargs["gt"] = getattr(args, "gt", None)
    return open_source(**kwargs)


def _reject(given: dict, kind: str, allowed: set[str]) -> None:
    flags = {"seq": "--seq", "times": "--times", "gt": "--gt", "calib": "--calib", "fov": "--fov",
             "cam": "--cam"}
    for key, flag in flags.items():
        if given.get(key) is not None and key not in allowed:
            what = f"--{kind.replace('_', '-')}" if kind != "synthetic" else "the synthetic drive"
            raise InputError(f"{flag} is not used with {what}",
                             f"drop {flag} (options of {what}: "
                             f"{', '.join(flags[a] for a in sorted(allowed)) or 'none'})")


def open_source(video=None, images=None, kitti=None, kitti_raw=None, euroc=None, tum=None, *,
                seq=None, times=None, gt=None, calib=None, cam=None, fov=None, stride: int = 1,
                max_frames=None, resize=None, source_config=None, synthetic_config=None) -> FrameSource:
    """Open one input by keyword, with the same names and rules as the command-line flags.

    ``resize`` is ``(w, h)`` or ``"WxH"``. No input keyword gives the synthetic drive
    (``synthetic_config`` is passed to it).
    """
    given = {"video": video, "images": images, "kitti": kitti, "kitti_raw": kitti_raw, "euroc": euroc, "tum": tum}
    chosen = [k for k, v in given.items() if v is not None]
    if len(chosen) > 1:
        raise InputError(f"several inputs given ({', '.join('--' + k.replace('_', '-') for k in chosen)})",
                         "pass exactly one input")
    kind = chosen[0] if chosen else "synthetic"
    path = given.get(kind)
    if isinstance(resize, str):
        resize = parse_size(resize)
    options = SourceOptions(stride=1 if stride is None else int(stride), max_frames=max_frames,
                            resize=None if resize is None else tuple(resize))
    opts = {"seq": seq, "times": times, "gt": gt, "calib": calib, "fov": fov, "cam": cam}
    cam_n = _DEFAULT_CAM.get(kind, 0) if cam is None else int(cam)

    if kind == "synthetic":
        _reject(opts, kind, set())
        from .synthetic import SyntheticSource  # lazy: the renderer is only needed for the demo

        return SyntheticSource(config=synthetic_config, options=options)
    if kind == "video":
        _reject(opts, kind, {"calib", "fov", "cam", "gt"})
        from .video import VideoSource

        return VideoSource(path, camera_spec(calib, cam_n, fov), options, gt=gt)
    if kind == "images":
        _reject(opts, kind, {"calib", "fov", "cam", "times", "gt"})
        from .images import ImageFolderSource

        return ImageFolderSource(path, camera_spec(calib, cam_n, fov), options, times=times, gt=gt, cam=cam_n)
    if kind == "kitti":
        _reject(opts, kind, {"seq", "cam"})
        if seq is None:
            raise InputError("--kitti needs --seq NN", "add e.g. --seq 00")
        from .kitti import KittiOdometrySource

        return KittiOdometrySource(path, seq, cam_n, options)
    if kind == "kitti_raw":
        _reject(opts, kind, {"cam"})
        from .kitti_raw import KittiRawSource

        return KittiRawSource(path, cam_n, options)
    config = load_association_config(source_config)
    if kind == "euroc":
        _reject(opts, kind, {"cam", "gt"})
        from .euroc import EurocSource

        return EurocSource(path, cam_n, options, gt=gt, config=config)
    # tum
    _reject(opts, kind, {"calib", "fov"})
    from .tum import TumSource

    return TumSource(path, options, camera=camera_spec(calib, 0, fov), config=config)
