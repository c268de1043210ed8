"""Procedural synthetic driving world with exact ground truth (image, depth, flows, occlusion,
dynamic mask, poses, K), rendered with vectorised numpy ray casting against planes and boxes.

Usage::

    world = SyntheticWorld(SyntheticConfig(num_frames=20))
    frame = world.render(3)     # SyntheticFrame: image, depth, flow_fwd, occlusion_fwd, dynamic, ...
    world.pose(0)               # the identity: the world frame is the first camera

Modules: :mod:`.config` (parameters), :mod:`.road` (centre line and arc length), :mod:`.scene`
(procedural layout), :mod:`.raycast` (geometry), :mod:`.texture` / :mod:`.shading` (appearance),
:mod:`.flow` (flow and occlusion), :mod:`.world` (the public world and its frames).
"""

from .config import SyntheticConfig
from .world import SyntheticFrame, SyntheticWorld

__all__ = ["SyntheticConfig", "SyntheticWorld", "SyntheticFrame"]
