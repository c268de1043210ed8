"""The one input normalisation of every jointgeo network.

Images enter the networks as ``B×3×H×W`` float RGB in ``[0, 1]`` and are mapped to
``(x − 0.45) / 0.225`` (monodepth2's constants: roughly zero-mean, unit-variance for driving imagery;
the same scalar for the three channels, so channel order does not matter for it).
"""

from __future__ import annotations

import torch

IMAGE_MEAN = 0.45
IMAGE_STD = 0.225


def check_images(image: torch.Tensor, name: str = "image") -> None:
    """ValueError unless ``image`` is a ``B×3×H×W`` tensor (a caller's mistake, not the user's input)."""
    if not isinstance(image, torch.Tensor):
        raise TypeError(f"{name} must be a torch.Tensor, got {type(image).__name__}")
    if image.dim() != 4 or image.shape[1] != 3:
        raise ValueError(f"{name} must be B×3×H×W RGB, got shape {tuple(image.shape)}")


def normalize_image(image: torch.Tensor) -> torch.Tensor:
    """``B×3×H×W`` in ``[0, 1]`` → the networks' input scale (ValueError for another shape)."""
    check_images(image)
    return (image - IMAGE_MEAN) / IMAGE_STD
