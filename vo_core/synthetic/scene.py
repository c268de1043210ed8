"""Procedural layout: buildings, hedges, poles, parked and moving cars as yaw-rotated boxes.

Every box stands on (or, for car cabins, in) the ground plane ``y = 0`` of the scene frame (see
:mod:`.road`), is rotated about the vertical axis only, and belongs to an *object* (a car is two
boxes, body and cabin, with one object id). Each kind of object draws from its own random stream
``default_rng([seed, stream])``, so changing one density — or removing the moving cars — leaves
every other object exactly where it was.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config import SyntheticConfig
from .road import Road, yaw_rotation

__all__ = ["BUILDING", "POLE", "CAR_BODY", "CAR_CABIN", "HEDGE", "MATERIALS", "Scene", "MovingCar"]

BUILDING, POLE, CAR_BODY, CAR_CABIN, HEDGE = range(5)
MATERIALS = (BUILDING, POLE, CAR_BODY, CAR_CABIN, HEDGE)

(_STREAM_ROAD, _STREAM_BUILDINGS, _STREAM_POLES, _STREAM_PARKED, _STREAM_MOVING, _STREAM_CAMERA,
 _STREAM_HEDGES) = range(7)

#: How far behind the first and beyond the last camera position the roadside is populated (m).
_BEHIND_M, _AHEAD_M = 40.0, 260.0

_FACADES = np.array([[0.62, 0.36, 0.30], [0.78, 0.72, 0.60], [0.55, 0.55, 0.57], [0.85, 0.80, 0.70],
                     [0.45, 0.50, 0.60], [0.70, 0.55, 0.40], [0.60, 0.65, 0.55]])
_CAR_PAINTS = np.array([[0.75, 0.10, 0.10], [0.10, 0.25, 0.70], [0.85, 0.75, 0.15], [0.90, 0.90, 0.90],
                        [0.15, 0.15, 0.17], [0.20, 0.55, 0.30], [0.60, 0.60, 0.65]])

# Car geometry (m): body and cabin half extents (x across, y up, z along) and the cabin's centre
# in the car frame (origin on the ground under the body centre, y down).
_BODY_HALF = np.array([0.9, 0.55, 2.1])
_CABIN_HALF = np.array([0.8, 0.33, 1.1])
_BODY_CENTRE = np.array([0.0, -0.55, 0.0])
# The cabin sinks 5 cm into the body so that no face of it is coplanar with the body's top.
_CABIN_CENTRE = np.array([0.0, -1.10 - 0.33 + 0.05, -0.3])


@dataclass(frozen=True)
class MovingCar:
    """A car driving along the road: arc length ``s0 + speed·t`` (m, t in frames), ``lateral`` m
    right of the centre line, facing along the road (or against it when ``oncoming``)."""

    object_id: int
    s0: float
    speed: float
    lateral: float
    oncoming: bool
    boxes: tuple[int, ...]


@dataclass
class _Slot:
    """Where :meth:`Scene._along_road` places the next object: road ``side`` (±1), arc length ``s``
    and the mean ``spacing`` (m); the placement sets ``length``, what the object takes along the road
    before the next gap starts (a building's frontage; 0 for a pole or a car)."""

    side: float
    s: float
    spacing: float
    length: float = 0.0


class Scene:
    """All boxes of the drive as arrays (index = box id), static and moving.

    Attributes (N boxes): ``centre`` N×3 and ``yaw`` (N,) at frame 0 (moving boxes are updated by
    :meth:`boxes_at`), ``half`` N×3 half extents, ``material`` (N,), ``albedo`` N×3 RGB in [0, 1],
    ``texture_offset`` N×2 (m, decorrelates the noise of equal boxes), ``object_id`` (N,) (>= 2;
    0 is sky and 1 the ground), ``moving`` (N,) bool.
    """

    def __init__(self, config: SyntheticConfig):
        self.config = config
        seed = config.seed
        self.moving_cars: list[MovingCar] = []
        self._boxes: list[dict] = []
        self._next_object = 2

        plan = self._plan_moving(np.random.default_rng([seed, _STREAM_MOVING]))
        # The road must reach wherever the camera, the roadside and the moving cars go.
        n = config.num_frames
        s_lo = min([-_BEHIND_M] + [s0 + min(0.0, v) * n for _, s0, v in plan]) - 20.0
        s_hi = max([config.length_m + _AHEAD_M] + [s0 + max(0.0, v) * n for _, s0, v in plan]) + 20.0
        self.road = Road(np.random.default_rng([seed, _STREAM_ROAD]), config.curvature, s_lo, s_hi)

        c = config
        curb = c.lane_width + c.shoulder_width
        self._place_buildings(np.random.default_rng([seed, _STREAM_BUILDINGS]), curb + c.sidewalk_width)
        self._place_poles(np.random.default_rng([seed, _STREAM_POLES]), curb + 0.45)
        self._place_parked(np.random.default_rng([seed, _STREAM_PARKED]), c.lane_width + 0.5 * c.shoulder_width)
        # Hedges stand at the back of the sidewalk, in front of the buildings' setback (>= 0.5 m).
        self._place_hedges(np.random.default_rng([seed, _STREAM_HEDGES]), curb + c.sidewalk_width + 0.25)
        for k, (lateral, s0, v) in enumerate(plan):
            oncoming = v < 0
            oid, boxes = self._add_car(s0, lateral, oncoming, moving=True, paint=_CAR_PAINTS[k % 3])
            self.moving_cars.append(MovingCar(oid, s0, v, lateral, oncoming, boxes))

        def column(key, width=None, dtype=np.float64):
            values = np.array([b[key] for b in self._boxes], dtype=dtype)
            return values.reshape(-1, width) if width else values

        self.centre = column("centre", 3)
        self.yaw = column("yaw")
        self.half = column("half", 3)
        self.material = column("material", dtype=np.int32)
        self.albedo = column("albedo", 3)
        self.texture_offset = column("texture_offset", 2)
        self.object_id = column("object_id", dtype=np.int32)
        self.moving = column("moving", dtype=bool)
        self._local_centre = column("local_centre", 3)
        # Moving boxes are shaded with their frame-0 orientation, so their brightness stays constant
        # while they turn (brightness constancy holds for every surface of the world).
        self.shade_yaw = self.yaw.copy()
        self.box_car = {b: car for car in self.moving_cars for b in car.boxes}

    def __len__(self) -> int:
        return len(self.centre)

    # --- moving objects -------------------------------------------------------------------------
    def _plan_moving(self, rng) -> list[tuple[float, float, float]]:
        """(lateral, s0, speed per frame) of each moving car; drawn first, whatever the count."""
        c = self.config
        plan = []
        for k in range(c.num_moving_objects):
            if k % 2 == 0:  # lead car in the camera's lane, pulling away
                s0 = rng.uniform(10.0, 16.0) + 12.0 * (k // 2)  # >= 6 m between lead cars' centres
                plan.append((0.5 * c.lane_width, s0, c.lead_speed_ratio * c.speed))
            else:  # oncoming car in the left lane
                plan.append((-0.5 * c.lane_width, rng.uniform(45.0, 75.0) + 30.0 * (k // 2),
                             -c.oncoming_speed_ratio * c.speed))
        return plan

    def car_pose(self, car: MovingCar, t: float) -> np.ndarray:
        """4×4 ``T_scene_car`` at frame t (car frame: origin on the ground, z along its heading)."""
        point, psi = self.road.frame_at(car.s0 + car.speed * t, car.lateral)
        T = np.eye(4)
        T[:3, :3] = yaw_rotation(psi + (np.pi if car.oncoming else 0.0))
        T[:3, 3] = point
        return T

    def boxes_at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Box centres N×3 and yaws (N,) at frame t."""
        centre, yaw = self.centre.copy(), self.yaw.copy()
        for car in self.moving_cars:
            T = self.car_pose(car, t)
            car_yaw = float(np.arctan2(T[0, 2], T[2, 2]))
            for b in car.boxes:
                centre[b] = T[:3, :3] @ self._local_centre[b] + T[:3, 3]
                yaw[b] = car_yaw
        return centre, yaw

    def motion(self, t_from: float, t_to: float) -> dict[int, np.ndarray]:
        """Per moving box id, the 4×4 scene-frame motion ``T_scene_car(t_to) · T_scene_car(t_from)⁻¹``."""
        out = {}
        for car in self.moving_cars:
            M = self.car_pose(car, t_to) @ np.linalg.inv(self.car_pose(car, t_from))
            for b in car.boxes:
                out[b] = M
        return out

    # --- static layout --------------------------------------------------------------------------
    def _s_range(self) -> tuple[float, float]:
        return -_BEHIND_M, self.config.length_m + _AHEAD_M

    def _add_box(self, centre, yaw, half, material, albedo, rng, object_id, moving=False, local_centre=None):
        self._boxes.append(dict(centre=np.asarray(centre, float), yaw=float(yaw), half=np.asarray(half, float),
                                material=material, albedo=np.clip(albedo, 0.0, 1.0),
                                texture_offset=rng.uniform(0.0, 500.0, size=2), object_id=object_id,
                                moving=moving,
                                local_centre=np.zeros(3) if local_centre is None else np.asarray(local_centre)))
        return len(self._boxes) - 1

    def _new_object(self) -> int:
        self._next_object += 1
        return self._next_object - 1

    def _place_buildings(self, rng, setback0: float) -> None:
        for slot in self._along_road(rng, self.config.buildings_per_100m, (0.1, 0.45)):
            slot.length = length = rng.uniform(0.5, 0.95) * slot.spacing
            depth, height = rng.uniform(8.0, 14.0), rng.uniform(6.0, 20.0)
            setback = setback0 + rng.uniform(0.5, 5.0)
            point, psi = self.road.frame_at(slot.s + 0.5 * length, slot.side * (setback + 0.5 * depth))
            albedo = _FACADES[rng.integers(len(_FACADES))] * rng.uniform(0.85, 1.1)
            self._add_box(point + [0.0, -0.5 * height, 0.0], psi, [0.5 * depth, 0.5 * height, 0.5 * length],
                          BUILDING, albedo, rng, self._new_object())

    def _place_poles(self, rng, lateral: float) -> None:
        for slot in self._along_road(rng, self.config.poles_per_100m, (0.75, 1.25)):
            height = rng.uniform(4.5, 7.0)
            point, psi = self.road.frame_at(slot.s, slot.side * lateral)
            albedo = np.array([0.45, 0.47, 0.5]) * rng.uniform(0.7, 1.2)
            self._add_box(point + [0.0, -0.5 * height, 0.0], psi, [0.11, 0.5 * height, 0.11], POLE, albedo,
                          rng, self._new_object())

    def _place_hedges(self, rng, lateral: float) -> None:
        for slot in self._along_road(rng, self.config.hedges_per_100m, (0.8, 1.4)):
            length, height = rng.uniform(2.5, 0.8 * slot.spacing), rng.uniform(0.7, 1.4)
            point, psi = self.road.frame_at(slot.s + 0.5 * length, slot.side * lateral)
            albedo = np.array([0.30, 0.52, 0.20]) * rng.uniform(0.75, 1.15)
            self._add_box(point + [0.0, -0.5 * height, 0.0], psi, [0.2, 0.5 * height, 0.5 * length], HEDGE,
                          albedo, rng, self._new_object())

    def _place_parked(self, rng, lateral: float) -> None:
        for slot in self._along_road(rng, self.config.parked_cars_per_100m, (0.4, 1.6)):
            paint = _CAR_PAINTS[rng.integers(len(_CAR_PAINTS))] * rng.uniform(0.8, 1.1)
            self._add_car(slot.s, slot.side * lateral, bool(rng.integers(2)), moving=False, paint=paint, rng=rng)

    def _along_road(self, rng, per_100m: float, gap_range: tuple[float, float]):
        """The :class:`_Slot` of each object placed along both road sides at ``per_100m`` per 100 m:
        a random start within the first spacing, then the length the object took (``slot.length``,
        which a placement sets; 0 for a pole) and a gap of ``spacing × U(gap_range)``. A generator,
        so each object's own draws from ``rng`` happen between the gap draws (the scene of a seed
        stays the same as when each placement had its own loop)."""
        if per_100m <= 0:
            return
        spacing = 100.0 / per_100m
        s_lo, s_hi = self._s_range()
        for side in (1.0, -1.0):
            s = s_lo + rng.uniform(0.0, spacing)
            while s < s_hi:
                slot = _Slot(side, s, spacing)
                yield slot
                s += slot.length + spacing * rng.uniform(*gap_range)

    def _add_car(self, s, lateral, backwards, moving, paint, rng=None):
        rng = rng or np.random.default_rng([self.config.seed, _STREAM_MOVING, len(self._boxes)])
        point, psi = self.road.frame_at(s, lateral)
        yaw = psi + (np.pi if backwards else 0.0)
        R = yaw_rotation(yaw)
        oid = self._new_object()
        body = self._add_box(point + R @ _BODY_CENTRE, yaw, _BODY_HALF, CAR_BODY, paint, rng, oid, moving,
                             _BODY_CENTRE)
        cabin = self._add_box(point + R @ _CABIN_CENTRE, yaw, _CABIN_HALF, CAR_CABIN, paint, rng, oid, moving,
                              _CABIN_CENTRE)
        return oid, (body, cabin)
