"""DepthNet: ResNet18 encoder + DispNet-style decoder; depth maps at 4 scales, finest first."""

from __future__ import annotations

from dataclasses import dataclass, replace

import torch
from torch import nn

from vo_core.errors import InputError

from .depth_decoder import DispNetDecoder
from .normalize import normalize_image
from .resnet_encoder import ResNet18Encoder

__all__ = ["DepthNetConfig", "DepthNet", "disp_to_depth"]


@dataclass(frozen=True)
class DepthNetConfig:
    """Mirrors ``configs/model/*.yaml`` section ``depth``. Depth range in metres (monodepth2's KITTI
    defaults); the scale is only meaningful up to the monocular ambiguity. A bad value is the user's
    config: :class:`~vo_core.errors.InputError`."""

    min_depth: float = 0.1
    max_depth: float = 100.0

    def __post_init__(self):
        if not (0 < self.min_depth < self.max_depth):
            raise InputError(f"depth range [{self.min_depth}, {self.max_depth}] is not 0 < min < max",
                             "set model depth.min_depth below depth.max_depth, both positive")


def disp_to_depth(sigmoid: torch.Tensor, min_depth: float, max_depth: float
                  ) -> tuple[torch.Tensor, torch.Tensor]:
    """monodepth2's mapping of a sigmoid output ``σ ∈ (0, 1)`` to ``(disparity, depth)``.

    ``disparity = 1/max_depth + (1/min_depth − 1/max_depth)·σ`` and ``depth = 1/disparity``, so depth
    stays inside ``(min_depth, max_depth)`` and is linear in σ in inverse depth (where a sigmoid's
    resolution is well spent: near objects get fine steps, far ones coarse).
    """
    min_disp, max_disp = 1.0 / max_depth, 1.0 / min_depth
    disparity = min_disp + (max_disp - min_disp) * sigmoid
    return disparity, 1.0 / disparity


class DepthNet(nn.Module):
    """Monocular depth: ``image B×3×H×W`` (RGB in [0, 1]) → list of 4 depth maps, finest first.

    Map ``i`` is ``B×1×⌈H/2^i⌉×⌈W/2^i⌉`` (the first is ``H×W``), metres within the configured range;
    ``scales`` lists the down-sampling factors ``(1, 2, 4, 8)``.
    """

    scales = (1, 2, 4, 8)

    def __init__(self, config: DepthNetConfig | None = None, **overrides):
        super().__init__()
        self.config = replace(config or DepthNetConfig(), **overrides)
        self.encoder = ResNet18Encoder(in_channels=3)
        self.decoder = DispNetDecoder(ResNet18Encoder.num_channels)

    def sigmoid_disparities(self, image: torch.Tensor) -> list[torch.Tensor]:
        """The decoder's raw sigmoid outputs (4, finest first), before :func:`disp_to_depth`."""
        return self.decoder(self.encoder(normalize_image(image)), output_size=image.shape[-2:])

    def forward(self, image: torch.Tensor) -> list[torch.Tensor]:
        cfg = self.config
        return [disp_to_depth(s, cfg.min_depth, cfg.max_depth)[1] for s in self.sigmoid_disparities(image)]
