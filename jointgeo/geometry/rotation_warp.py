"""Views of a rotated camera: the exact image a camera at the same centre, turned by ``R``, would see.

A pure rotation moves every pixel by the homography ``K R K⁻¹`` whatever the depth, so an image and
its rotated view are a pair whose relative pose is known exactly. :func:`rotated_view` makes such a
view (the rotation-equivariance term of :mod:`jointgeo.losses` trains PoseNet's rotation with it);
:func:`random_rotations` draws the rotations; :func:`valid_centre_crop` and :func:`centre_crop` cut the
border a view has past the image (replicated pixels whose width would tell the turn) from every image alike.

Frames: ``R_cam_virtual`` holds the virtual camera's axes in the real camera's (a point ``X_v`` of the
virtual camera is ``R X_v`` in the real one), the project's ``T_a_b`` convention with no translation.
Camera axes are the project's: x right, y down, z forward, so yaw is about y.
"""

from __future__ import annotations

import math

import torch

from .projection import pixel_grid, scale_intrinsics
from .so3 import so3_exp
from .warping import sample_at

__all__ = ["rotated_view", "random_rotations", "valid_centre_crop", "centre_crop"]


def rotated_view(image: torch.Tensor, K: torch.Tensor, R_cam_virtual: torch.Tensor
                 ) -> tuple[torch.Tensor, torch.Tensor]:
    """The view of ``image`` (``B×C×H×W``, intrinsics ``K`` ``B×3×3``) from the camera turned by
    ``R_cam_virtual`` (``B×3×3``): pixel ``p'`` of the view samples the image at ``K R K⁻¹ p'``.

    Returns ``(view B×C×H×W, valid B×1×H×W)``: ``valid`` is 0 where the view looks past the image (those
    pixels repeat its border, as :func:`~jointgeo.geometry.warping.sample_at` pads).
    """
    B, _, H, W = image.shape
    pix = pixel_grid(H, W, dtype=image.dtype, device=image.device).reshape(1, 2, H * W)
    homogeneous = torch.cat([pix, torch.ones_like(pix[:, :1])], dim=1).expand(B, 3, H * W)
    H_cam_virtual = K @ R_cam_virtual.to(image.dtype) @ torch.linalg.inv(K)
    p = H_cam_virtual @ homogeneous                                     # B×3×HW
    z = p[:, 2:3].clamp_min(1e-6)  # small rotations only: every ray of the view is in front of the camera
    view, valid = sample_at(image, (p[:, :2] / z).reshape(B, 2, H, W))
    return view, valid


def random_rotations(batch: int, max_deg: tuple[float, float, float], generator: torch.Generator | None = None,
                     dtype=torch.float32) -> torch.Tensor:
    """``batch×3×3`` rotations whose rotation vectors are uniform in ``±max_deg`` about x (pitch), y (yaw)
    and z (roll) of the camera."""
    limits = torch.tensor([math.radians(d) for d in max_deg], dtype=dtype)
    u = torch.rand(batch, 3, generator=generator, dtype=dtype)
    return so3_exp((2.0 * u - 1.0) * limits)


def valid_centre_crop(valid: torch.Tensor) -> tuple[int, int]:
    """``(margin_x, margin_y)`` of the largest centred crop, of the image's aspect, that every view of ``valid``
    (``B×1×H×W``, 1 where a view sees real pixels) fills."""
    H, W = valid.shape[-2:]
    all_valid = valid.amin(dim=(0, 1)) > 0.5                              # H×W
    for mx in range(W // 2):
        my = int(math.ceil(mx * H / W))
        if bool(all_valid[my:H - my, mx:W - mx].all()):
            return mx, my
    raise ValueError("no centred crop is valid in every view: the rotations are too large for the image")


def centre_crop(images: torch.Tensor, K: torch.Tensor, margin_x: int, margin_y: int
                ) -> tuple[torch.Tensor, torch.Tensor]:
    """Images ``…×C×H×W`` cut by the margins and resized back to ``H×W`` (bilinear, half-pixel convention),
    with their intrinsics ``K`` ``B×3×3``: a camera zoomed in by ``W / (W − 2·margin_x)``."""
    H, W = images.shape[-2:]
    crop = images[..., margin_y:H - margin_y, margin_x:W - margin_x]
    h, w = crop.shape[-2:]
    flat = crop.reshape(-1, *crop.shape[-3:])
    resized = torch.nn.functional.interpolate(flat, size=(H, W), mode="bilinear", align_corners=False)
    shift = torch.tensor([[1.0, 0.0, -margin_x], [0.0, 1.0, -margin_y], [0.0, 0.0, 1.0]], dtype=K.dtype,
                         device=K.device)
    return resized.reshape(*images.shape), scale_intrinsics(shift @ K, W / w, H / h)
