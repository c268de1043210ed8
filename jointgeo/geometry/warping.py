"""Inverse warping with ``grid_sample`` and flow resizing (torch, batched).

``align_corners=False`` is used for every resampling in ``jointgeo`` (``grid_sample`` and
``F.interpolate``). Why: it is the half-pixel convention of ``cv2.resize`` and of
:meth:`vo_core.camera.Camera.rescaled` (a pixel centre ``u`` maps to ``(u + 0.5)·s − 0.5``), so resized
images, rescaled intrinsics and rescaled flows agree; under it a displacement scales by exactly
``W'/W`` (with ``align_corners=True`` it would be ``(W'−1)/(W−1)``, inconsistent with the camera).
Pixel coordinates keep the project convention (pixel centres at integers), so a coordinate ``x`` is
normalised as ``(2x + 1)/W − 1``.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from .projection import pixel_grid

__all__ = ["ALIGN_CORNERS", "pixels_to_normalized", "sample_at", "warp_with_flow", "resize_flow"]

ALIGN_CORNERS = False


def pixels_to_normalized(pixels: torch.Tensor, height: int, width: int) -> torch.Tensor:
    """``B×2×h×w`` pixel coordinates (u, v) → ``B×h×w×2`` ``grid_sample`` grid for an ``H×W`` image."""
    u = (2.0 * pixels[:, 0] + 1.0) / width - 1.0
    v = (2.0 * pixels[:, 1] + 1.0) / height - 1.0
    return torch.stack([u, v], dim=-1)


def sample_at(image: torch.Tensor, pixels: torch.Tensor, padding_mode: str = "border"
              ) -> tuple[torch.Tensor, torch.Tensor]:
    """Bilinearly sample ``image`` (``B×C×H×W``) at ``pixels`` (``B×2×h×w``, (u, v) in its pixels).

    Returns ``(sampled B×C×h×w, valid B×1×h×w float)``; ``valid`` is 1 where the sample lies inside the
    span of pixel centres, ``0 ≤ u ≤ W−1`` and ``0 ≤ v ≤ H−1``, i.e. where every bilinear tap is a real
    pixel (border padding alone would silently repeat edge pixels there).
    """
    H, W = image.shape[-2:]
    grid = pixels_to_normalized(pixels, H, W).to(image.dtype)
    sampled = F.grid_sample(image, grid, mode="bilinear", padding_mode=padding_mode,
                            align_corners=ALIGN_CORNERS)
    u, v = pixels[:, 0:1], pixels[:, 1:2]
    valid = (u >= 0) & (u <= W - 1) & (v >= 0) & (v <= H - 1)
    return sampled, valid.to(image.dtype)


def warp_with_flow(image_other: torch.Tensor, flow_ref_other: torch.Tensor,
                   padding_mode: str = "border") -> tuple[torch.Tensor, torch.Tensor]:
    """Reconstruct the reference frame from the other one: ``I'_ref(p) = I_other(p + F(p))``.

    Args:
        image_other: ``B×C×H×W`` image (or feature map) of the frame the flow points *into*.
        flow_ref_other: ``B×2×h×w`` flow from the reference frame to the other, in pixels of ``image_other``
            (``h×w`` is usually ``H×W``).
    Returns ``(warped B×C×h×w, valid B×1×h×w)`` as :func:`sample_at`.
    """
    h, w = flow_ref_other.shape[-2:]
    pixels = pixel_grid(h, w, dtype=flow_ref_other.dtype, device=flow_ref_other.device) + flow_ref_other
    return sample_at(image_other, pixels, padding_mode)


def resize_flow(flow: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """Resize a ``B×2×h×w`` flow to ``size = (H, W)`` and rescale its values into pixels of the new size.

    Bilinear, ``align_corners=False``; u is scaled by ``W/w`` and v by ``H/h``.
    """
    h, w = flow.shape[-2:]
    H, W = size
    if (H, W) == (h, w):
        return flow
    out = F.interpolate(flow, size=(H, W), mode="bilinear", align_corners=ALIGN_CORNERS)
    scale = torch.tensor([W / w, H / h], dtype=flow.dtype, device=flow.device).view(1, 2, 1, 1)
    return out * scale
