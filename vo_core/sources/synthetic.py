"""The synthetic drive as a frame source (``vo-run`` with no input, and every test's backbone).

Frames carry the world's exact ground truth in ``Frame.extras``: ``depth`` (H×W float32, m along
z; ``config.far`` on sky), ``sky`` (H×W bool), ``flow_fwd`` / ``flow_bwd`` (H×W×2 float32, (x, y)
px), ``occlusion_fwd`` / ``occlusion_bwd`` (H×W bool) and ``dynamic`` (H×W bool); see
:class:`vo_core.synthetic.SyntheticFrame`.

* **Stride.** Flows and occlusions always refer to the neighbours in the *full* sequence (frame
  ``index ± 1``), not to the previous/next *yielded* frame; ``flow_fwd`` is None on the drive's
  last frame and ``flow_bwd`` on its first.
* **Resize.** Frames are rendered directly at ``--resize WxH`` (no image resampling), with
  ``camera.rescaled(W, H)`` of the configured camera, exactly as the contract of
  :class:`~vo_core.sources.base.FrameSource` prescribes.
"""

from __future__ import annotations

import numpy as np

from ..camera import Camera
from ..synthetic import SyntheticConfig, SyntheticWorld
from .base import FrameSource, SourceOptions

__all__ = ["SyntheticSource", "EXTRA_KEYS"]

#: Ground-truth maps every synthetic frame carries in ``Frame.extras``.
EXTRA_KEYS = ("depth", "sky", "flow_fwd", "flow_bwd", "occlusion_fwd", "occlusion_bwd", "dynamic")


class SyntheticSource(FrameSource):
    """Frames of a :class:`~vo_core.synthetic.SyntheticWorld`.

    Args:
        config: scene parameters (default: :class:`SyntheticConfig` defaults, which mirror
            ``configs/run/synthetic.yaml``).
        options: stride / max_frames / resize / start.
        with_flow: render flows and occlusions (the extras then lack nothing); False is faster and
            leaves them None.
    """

    name = "synthetic"

    def __init__(self, config: SyntheticConfig | None = None, options: SourceOptions | None = None,
                 with_flow: bool = True):
        super().__init__(options)
        self.world = SyntheticWorld(config)
        self.with_flow = with_flow
        self._last = None  # (index, SyntheticFrame) of the latest render, shared by _load/_extras

    @classmethod
    def from_yaml(cls, path, options: SourceOptions | None = None, with_flow: bool = True) -> "SyntheticSource":
        """A source for the scene parameters in a YAML file (e.g. ``configs/run/synthetic.yaml``)."""
        return cls(SyntheticConfig.from_yaml(path), options, with_flow)

    @property
    def config(self) -> SyntheticConfig:
        return self.world.config

    def _num_total(self) -> int:
        return self.world.num_frames

    def _raw_camera(self) -> Camera:
        return self.world.camera

    def _size(self) -> tuple[int, int]:
        cam = self.camera
        return cam.width, cam.height

    def _render(self, index: int):
        if self._last is None or self._last[0] != index:
            self._last = (index, self.world.render(index, *self._size(), flow=self.with_flow))
        return self._last[1]

    def _load(self, index: int) -> np.ndarray:
        return self._render(index).image

    def _extras(self, index: int) -> dict:
        frame = self._render(index)
        return {key: frame[key] for key in EXTRA_KEYS}

    def _timestamp(self, index: int) -> float:
        return float(index) / self.config.fps

    def _gt_raw(self) -> np.ndarray:
        return self.world.poses()

    def describe(self) -> dict:
        c = self.config
        return {**super().describe(), "seed": c.seed, "size": list(self._size()),
                "moving_objects": c.num_moving_objects}
