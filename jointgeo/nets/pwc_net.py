"""FlowNet: PWC-Net (Sun et al. 2018) with a pure-PyTorch cost volume, full and lite widths.

Per frame a 6-level feature pyramid (1/2 … 1/64; three 3×3 LeakyReLU(0.1) convs per level, the first
with stride 2). Coarse to fine, at levels 6 … 2: upsample the coarser flow (bilinear, values rescaled,
:func:`jointgeo.geometry.resize_flow`), warp the second frame's features by it, build the cost volume
(search range 4 → 81 channels) and let the level's estimator predict a *residual* flow from
``[cost volume, first-frame features, upsampled flow]``. At level 2 the dilated context network
(dilations 1, 2, 4, 8, 16, 1) refines the flow.

Named choices where peers differ:

* estimator: PWC-Net's **densely connected** 5-layer estimator (widths 128, 128, 96, 64, 32; each layer
  sees all previous outputs), one per level (not shared);
* residual flow per level and bilinear flow upsampling instead of PWC's deconvolution (ARFlow), and
  no PWC "upfeat" input (ARFlow drops it too);
* flows are in pixels of each level, no ×20 scaling (that scaling matches supervised targets only);
* ``lite=True`` halves the estimator and context widths and keeps the pyramid: ≈ 3× fewer
  multiply-adds in the level-2 estimator and the context network, which dominate the cost (the
  dense first layer still sees the full cost volume); the CPU variant.

Images enter as RGB in [0, 1] and are normalised in :mod:`.normalize`. The same weights serve both
directions; :meth:`FlowNet.bidirectional` shares the pyramids of the two frames.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import torch
from torch import nn

from vo_core.errors import InputError

from ..geometry.warping import resize_flow, warp_with_flow
from .correlation import cost_volume
from .normalize import check_images, normalize_image

__all__ = ["FlowNetConfig", "FeaturePyramid", "DenseFlowEstimator", "ContextNetwork", "FlowNet"]

PYRAMID_CHANNELS = (16, 32, 64, 96, 128, 196)
ESTIMATOR_CHANNELS = {False: (128, 128, 96, 64, 32), True: (64, 64, 48, 32, 16)}
CONTEXT_CHANNELS = {False: (128, 128, 128, 96, 64, 32), True: (64, 64, 64, 48, 32, 16)}
CONTEXT_DILATIONS = (1, 2, 4, 8, 16, 1)


@dataclass(frozen=True)
class FlowNetConfig:
    """Mirrors ``configs/model/*.yaml`` section ``flow`` (a bad value is the user's config: InputError)."""

    lite: bool = False
    search_range: int = 4

    def __post_init__(self):
        if not 1 <= self.search_range <= 8:
            raise InputError(f"flow search_range {self.search_range} is outside 1 … 8",
                             "use PWC-Net's 4 (81-channel cost volume) unless you know better")


def _conv(c_in: int, c_out: int, stride: int = 1, dilation: int = 1, act: bool = True) -> nn.Sequential:
    layers = [nn.Conv2d(c_in, c_out, 3, stride, padding=dilation, dilation=dilation)]
    if act:
        layers.append(nn.LeakyReLU(0.1, inplace=True))
    return nn.Sequential(*layers)


class FeaturePyramid(nn.Module):
    """``B×3×H×W`` → 6 feature maps, finest (1/2) first, channels :data:`PYRAMID_CHANNELS`."""

    def __init__(self, channels=PYRAMID_CHANNELS):
        super().__init__()
        c_in, levels = 3, []
        for c in channels:
            levels.append(nn.Sequential(_conv(c_in, c, stride=2), _conv(c, c), _conv(c, c)))
            c_in = c
        self.levels = nn.ModuleList(levels)

    def forward(self, x: torch.Tensor) -> list[torch.Tensor]:
        out = []
        for level in self.levels:
            x = level(x)
            out.append(x)
        return out


class DenseFlowEstimator(nn.Module):
    """PWC-Net's densely connected estimator: ``B×C_in×h×w`` → (residual flow ``B×2×h×w``, features)."""

    def __init__(self, in_channels: int, widths):
        super().__init__()
        self.layers = nn.ModuleList()
        c = in_channels
        for w in widths:
            self.layers.append(_conv(c, w))
            c += w
        self.out_channels = c
        self.flow = _conv(c, 2, act=False)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        for layer in self.layers:
            x = torch.cat([layer(x), x], dim=1)
        return self.flow(x), x


class ContextNetwork(nn.Module):
    """Dilated convolutions over the finest estimator's features + flow → residual flow ``B×2×h×w``."""

    def __init__(self, in_channels: int, widths):
        super().__init__()
        layers, c = [], in_channels
        for w, d in zip(widths, CONTEXT_DILATIONS):
            layers.append(_conv(c, w, dilation=d))
            c = w
        layers.append(_conv(c, 2, act=False))
        self.layers = nn.Sequential(*layers)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.layers(x)


def _check_pair(img1: torch.Tensor, img2: torch.Tensor) -> None:
    """ValueError unless both images are ``B×3×H×W`` of one shape (a caller's mistake)."""
    check_images(img1, "img1")
    check_images(img2, "img2")
    if img1.shape != img2.shape:
        raise ValueError(f"flow images differ in shape: {tuple(img1.shape)} vs {tuple(img2.shape)}")


class FlowNet(nn.Module):
    """Optical flow ``img1 → img2`` (``B×3×H×W`` RGB in [0, 1]) at 5 scales, finest first.

    Output ``k`` is ``B×2×h_k×w_k`` in pixels of that scale, ``(u, v)`` order, for ``scales =
    (1, 4, 8, 16, 32)``: the refined level-2 flow upsampled to ``H×W``, then the flows of pyramid
    levels 2 … 5 (sizes ``⌈H/s⌉×⌈W/s⌉``). ``p + flow(p)`` is where pixel ``p`` of img1 is in img2.
    """

    scales = (1, 4, 8, 16, 32)
    #: pyramid levels (1 = 1/2) on which flow is estimated, coarsest first
    decoder_levels = (6, 5, 4, 3, 2)

    def __init__(self, config: FlowNetConfig | None = None, **overrides):
        super().__init__()
        self.config = replace(config or FlowNetConfig(), **overrides)
        est_w = ESTIMATOR_CHANNELS[self.config.lite]
        d = 2 * self.config.search_range + 1
        self.pyramid = FeaturePyramid(PYRAMID_CHANNELS)
        self.estimators = nn.ModuleDict({
            str(lv): DenseFlowEstimator(d * d + PYRAMID_CHANNELS[lv - 1] + 2, est_w)
            for lv in self.decoder_levels})
        finest = self.estimators[str(self.decoder_levels[-1])]
        self.context = ContextNetwork(finest.out_channels + 2, CONTEXT_CHANNELS[self.config.lite])
        for m in self.modules():
            if isinstance(m, nn.Conv2d):
                nn.init.kaiming_normal_(m.weight, a=0.1, nonlinearity="leaky_relu")
                nn.init.zeros_(m.bias)
        # Flow heads start near zero (not exactly: gradients must reach the layers below) so an untrained
        # net predicts ~zero motion instead of random flows of tens of pixels, which would make the first
        # photometric-loss steps sample far outside the image (ARFlow/UFlow start from small flows too).
        for head in [est.flow[0] for est in self.estimators.values()] + [self.context.layers[-1][0]]:
            nn.init.normal_(head.weight, std=1e-3)

    def features(self, image: torch.Tensor) -> list[torch.Tensor]:
        """The 6-level pyramid of one image (finest first)."""
        return self.pyramid(normalize_image(image))

    def decode(self, pyr1: list[torch.Tensor], pyr2: list[torch.Tensor], output_size: tuple[int, int],
               finest_level: int = 2) -> list[torch.Tensor]:
        """Flows ``1 → 2`` from two pyramids, as :meth:`forward` returns them.

        ``finest_level`` > 2 stops the coarse-to-fine pass at that pyramid level, without the context
        network: a coarser flow for a fraction of the cost (level 2 and the context network are most
        of it), for callers that refine the flow themselves (``hybrid``'s Lucas-Kanade). The list is
        then ``[that level's flow upsampled to output_size]`` + the flows of levels ``finest_level`` … 5.
        """
        if finest_level not in self.decoder_levels:
            raise ValueError(f"finest_level {finest_level} is not one of the decoder levels {self.decoder_levels}")
        flow = None
        per_level = {}
        for lv in self.decoder_levels[: self.decoder_levels.index(finest_level) + 1]:
            flow, feats = self._level(lv, pyr1, pyr2, flow)
            per_level[lv] = flow
        if finest_level == self.decoder_levels[-1]:
            flow = flow + self.context(torch.cat([feats, flow], dim=1))
            per_level[finest_level] = flow
        finest = resize_flow(flow, output_size)
        return [finest] + [per_level[lv] for lv in (2, 3, 4, 5) if lv in per_level]

    def _level(self, lv: int, pyr1: list[torch.Tensor], pyr2: list[torch.Tensor], flow: torch.Tensor | None
               ) -> tuple[torch.Tensor, torch.Tensor]:
        """One coarse-to-fine step at pyramid level ``lv``: (the level's flow, its estimator's features)."""
        f1, f2 = pyr1[lv - 1], pyr2[lv - 1]
        if flow is None:
            flow = f1.new_zeros(f1.shape[0], 2, *f1.shape[-2:])
            f2_warped = f2
        else:
            flow = resize_flow(flow, f1.shape[-2:])
            f2_warped, _ = warp_with_flow(f2, flow, padding_mode="zeros")
        cv = nn.functional.leaky_relu(cost_volume(f1, f2_warped, self.config.search_range), 0.1)
        residual, feats = self.estimators[str(lv)](torch.cat([cv, f1, flow], dim=1))
        return flow + residual, feats

    def forward(self, img1: torch.Tensor, img2: torch.Tensor) -> list[torch.Tensor]:
        _check_pair(img1, img2)
        return self.decode(self.features(img1), self.features(img2), img1.shape[-2:])

    def bidirectional(self, img1: torch.Tensor, img2: torch.Tensor
                      ) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
        """``(flows 1→2, flows 2→1)`` with one pyramid per image and one batched decoding."""
        _check_pair(img1, img2)
        B = img1.shape[0]
        pyr = self.features(torch.cat([img1, img2], dim=0))
        swapped = [torch.cat([p[B:], p[:B]], dim=0) for p in pyr]
        flows = self.decode(pyr, swapped, img1.shape[-2:])
        return [f[:B] for f in flows], [f[B:] for f in flows]
