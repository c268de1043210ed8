"""Ground truth in place of the networks: the oracle provider the front-end tests use.

:class:`OracleProvider` answers the :class:`~vo_app.frontends.network_runner.GeometryProvider`
questions from what the synthetic frames carry: ``Frame.extras["depth"]`` for DepthNet,
``Frame.T_world_cam`` for PoseNet (``T_a_b = relative_pose(T_world_a, T_world_b)``) and
``extras["flow_fwd"]`` / ``extras["flow_bwd"]`` for FlowNet. With it, what is left to test is the
front end's own geometry: composition, the E/recoverPose path, the depth scale.

``scale_jitter`` mimics a monocular network's frame-to-frame scale ambiguity: frame t gets a factor
``c_t`` (log-normal, σ = ``scale_jitter``, seeded), its depth is ``c_t · D_t`` and every PoseNet
translation whose target frame is t is multiplied by ``c_t`` — consistent per snippet, as
self-supervised training makes them, but not between snippets. A front end that does not carry the
depth scale from frame to frame then draws a distorted trajectory.

The oracle works at the frames' own resolution (their ground truth is rendered there).
"""

from __future__ import annotations

import numpy as np

from vo_core.camera import Camera
from vo_core.errors import InputError
from vo_core.frame import Frame
from vo_core.pose import invert, relative_pose
from vo_app.frontends.network_runner import GeometryProvider

__all__ = ["OracleProvider"]


class OracleProvider(GeometryProvider):
    """Ground-truth depth, pose and flow of synthetic frames (see the module docstring)."""

    name = "oracle"

    def __init__(self, scale_jitter: float = 0.0, seed: int = 0):
        if scale_jitter < 0:
            raise InputError(f"oracle scale_jitter must be >= 0, got {scale_jitter}")
        self.scale_jitter = float(scale_jitter)
        self.seed = int(seed)

    def _factor(self, frame: Frame) -> float:
        if self.scale_jitter == 0.0:
            return 1.0
        rng = np.random.default_rng([self.seed, frame.index])
        return float(np.exp(self.scale_jitter * rng.standard_normal()))

    @staticmethod
    def _extra(frame: Frame, key: str) -> np.ndarray:
        value = frame.extras.get(key)
        if value is None:
            raise InputError(f"oracle: frame {frame.index} has no ground-truth {key!r}",
                             "use the synthetic source (with flow) or frames that carry it in extras")
        return value

    @staticmethod
    def _pose(frame: Frame) -> np.ndarray:
        if frame.T_world_cam is None:
            raise InputError(f"oracle: frame {frame.index} has no ground-truth pose",
                             "use a source with ground truth")
        return frame.T_world_cam

    def camera(self, frame: Frame) -> Camera:
        return frame.camera

    def depth(self, frame: Frame) -> np.ndarray:
        depth = self._factor(frame) * self._extra(frame, "depth").astype(np.float32)
        sky = frame.extras.get("sky")
        return depth if sky is None else np.where(sky, np.float32(np.nan), depth)  # the sky has no depth

    def _scaled(self, T_a_b: np.ndarray, target: Frame) -> np.ndarray:
        T = T_a_b.copy()
        T[:3, 3] *= self._factor(target)
        return T

    def pose_pair(self, a: Frame, b: Frame) -> np.ndarray:
        return self._scaled(relative_pose(self._pose(a), self._pose(b)), a)

    def pose_triplet(self, prev: Frame, cur: Frame, nxt: Frame) -> tuple[np.ndarray, np.ndarray]:
        T_world_cur = self._pose(cur)
        return (self._scaled(relative_pose(T_world_cur, self._pose(prev)), cur),
                self._scaled(relative_pose(T_world_cur, self._pose(nxt)), cur))

    def flow_pair(self, a: Frame, b: Frame) -> tuple[np.ndarray, np.ndarray]:
        if b.index == a.index + 1 and a.extras.get("flow_fwd") is not None and b.extras.get("flow_bwd") is not None:
            return self._extra(a, "flow_fwd"), self._extra(b, "flow_bwd")
        # Any other pair (a frame skipped after a tracking loss): the rigid flow of the static scene
        # from depth and poses; moving cars and occlusions are not modelled there.
        T_a_b = relative_pose(self._pose(a), self._pose(b))
        return (rigid_flow(self._extra(a, "depth"), a.camera.K, T_a_b),
                rigid_flow(self._extra(b, "depth"), b.camera.K, invert(T_a_b)))

    def describe(self) -> dict:
        return {"provider": self.name, "scale_jitter": self.scale_jitter, "seed": self.seed}


def rigid_flow(depth: np.ndarray, K: np.ndarray, T_a_b: np.ndarray) -> np.ndarray:
    """H×W×2 flow a → b of a static scene: pixels of a at ``depth`` moved by camera b's pose in a."""
    H, W = depth.shape
    u, v = np.meshgrid(np.arange(W, dtype=np.float64), np.arange(H, dtype=np.float64))
    rays = np.stack([u, v, np.ones_like(u)], axis=-1) @ np.linalg.inv(K).T
    X_a = rays * depth[..., None]
    T_b_a = invert(T_a_b)
    X_b = X_a @ T_b_a[:3, :3].T + T_b_a[:3, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        proj = X_b @ K.T
        uv = proj[..., :2] / proj[..., 2:3]
    flow = uv - np.stack([u, v], axis=-1)
    flow[~np.isfinite(flow).all(axis=-1) | (X_b[..., 2] <= 0)] = 1e6  # no match: fails every check
    return flow.astype(np.float32)
