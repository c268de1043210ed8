"""The paper's convolutional attention module over motion feature maps (its Sec. "Transformer
Architecture in Pose Estimation").

Each motion (backward ``t → t−1`` and forward ``t → t+1``) is described by the last feature map of
the pose encoder. Q, K and V come from fully connected layers on that map, the motions attend to each
other with ``softmax(Q Kᵀ / √d) V``, and four convolutions turn the fused map into a 6-vector
correction of each motion's base pose.

Resolution independence (the authors' code sizes its fully connected layers for 832×256 only): every
motion map is first average-pooled to a *fixed* ``pool_size`` grid, so the fully connected layers see
``C·p·q`` inputs at any image size; we pool rather than attend over channels because the pooled map
keeps the coarse spatial layout (where the image moves) that distinguishes rotation from translation.
The fused ``d``-vector is read back as a ``(d/(p·q))×p×q`` map for the convolutions.

The last convolution is zero-initialised so the module starts as a no-op and the pose network starts
as plain SfMLearner; it learns to correct from there (the usual practice for added residual branches).
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

__all__ = ["MotionAttention"]


class MotionAttention(nn.Module):
    """``B×N×C×h×w`` motion maps (N motions, any ``h×w``) → ``B×N×6`` pose corrections (unscaled)."""

    def __init__(self, in_channels: int = 256, pool_size: tuple[int, int] = (2, 4), dim: int = 128,
                 conv_channels: int = 64):
        super().__init__()
        p, q = pool_size
        if p < 1 or q < 1 or dim % (p * q) != 0:
            raise ValueError(f"attention dim {dim} is not a multiple of the pooled grid {p}×{q}")
        self.pool_size = (p, q)
        self.dim = dim
        flat = in_channels * p * q
        self.query = nn.Linear(flat, dim)
        self.key = nn.Linear(flat, dim)
        self.value = nn.Linear(flat, dim)
        c = dim // (p * q)
        self.convs = nn.Sequential(
            nn.Conv2d(c, conv_channels, 3, padding=1), nn.ReLU(inplace=True),
            nn.Conv2d(conv_channels, conv_channels, 3, padding=1), nn.ReLU(inplace=True),
            nn.Conv2d(conv_channels, conv_channels, 3, padding=1), nn.ReLU(inplace=True),
            nn.Conv2d(conv_channels, 6, 1),
        )
        for m in self.convs:
            if isinstance(m, nn.Conv2d):
                nn.init.kaiming_normal_(m.weight, nonlinearity="relu")
                nn.init.zeros_(m.bias)
        nn.init.zeros_(self.convs[-1].weight)

    def attention_weights(self, motions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(A B×N×N, fused B×N×d)``: ``A = softmax(QKᵀ/√d)`` over keys, ``fused = A V``."""
        B, N, C, h, w = motions.shape
        pooled = F.adaptive_avg_pool2d(motions.reshape(B * N, C, h, w), self.pool_size)
        tokens = pooled.reshape(B, N, -1)
        q, k, v = self.query(tokens), self.key(tokens), self.value(tokens)
        A = torch.softmax(q @ k.transpose(1, 2) / math.sqrt(self.dim), dim=-1)
        return A, A @ v

    def forward(self, motions: torch.Tensor) -> torch.Tensor:
        if motions.dim() != 5:
            raise ValueError(f"motion maps must be B×N×C×h×w, got shape {tuple(motions.shape)}")
        B, N = motions.shape[:2]
        _, fused = self.attention_weights(motions)
        p, q = self.pool_size
        maps = fused.reshape(B * N, self.dim // (p * q), p, q)
        return self.convs(maps).mean(dim=(2, 3)).reshape(B, N, 6)
