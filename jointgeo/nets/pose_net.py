"""PoseNet: the SfMLearner pose CNN on image pairs plus the paper's convolutional attention module.

Output convention (the project's, :mod:`vo_core.pose`): for the triplet ``(I_{t−1}, I_t, I_{t+1})``
``forward`` returns ``(T_backward, T_forward) = (T_t_{t−1}, T_t_{t+1})``, each ``B×4×4``: the pose of
the neighbouring camera in camera ``t`` (it maps points of camera ``t±1`` into camera ``t``; equal to
``vo_core.pose.relative_pose(T_world_t, T_world_{t±1})``), which is what
:func:`jointgeo.geometry.rigid_flow` takes as ``T_ref_other``.

Design:

* The encoder sees one *pair* ``[I_a, I_b]`` (6 channels), as in the paper ("the input of FlowNet and
  PoseNet are … two images"), always in temporal order (``a`` before ``b``, as monodepth2 feeds
  them): 7 stride-2 convolutions (16, 32, 64, 128, 256, 256, 256 channels; kernels 7, 5, 3, …,
  SfMLearner) give the motion feature map of ``a → b``; a 1×1 convolution to 6 numbers, a spatial
  mean and a 0.01 output scale (SfMLearner) give the pose vector ``[t, w]`` of ``T_a_b``
  (translation, axis-angle), mapped to SE(3) by the exact exponential.
* The triplet runs the encoder on ``(I_{t−1}, I_t)`` and ``(I_t, I_{t+1})`` in one batch and inverts
  the first: ``T_t_{t−1} = inv(T_{t−1}_t)``. Why temporal order (measured here, training from
  scratch): fed ``(I_t, I_{t−1})`` and ``(I_t, I_{t+1})``, PoseNet has to tell the two neighbours apart
  from the images before it can say anything, which took ~500 iterations even with supervision;
  in temporal order both pairs show the same forward motion, so the constant-velocity prior of a
  driving camera is one bias and the depth can learn against it from the first iterations.
  The attention module lets the two motion maps attend to each other and adds its (equally
  scaled) correction.
* :meth:`PoseNet.pairwise` runs the same encoder on one pair; attention then has a single token, for
  which ``softmax`` is 1 and the fused value is that motion's own ``V`` — exactly what two equal
  tokens give, so the pairwise path uses the trained weights without a separate head (a test
  checks the equivalence).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import torch
from torch import nn

from vo_core.errors import InputError

from ..geometry.so3 import invert_pose, pose_vec_to_mat
from .attention import MotionAttention
from .normalize import normalize_image

__all__ = ["PoseNetConfig", "PoseEncoder", "PoseNet"]


@dataclass(frozen=True)
class PoseNetConfig:
    """Mirrors ``configs/model/*.yaml`` section ``pose``; a bad value is the user's config, an
    :class:`~vo_core.errors.InputError` (the modules below raise ValueError for code's mistakes)."""

    attention: bool = True
    attention_pool: tuple[int, int] = (2, 4)
    attention_dim: int = 128
    #: SfMLearner's scale of the raw 6-vector (keeps initial motions small: ~cm, ~0.5°).
    output_scale: float = 0.01

    def __post_init__(self):
        object.__setattr__(self, "attention_pool", tuple(int(v) for v in self.attention_pool))
        if len(self.attention_pool) != 2 or self.output_scale <= 0:
            raise InputError(f"pose config attention_pool={self.attention_pool}, "
                             f"output_scale={self.output_scale} is invalid",
                             "give attention_pool as [rows, cols] and a positive output_scale")
        p, q = self.attention_pool
        if self.attention and (p < 1 or q < 1 or self.attention_dim % (p * q) != 0):
            raise InputError(f"attention_dim {self.attention_dim} is not a multiple of the pooled grid {p}×{q}",
                             "choose model pose.attention_dim divisible by the product of attention_pool")


class PoseEncoder(nn.Module):
    """SfMLearner's 7 stride-2 ReLU convolutions: ``B×6×H×W`` → ``B×256×⌈H/128⌉×⌈W/128⌉``."""

    channels = (16, 32, 64, 128, 256, 256, 256)
    kernels = (7, 5, 3, 3, 3, 3, 3)

    def __init__(self, in_channels: int = 6):
        super().__init__()
        layers, c_in = [], in_channels
        for c, k in zip(self.channels, self.kernels):
            layers += [nn.Conv2d(c_in, c, k, stride=2, padding=k // 2), nn.ReLU(inplace=True)]
            c_in = c
        self.layers = nn.Sequential(*layers)
        for m in self.layers:
            if isinstance(m, nn.Conv2d):
                nn.init.kaiming_normal_(m.weight, nonlinearity="relu")
                nn.init.zeros_(m.bias)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.layers(x)


class PoseNet(nn.Module):
    """Relative camera motion from image triplets (training) or pairs (online front end)."""

    def __init__(self, config: PoseNetConfig | None = None, **overrides):
        super().__init__()
        self.config = replace(config or PoseNetConfig(), **overrides)
        self.encoder = PoseEncoder(in_channels=6)
        self.pose_head = nn.Conv2d(PoseEncoder.channels[-1], 6, 1)
        nn.init.kaiming_normal_(self.pose_head.weight, nonlinearity="linear")
        nn.init.zeros_(self.pose_head.bias)
        self.attention = (MotionAttention(PoseEncoder.channels[-1], self.config.attention_pool,
                                          self.config.attention_dim) if self.config.attention else None)

    def motion_vectors(self, pairs: list[tuple[torch.Tensor, torch.Tensor]]) -> torch.Tensor:
        """``B×N×6`` pose vectors ``[t, w]`` of ``T_a_b`` for N image pairs ``(a, b)`` (``B×3×H×W`` each)."""
        shapes = sorted({tuple(x.shape) for pair in pairs for x in pair})
        if len(shapes) > 1:
            raise ValueError(f"PoseNet's images differ in shape: {shapes}")
        B, N = pairs[0][0].shape[0], len(pairs)
        stacked = torch.cat([torch.cat([normalize_image(a), normalize_image(b)], dim=1) for a, b in pairs], dim=0)
        motion_maps = self.encoder(stacked)                                  # (N·B)×C×h×w
        vec = self.pose_head(motion_maps).mean(dim=(2, 3)).reshape(N, B, 6).transpose(0, 1)
        if self.attention is not None:
            maps = motion_maps.reshape(N, B, *motion_maps.shape[1:]).transpose(0, 1)  # B×N×C×h×w
            vec = vec + self.attention(maps)
        return self.config.output_scale * vec

    def forward(self, prev: torch.Tensor, cur: torch.Tensor, next: torch.Tensor
                ) -> tuple[torch.Tensor, torch.Tensor]:
        """``(T_t_{t−1}, T_t_{t+1})``, each ``B×4×4``, for images ``B×3×H×W`` in [0, 1]."""
        vec = self.motion_vectors([(prev, cur), (cur, next)])
        return invert_pose(pose_vec_to_mat(vec[:, 0])), pose_vec_to_mat(vec[:, 1])

    def pairwise(self, img_a: torch.Tensor, img_b: torch.Tensor) -> torch.Tensor:
        """``T_a_b`` (``B×4×4``): the pose of camera b in camera a, from two ``B×3×H×W`` images, ``a``
        the earlier frame (the order PoseNet is trained in)."""
        return pose_vec_to_mat(self.motion_vectors([(img_a, img_b)])[:, 0])
