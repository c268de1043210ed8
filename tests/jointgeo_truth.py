"""Exact ground truth of a synthetic triplet as the tensors the jointgeo losses take (test helper).

Shared by ``test_masks.py`` and ``test_losses.py``: frames ``i−1, i, i+1`` of a seeded synthetic drive
rendered at one resolution, with GT depth of the three frames, GT poses ``T_t_{t−1}``, ``T_t_{t+1}``,
GT flows of the centre frame and its GT occlusion and dynamic masks.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from jointgeo.geometry import resize_flow
from jointgeo.losses import Predictions
from vo_core.pose import relative_pose
from vo_core.synthetic import SyntheticConfig, SyntheticWorld


@dataclass
class Truth:
    images: tuple  # (prev, cur, next) 1×3×H×W RGB [0, 1]
    K: torch.Tensor  # 1×3×3
    depth: tuple  # (prev, cur, next) 1×1×H×W metres
    pose_bwd: torch.Tensor  # 1×4×4 T_t_{t−1}
    pose_fwd: torch.Tensor  # 1×4×4 T_t_{t+1}
    flow_bwd: torch.Tensor  # 1×2×H×W
    flow_fwd: torch.Tensor
    occlusion_bwd: torch.Tensor  # 1×1×H×W bool
    occlusion_fwd: torch.Tensor
    dynamic: torch.Tensor  # 1×1×H×W bool
    sky: torch.Tensor


def render_truth(index: int = 15, width: int = 416, height: int = 128, seed: int = 1,
                 num_frames: int = 40, world: SyntheticWorld | None = None) -> Truth:
    world = world or SyntheticWorld(SyntheticConfig(num_frames=num_frames, seed=seed))
    frames = [world.render(j, width, height) for j in (index - 1, index, index + 1)]

    def image(f):
        return torch.from_numpy(np.ascontiguousarray(f.image[..., ::-1])).permute(2, 0, 1)[None].float() / 255

    def plane(a):
        return torch.from_numpy(np.asarray(a))[None, None]

    def flow(a):
        return torch.from_numpy(a).permute(2, 0, 1)[None].float()

    c = frames[1]
    pose = lambda j: torch.from_numpy(relative_pose(world.pose(index), world.pose(j))).float()[None]  # noqa: E731
    return Truth(images=tuple(image(f) for f in frames), K=torch.from_numpy(c.K).float()[None],
                 depth=tuple(plane(f.depth).float() for f in frames),
                 pose_bwd=pose(index - 1), pose_fwd=pose(index + 1),
                 flow_bwd=flow(c.flow_bwd), flow_fwd=flow(c.flow_fwd),
                 occlusion_bwd=plane(c.occlusion_bwd), occlusion_fwd=plane(c.occlusion_fwd),
                 dynamic=plane(c.dynamic), sky=plane(c.sky))


def depth_pyramid(depth: torch.Tensor, scales: int = 4) -> list[torch.Tensor]:
    """GT depth at DepthNet's 4 output sizes (nearest: no blending of sky with near surfaces)."""
    H, W = depth.shape[-2:]
    return [depth] + [F.interpolate(depth, size=(-(-H // 2 ** s), -(-W // 2 ** s)), mode="nearest")
                      for s in range(1, scales)]


def flow_pyramid(flow: torch.Tensor) -> list[torch.Tensor]:
    """GT flow laid out as FlowNet returns it: full size, then 1/4 … 1/32, in pixels of each size."""
    H, W = flow.shape[-2:]
    return [flow] + [resize_flow(flow, (-(-H // 2 ** s), -(-W // 2 ** s))) for s in (2, 3, 4, 5)]


def truth_predictions(t: Truth, depth_scale: float = 1.0, pose_bwd=None, pose_fwd=None,
                      flow_bwd=None, flow_fwd=None) -> Predictions:
    """:class:`Predictions` that are the ground truth (optionally with replaced parts)."""
    return Predictions(
        depth_prev=[d * depth_scale for d in depth_pyramid(t.depth[0])],
        depth_cur=[d * depth_scale for d in depth_pyramid(t.depth[1])],
        depth_next=[d * depth_scale for d in depth_pyramid(t.depth[2])],
        pose_bwd=t.pose_bwd if pose_bwd is None else pose_bwd,
        pose_fwd=t.pose_fwd if pose_fwd is None else pose_fwd,
        flow_bwd=flow_pyramid(t.flow_bwd if flow_bwd is None else flow_bwd),
        flow_fwd=flow_pyramid(t.flow_fwd if flow_fwd is None else flow_fwd))


def iou(a: torch.Tensor, b: torch.Tensor) -> float:
    a, b = a.bool(), b.bool()
    return float((a & b).sum()) / max(float((a | b).sum()), 1.0)


# Fixtures shared by test_masks.py and test_losses.py (imported there by name).
@pytest.fixture(scope="module")
def truth():
    """Exact synthetic ground truth of frame 15 at 416×128."""
    return render_truth(index=15, width=416, height=128)
