"""The synthetic world: a seeded drive with exact ground truth, rendered by ray casting.

Conventions (monovo's, see :mod:`vo_core.pose`): poses are ``T_world_cam``, the world frame is the
first frame's camera (x right, y down, z forward), so ``pose(0)`` is the identity. Internally the
scene lives in its own frame (ground ``y = 0``), mapped to the world frame by the first pose.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass, fields, replace

import numpy as np

from ..camera import Camera
from ..errors import InputError
from ..pose import invert
from .config import SyntheticConfig
from .flow import flow_and_occlusion
from .raycast import SKY, Geometry, View, cast
from .road import pitch_rotation, roll_rotation, yaw_rotation
from .scene import _STREAM_CAMERA, Scene
from .shading import face_shades, shade_image, sun_direction

__all__ = ["SyntheticWorld", "SyntheticFrame"]

# Periods (m of road) of the body's pitch and roll oscillations.
_PITCH_PERIOD_M, _ROLL_PERIOD_M = 23.0, 41.0


@dataclass
class SyntheticFrame:
    """Ground truth of one frame; also readable as a mapping (``frame["depth"]``).

    Attributes:
        index: frame number in the drive.
        image: H×W×3 BGR uint8.
        depth: H×W float32, metres along the camera z axis; sky pixels hold ``config.far``.
        sky: H×W bool, pixels that see no surface (their depth is not a measurement).
        dynamic: H×W bool, pixels on an independently moving object.
        object_id: H×W int32, 0 sky, 1 ground, >= 2 one id per object (a car's two boxes share one).
        flow_fwd / flow_bwd: H×W×2 float32, (u, v) = (x, y) displacement in pixels of each pixel of
            this frame to its position in frame index+1 / index-1 (None at the last / first frame).
            Moving objects carry their own motion; sky pixels move as points at depth ``far``
            (rotation-only flow, to 1/far). Pixels landing behind the camera get 0.
        occlusion_fwd / occlusion_bwd: H×W bool, pixels not visible in frame index+1 / index-1
            (outside the image, behind the camera, or hidden; see :mod:`vo_core.synthetic.flow`),
            None where the flow is None.
        T_world_cam: 4×4 float64 pose (world = first frame's camera).
        camera: intrinsics valid for ``image``; ``K`` is ``camera.K`` (3×3 float64).
    """

    index: int
    image: np.ndarray
    depth: np.ndarray
    sky: np.ndarray
    dynamic: np.ndarray
    object_id: np.ndarray
    flow_fwd: np.ndarray | None
    flow_bwd: np.ndarray | None
    occlusion_fwd: np.ndarray | None
    occlusion_bwd: np.ndarray | None
    T_world_cam: np.ndarray
    camera: Camera

    @property
    def K(self) -> np.ndarray:
        return self.camera.K

    def keys(self) -> list[str]:
        return [f.name for f in fields(self)] + ["K"]

    def __getitem__(self, key: str):
        if key not in self.keys():
            raise KeyError(key)
        return getattr(self, key)

    def to_dict(self) -> dict:
        return {k: self[k] for k in self.keys()}


class SyntheticWorld:
    """A procedural drive: road, buildings, hedges, poles, parked cars and ``num_moving_objects``
    moving cars.

    ``render(i)`` gives image, depth, flows, occlusions and masks of frame i at any resolution;
    the intrinsics at a resolution are ``camera.rescaled(width, height)`` of the configured camera.
    Geometry of the last few rendered views is cached, so rendering frames in order casts each
    view once although flows need the neighbours' depth.
    """

    def __init__(self, config: SyntheticConfig | None = None, cache_size: int = 6):
        self.config = config or SyntheticConfig()
        c = self.config
        self.scene = Scene(c)
        self.camera = replace(Camera.from_fov(c.width, c.height, c.fov_deg), guessed=False)
        self._sun = sun_direction(c)
        self._shades = face_shades(self.scene, self._sun)
        self._T_scene_cam = self._camera_path()
        self._T_world_scene = invert(self._T_scene_cam[0])
        self._poses = self._T_world_scene[None] @ self._T_scene_cam
        self._poses[0] = np.eye(4)  # exact, not merely to rounding
        self._cache: OrderedDict = OrderedDict()
        self._cache_size = cache_size
        self._rays_cam: dict[tuple[int, int], np.ndarray] = {}
        self._object_lut = np.concatenate([[0, 1], self.scene.object_id]).astype(np.int32)
        self._moving_lut = np.concatenate([[False, False], self.scene.moving])

    def __len__(self) -> int:
        return self.config.num_frames

    @property
    def num_frames(self) -> int:
        return self.config.num_frames

    # --- poses and cameras ----------------------------------------------------------------------
    def _camera_path(self) -> np.ndarray:
        c = self.config
        rng = np.random.default_rng([c.seed, _STREAM_CAMERA])
        phase_pitch, phase_roll = rng.uniform(0.0, 2.0 * np.pi, size=2)
        s = np.arange(c.num_frames) * c.speed
        points, psi = self.scene.road.frame_at(s, 0.5 * c.lane_width)
        pitch = np.radians(c.pitch_amplitude_deg) * np.sin(2.0 * np.pi * s / _PITCH_PERIOD_M + phase_pitch)
        roll = np.radians(c.roll_amplitude_deg) * np.sin(2.0 * np.pi * s / _ROLL_PERIOD_M + phase_roll)
        T = np.tile(np.eye(4), (c.num_frames, 1, 1))
        for i in range(c.num_frames):
            T[i, :3, :3] = yaw_rotation(psi[i]) @ pitch_rotation(pitch[i]) @ roll_rotation(roll[i])
            T[i, :3, 3] = points[i] + [0.0, -c.camera_height, 0.0]
        return T

    @property
    def T_world_scene(self) -> np.ndarray:
        """4×4 pose of the scene frame (ground plane ``y = 0``, where :attr:`scene` lives) in the
        world frame."""
        return self._T_world_scene.copy()

    def pose(self, i: int) -> np.ndarray:
        """4×4 ``T_world_cam`` of frame i."""
        return self._poses[self._check_index(i)].copy()

    def poses(self) -> np.ndarray:
        """N×4×4 ``T_world_cam`` of all frames (first is the identity)."""
        return self._poses.copy()

    def timestamps(self) -> np.ndarray:
        return np.arange(self.num_frames) / self.config.fps

    def camera_at(self, width: int | None = None, height: int | None = None) -> Camera:
        """Intrinsics for rendering at ``width×height`` (the configured camera, rescaled)."""
        width, height = width or self.config.width, height or self.config.height
        if width < 8 or height < 8:
            raise InputError(f"synthetic render size {width}x{height} is too small", "use at least 8x8")
        if (width, height) == (self.camera.width, self.camera.height):
            return self.camera
        return self.camera.rescaled(width, height)

    def object_poses(self, i: int) -> dict[int, np.ndarray]:
        """``T_world_obj`` (4×4) of every moving object at frame i, keyed by object id."""
        self._check_index(i)
        return {car.object_id: self._T_world_scene @ self.scene.car_pose(car, i) for car in self.scene.moving_cars}

    def _check_index(self, i: int) -> int:
        if not 0 <= int(i) < self.num_frames:
            raise InputError(f"frame {i} is outside the synthetic drive (0..{self.num_frames - 1})",
                             "ask for an existing frame or raise num_frames")
        return int(i)

    def _view(self, i: int, camera: Camera) -> View:
        T = self._T_scene_cam[i]
        return View(K=camera.K, R=T[:3, :3], C=T[:3, 3], width=camera.width, height=camera.height)

    def _rays(self, view: View) -> np.ndarray:
        """3×H×W scene-frame pixel rays of a view (camera-frame rays cached per size)."""
        key = (view.width, view.height)
        if key not in self._rays_cam:
            self._rays_cam[key] = view.rays_cam()
        return view.rays_scene(self._rays_cam[key])

    # --- rendering ------------------------------------------------------------------------------
    def geometry(self, i: int, width: int | None = None, height: int | None = None) -> Geometry:
        """Depth/box/face buffers of frame i (cached)."""
        camera = self.camera_at(width, height)
        key = (self._check_index(i), camera.width, camera.height)
        if key in self._cache:
            self._cache.move_to_end(key)
            return self._cache[key]
        view = self._view(key[0], camera)
        centre, yaw = self.scene.boxes_at(key[0])
        geometry = cast(view, self._rays(view), centre, yaw, self.scene.half, self.config.far)
        self._cache[key] = geometry
        if len(self._cache) > self._cache_size:
            self._cache.popitem(last=False)
        return geometry

    def render(self, i: int, width: int | None = None, height: int | None = None,
               flow: bool = True) -> SyntheticFrame:
        """Everything about frame i at ``width×height`` (default: the configured size).

        ``flow=False`` skips the flows and occlusions (they stay None) for speed.
        """
        i = self._check_index(i)
        camera = self.camera_at(width, height)
        w, h = camera.width, camera.height
        geometry = self.geometry(i, w, h)
        view = self._view(i, camera)
        rays = self._rays(view)
        centre, yaw = self.scene.boxes_at(i)
        rgb = shade_image(geometry, view, rays, self.scene, centre, yaw, self._shades, self._sun)
        image = np.clip(rgb[..., ::-1] * np.float32(255.0) + np.float32(0.5), 0.0, 255.0).astype(np.uint8)

        flows = {"fwd": (None, None), "bwd": (None, None)}
        if flow:
            for name, j in (("fwd", i + 1), ("bwd", i - 1)):
                if 0 <= j < self.num_frames:
                    flows[name] = flow_and_occlusion(geometry, view, rays, self.geometry(j, w, h),
                                                     self._view(j, camera), self.scene.motion(i, j),
                                                     self.config.occlusion_tolerance)
        # Per-box tables shifted by 2, so that SKY (-2) and GROUND (-1) index their own entries.
        lut = geometry.box + 2
        return SyntheticFrame(
            index=i, image=image, depth=geometry.depth.astype(np.float32), sky=geometry.box == SKY,
            dynamic=self._moving_lut[lut], object_id=self._object_lut[lut],
            flow_fwd=flows["fwd"][0], flow_bwd=flows["bwd"][0],
            occlusion_fwd=flows["fwd"][1], occlusion_bwd=flows["bwd"][1],
            T_world_cam=self.pose(i), camera=camera)
