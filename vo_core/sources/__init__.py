"""Frame sources (see :mod:`vo_core.sources.base` for the contract).

Readers: :class:`VideoSource`, :class:`ImageFolderSource`, :class:`KittiOdometrySource`,
:class:`KittiRawSource`, :class:`EurocSource`, :class:`TumSource`; the synthetic drive lives in
:mod:`vo_core.sources.synthetic` and is imported only when used. :func:`open_source` /
:func:`source_from_args` pick one from keywords or command-line flags.
"""

from .base import FrameSource, SourceOptions
from .euroc import EurocSource
from .factory import add_source_arguments, open_source, source_from_args
from .images import ImageFolderSource
from .kitti import KittiOdometrySource
from .kitti_raw import KittiRawSource, SplitEntry, read_split
from .tum import TumSource
from .video import VideoSource

__all__ = [
    "FrameSource", "SourceOptions", "VideoSource", "ImageFolderSource", "KittiOdometrySource",
    "KittiRawSource", "EurocSource", "TumSource", "SplitEntry", "read_split",
    "add_source_arguments", "open_source", "source_from_args",
]
