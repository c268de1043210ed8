"""The unit that flows from a source to a front end."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .camera import Camera


@dataclass
class Frame:
    """One image with its intrinsics.

    Attributes:
        index: position in the source's full sequence (before stride), used as the trajectory key.
        timestamp: seconds.
        image: H×W (gray) or H×W×3 (BGR, OpenCV order) uint8.
        camera: intrinsics valid for ``image`` (see :mod:`vo_core.camera`).
        T_world_cam: ground-truth pose (4×4) when the source knows it, else None; the world frame
            is the first yielded frame's camera.
        extras: source-specific ground truth, e.g. the synthetic world's ``depth`` (H×W float32,
            metres along z), ``flow_fwd``/``flow_bwd`` (H×W×2 px), ``occlusion``, ``dynamic`` (H×W bool).
    """

    index: int
    timestamp: float
    image: np.ndarray
    camera: Camera
    T_world_cam: np.ndarray | None = None
    extras: dict = field(default_factory=dict)

    @property
    def gray(self) -> np.ndarray:
        """H×W uint8."""
        if self.image.ndim == 2:
            return self.image
        import cv2
        return cv2.cvtColor(self.image, cv2.COLOR_BGR2GRAY)

    @property
    def bgr(self) -> np.ndarray:
        """H×W×3 uint8."""
        if self.image.ndim == 3:
            return self.image
        import cv2
        return cv2.cvtColor(self.image, cv2.COLOR_GRAY2BGR)
