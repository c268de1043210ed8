"""DispNet-style disparity decoder (Mayer et al. 2016) with skip connections, at 4 scales.

From the coarsest encoder feature up, each level: 3×3 conv → upsample to the next skip's size →
concatenate the encoder skip *and* (DispNet's refinement input) the coarser level's disparity,
upsampled → 3×3 conv. Sigmoid disparities come out at full, 1/2, 1/4 and 1/8 resolution.

Choices where DispNet and its successors differ (named, as the strongest peers do): nearest
upsampling followed by a convolution instead of transposed convolutions (no checkerboard artefacts),
reflection padding and ELU (monodepth2), decoder widths 16/32/64/128/256 (monodepth2).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from ..geometry.warping import ALIGN_CORNERS

__all__ = ["ConvELU", "DispNetDecoder"]


class ConvELU(nn.Sequential):
    """Reflection-padded 3×3 convolution followed by ELU."""

    def __init__(self, in_channels: int, out_channels: int):
        super().__init__(nn.ReflectionPad2d(1), nn.Conv2d(in_channels, out_channels, 3), nn.ELU(inplace=True))


class DispNetDecoder(nn.Module):
    """Encoder features (finest first, ``encoder_channels``) → 4 sigmoid disparities, finest first.

    Output ``i`` is ``B×1×(H/2^i)×(W/2^i)`` for an encoder whose first feature is at 1/2 of ``H×W``;
    the output size follows the skip sizes, so any input size works (stride-2 sizes round up).
    """

    decoder_channels = (16, 32, 64, 128, 256)
    num_scales = 4

    def __init__(self, encoder_channels=(64, 64, 128, 256, 512)):
        super().__init__()
        enc, dec = list(encoder_channels), self.decoder_channels
        self.upconv = nn.ModuleList()  # before upsampling, level 4 (coarsest) … 0
        self.iconv = nn.ModuleList()   # after concatenating skip (+ coarser disparity)
        self.dispconv = nn.ModuleDict()
        for i in range(4, -1, -1):
            in_up = enc[-1] if i == 4 else dec[i + 1]
            self.upconv.append(ConvELU(in_up, dec[i]))
            in_i = dec[i] + (enc[i - 1] if i > 0 else 0) + (1 if i < self.num_scales - 1 else 0)
            self.iconv.append(ConvELU(in_i, dec[i]))
            if i < self.num_scales:
                self.dispconv[str(i)] = nn.Sequential(nn.ReflectionPad2d(1), nn.Conv2d(dec[i], 1, 3))
        for m in self.modules():
            if isinstance(m, nn.Conv2d):
                nn.init.kaiming_normal_(m.weight, nonlinearity="relu")  # ELU ≈ ReLU for x > 0
                nn.init.zeros_(m.bias)
        # The disparity heads start near zero, so the untrained DepthNet predicts a (nearly) constant
        # depth (σ = 0.5). Measured here: with Kaiming-initialised heads the untrained depth is
        # per-pixel noise (σ std 0.29); its random parallax is worse than none, so PoseNet's
        # translation turns backwards and the disparity runs into a sigmoid bound (constant depth,
        # no gradient) within 5 Adam steps, a sink the training never leaves. A constant initial
        # depth gives a coherent expansion field against which PoseNet learns the forward motion.
        for head in self.dispconv.values():
            nn.init.normal_(head[1].weight, std=1e-3)
            nn.init.zeros_(head[1].bias)

    def forward(self, features: list[torch.Tensor], output_size: tuple[int, int]) -> list[torch.Tensor]:
        x = features[-1]
        disps: dict[int, torch.Tensor] = {}
        for k, i in enumerate(range(4, -1, -1)):
            x = self.upconv[k](x)
            size = features[i - 1].shape[-2:] if i > 0 else output_size
            x = F.interpolate(x, size=size, mode="nearest")
            parts = [x]
            if i > 0:
                parts.append(features[i - 1])
            if i + 1 in disps:
                parts.append(F.interpolate(disps[i + 1], size=size, mode="bilinear",
                                           align_corners=ALIGN_CORNERS))
            x = self.iconv[k](torch.cat(parts, dim=1))
            if i < self.num_scales:
                disps[i] = torch.sigmoid(self.dispconv[str(i)](x))
        return [disps[i] for i in range(self.num_scales)]
