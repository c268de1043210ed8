"""Pictures of what the networks see on held-back frames, written at each validation.

One PNG per validation: a row per triplet (up to four, from the last validation source — in a
fine-tuning run on a clip, the clip's held-back end), each row the centre frame, DepthNet's inverse
depth (magma, per-row scale) and the forward flow ``t → t+1`` (hue: direction, brightness:
magnitude, per-row scale). Numbers need ground truth; these pictures do not, so they are the
check a user fine-tuning on an unlabelled video has.
"""

from __future__ import annotations

import re
from pathlib import Path

import cv2
import numpy as np
import torch

__all__ = ["write_preview", "flow_to_bgr", "inverse_depth_to_bgr"]


def inverse_depth_to_bgr(depth: np.ndarray) -> np.ndarray:
    """``H×W`` depth → ``H×W×3`` uint8 BGR of 1/depth, near bright, scaled to its 95th percentile."""
    inv = 1.0 / np.maximum(depth, 1e-6)
    top = max(float(np.percentile(inv, 95)), 1e-12)
    grey = (np.clip(inv / top, 0.0, 1.0) * 255).astype(np.uint8)
    return cv2.applyColorMap(grey, cv2.COLORMAP_MAGMA)


def flow_to_bgr(flow: np.ndarray) -> np.ndarray:
    """``H×W×2`` flow (px) → ``H×W×3`` uint8 BGR: hue the direction, value the magnitude / its max."""
    mag, ang = cv2.cartToPolar(flow[..., 0].astype(np.float32), flow[..., 1].astype(np.float32))
    hsv = np.zeros((*flow.shape[:2], 3), dtype=np.uint8)
    hsv[..., 0] = (ang * (90.0 / np.pi)).astype(np.uint8)  # OpenCV hue is 0..179
    hsv[..., 1] = 255
    hsv[..., 2] = (np.clip(mag / max(float(mag.max()), 1e-6), 0.0, 1.0) * 255).astype(np.uint8)
    return cv2.cvtColor(hsv, cv2.COLOR_HSV2BGR)


@torch.no_grad()
def write_preview(depth_net, flow_net, val_set, device, folder: str | Path, label: str, iteration: int,
                  rows: int = 4) -> Path:
    """Write ``folder/{iteration:06d}_{label}.png`` (see the module docstring); returns its path."""
    last = max(t.source for t in val_set.triplets)
    chosen = [t for t in val_set.triplets if t.source == last]
    chosen = [chosen[i] for i in np.unique(np.linspace(0, len(chosen) - 1, min(rows, len(chosen))).round().astype(int))]
    modes = [net.training for net in (depth_net, flow_net)]
    depth_net.eval()
    flow_net.eval()
    lines = []
    try:
        for t in chosen:
            x = t.images.to(device)[:, None]
            depth = depth_net(x[1])[0][0, 0].float().cpu().numpy()
            flow = flow_net(x[1], x[2])[0][0].permute(1, 2, 0).float().cpu().numpy()
            rgb = (t.images[1].permute(1, 2, 0).numpy() * 255).round().clip(0, 255).astype(np.uint8)
            lines.append(np.hstack([rgb[..., ::-1], inverse_depth_to_bgr(depth), flow_to_bgr(flow)]))
    finally:
        depth_net.train(modes[0])
        flow_net.train(modes[1])
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{iteration:06d}_{re.sub(r'[^A-Za-z0-9_-]+', '-', label)}.png"
    if not cv2.imwrite(str(path), np.vstack(lines)):
        raise OSError(f"could not write {path}")
    return path
