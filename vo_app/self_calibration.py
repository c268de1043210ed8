"""Focal-length self-calibration before a run (``vo-run --self-calibrate``).

The focal length limits every monocular front end here (README, "The focal length"): COLMAP's own
self-calibration puts the KITTI clips at 0.97-0.98 × their published fx, and a ``--fov`` guess is
further off. ``orb-map`` estimates the focal length in its local bundle adjustment; this module runs it
over the first frames of a source, then hands the chosen front end the same source with fx and fy
scaled by the estimate (the principal point kept). The first frames are decoded twice; the run that
follows is the chosen front end's own, online as always.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Iterator

import numpy as np

from baselines.local_ba import scale_focal
from baselines.orb_map import OrbMapFrontEnd
from vo_core.camera import Camera
from vo_core.errors import InputError
from vo_core.frame import Frame

__all__ = ["FocalEstimate", "FocalScaledSource", "estimate_focal_scale"]


@dataclass(frozen=True)
class FocalEstimate:
    """The focal length's estimate as a multiple of the source's fx (``scale``) and how it was made."""

    scale: float
    frames: int
    keyframes: int
    fx_given: float

    def to_json(self) -> dict:
        return {"method": "orb-map local bundle adjustment (focal_sigma)", "scale": self.scale,
                "frames": self.frames, "keyframes": self.keyframes, "fx_given": self.fx_given,
                "fx_used": self.fx_given * self.scale}


def estimate_focal_scale(source, max_frames: int = 300, progress=None, **options) -> FocalEstimate:
    """Run orb-map (its self-calibrating preset, ``options`` overriding it) over the first ``max_frames``
    frames of ``source`` (``progress(step)`` after each).

    Raises InputError when it could not build a map there (no estimate: too little texture or motion), or
    when the estimate ended at its bound (``focal_max_change``): that is no calibration to hand on.
    """
    if max_frames < 20:
        raise InputError(f"self-calibration needs at least 20 frames, got {max_frames}",
                         "pass --self-calibrate-frames 20 or more (300 by default)")
    frames = []
    for frame in source:
        frames.append(frame)
        if len(frames) >= max_frames:
            break
    frontend = OrbMapFrontEnd(**options)
    if frontend.config.focal_sigma <= 0:
        raise InputError("the orb-map preset holds the focal length (focal_sigma: 0)",
                         "set focal_sigma > 0 in configs/run/orb-map.yaml, or drop --self-calibrate")
    result = frontend.run(frames, progress=progress)
    keyframes = int(result.notes.get("keyframes", 0))
    scale = result.notes.get("focal_scale")
    if scale is None or keyframes < 3:
        raise InputError(f"self-calibration found no focal length: orb-map built no map on the first {len(frames)} "
                         "frames", "use more frames (--self-calibrate-frames), or drop --self-calibrate")
    if result.notes.get("focal_at_bound"):
        bound = result.notes["focal_max_change"]
        raise InputError(f"self-calibration ended at its bound (fx x{scale:.3f} of the given, +-{100 * bound:.0f} % "
                         f"allowed): the first {len(frames)} frames do not determine the focal length, or the given "
                         "one is farther off", "pass a closer --fov or a --calib file, or drop --self-calibrate")
    return FocalEstimate(float(scale), len(frames), keyframes, float(frames[0].camera.fx))


class FocalScaledSource:
    """``source`` with fx and fy of every frame's camera multiplied by ``scale``; everything else is the
    source's own (ground truth, timestamps, indices, description)."""

    def __init__(self, source, scale: float):
        if not np.isfinite(scale) or scale <= 0:
            raise InputError(f"a focal-length scale must be positive, got {scale}", "check the estimate")
        self._source = source
        self.scale = float(scale)

    def __getattr__(self, name):
        return getattr(self._source, name)

    def __len__(self) -> int:
        return len(self._source)

    @property
    def camera(self) -> Camera:
        cam = self._source.camera
        return replace(cam, K=scale_focal(cam.K, self.scale))

    def __iter__(self) -> Iterator[Frame]:
        given = scaled = None  # the last frame's camera (one per source, as a rule) and its scaled copy
        for frame in self._source:
            if frame.camera is not given:
                given, scaled = frame.camera, replace(frame.camera, K=scale_focal(frame.camera.K, self.scale))
            yield replace(frame, camera=scaled)
