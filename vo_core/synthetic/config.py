"""Scene parameters of the synthetic drive (defaults mirrored in ``configs/run/synthetic.yaml``)."""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from pathlib import Path

import yaml

from ..errors import InputError

__all__ = ["SyntheticConfig"]


@dataclass(frozen=True)
class SyntheticConfig:
    """Everything that defines a synthetic drive; the same config and seed give the same pixels.

    Lengths are metres, angles degrees. The road is two lanes (right-hand traffic) with shoulders,
    curbs and sidewalks; the camera drives in the right lane.
    """

    seed: int = 0
    num_frames: int = 100
    width: int = 416
    height: int = 128
    #: Horizontal field of view; KITTI's colour cameras have ≈ 82°.
    fov_deg: float = 82.0
    #: Frame rate (timestamps only); 10 Hz as KITTI.
    fps: float = 10.0
    #: Distance driven along the road centre line per frame (m).
    speed: float = 1.0
    #: Bound on |d²x/dz²| of the road centre line (1/m), ≈ the peak curvature for gentle turns
    #: (0.01: turns of >= 100 m radius; the bound is reached where the two sinusoids align).
    curvature: float = 0.01
    camera_height: float = 1.6
    #: Small sinusoidal pitch/roll of the car body (peak, degrees).
    pitch_amplitude_deg: float = 0.5
    roll_amplitude_deg: float = 0.3
    lane_width: float = 3.5
    shoulder_width: float = 2.5
    sidewalk_width: float = 3.0
    #: Static objects per 100 m of road and per side of the road.
    buildings_per_100m: float = 7.0
    poles_per_100m: float = 5.0
    parked_cars_per_100m: float = 2.5
    hedges_per_100m: float = 6.0
    #: Independently moving cars: even ones lead in the camera's lane (faster than the camera),
    #: odd ones come the other way in the left lane.
    num_moving_objects: int = 2
    lead_speed_ratio: float = 1.5
    oncoming_speed_ratio: float = 0.8
    #: Depth given to sky pixels (m); ground farther than this is sky too.
    far: float = 1000.0
    sun_azimuth_deg: float = 35.0
    sun_elevation_deg: float = 50.0
    #: Texture box-filter width in pixel footprints. One footprint leaves one-pixel ramps that
    #: bilinear warping reproduces poorly; wider is more faithful but softer, with fewer corners.
    #: Warp MAE on visible static pixels (seeds 0-3, 6 frames each, 416×128), forward / backward
    #: worst case: 1.51 / 1.87 gray levels at 1.75 and 1.42 / 1.75 at 2.0, which keeps ~95 % of
    #: the corners (the footprint changes from frame to frame, so filtered texture can never be
    #: exactly constant; the backward warp, sampling the farther and blurrier view, suffers more).
    texture_filter_px: float = 2.0
    #: A point is occluded in the neighbour frame when the surface seen there is nearer by more
    #: than this fraction of its depth.
    occlusion_tolerance: float = 0.01

    def __post_init__(self):
        _check(self.num_frames >= 2, f"num_frames must be >= 2, got {self.num_frames}")
        _check(self.width >= 8 and self.height >= 8,
               f"synthetic image size {self.width}x{self.height} is too small", "use at least 8x8, e.g. 416x128")
        _check(10.0 < self.fov_deg < 170.0, f"fov_deg {self.fov_deg:g} is outside (10, 170)")
        _check(self.speed > 0.0, f"speed must be > 0 m/frame, got {self.speed:g}")
        _check(0.0 <= self.curvature <= 0.04, f"curvature {self.curvature:g} is outside [0, 0.04] 1/m",
               "use e.g. 0.01 (100 m turn radius)")
        _check(self.camera_height > 0.2, f"camera_height must be > 0.2 m, got {self.camera_height:g}")
        _check(self.fps > 0.0, f"fps must be > 0, got {self.fps:g}")
        _check(self.num_moving_objects >= 0, f"num_moving_objects must be >= 0, got {self.num_moving_objects}")
        _check(self.far > 50.0, f"far must be > 50 m, got {self.far:g}")
        _check(min(self.buildings_per_100m, self.poles_per_100m, self.parked_cars_per_100m,
                   self.hedges_per_100m) >= 0.0,
               "object densities (per 100 m) must be >= 0")
        _check(0.5 <= self.texture_filter_px <= 8.0,
               f"texture_filter_px {self.texture_filter_px:g} is outside [0.5, 8]")
        _check(0.0 < self.occlusion_tolerance < 0.5,
               f"occlusion_tolerance {self.occlusion_tolerance:g} is outside (0, 0.5)")
        _check(self.lead_speed_ratio > 1.0, f"lead_speed_ratio must be > 1 (the lead car pulls away), "
               f"got {self.lead_speed_ratio:g}")

    @property
    def length_m(self) -> float:
        """Distance the camera drives along the centre line."""
        return (self.num_frames - 1) * self.speed

    def replace(self, **changes) -> "SyntheticConfig":
        return SyntheticConfig.from_dict({**asdict(self), **changes})

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, values: dict) -> "SyntheticConfig":
        names = {f.name: f for f in fields(cls)}
        unknown = sorted(set(values) - set(names))
        if unknown:
            raise InputError(f"unknown synthetic scene parameter(s) {', '.join(unknown)}",
                             f"use only: {', '.join(names)}")
        typed = {}
        for key, value in values.items():
            kind = int if names[key].type == "int" else float
            try:
                if kind is int and float(value) != int(value):
                    raise ValueError
                typed[key] = kind(value)
            except (TypeError, ValueError):
                raise InputError(f"synthetic scene parameter {key}={value!r} is not a {kind.__name__}") from None
        return cls(**typed)

    @classmethod
    def from_yaml(cls, path) -> "SyntheticConfig":
        """Read a YAML mapping of the fields (flat, or under a top-level ``synthetic:`` key)."""
        path = Path(path)
        if not path.is_file():
            raise InputError(f"synthetic scene file not found: {path}", "check the path")
        try:
            data = yaml.safe_load(path.read_text()) or {}
        except yaml.YAMLError as err:
            raise InputError(f"{path} is not valid YAML ({str(err).splitlines()[0]})") from None
        if not isinstance(data, dict):
            raise InputError(f"{path} must hold a mapping of scene parameters")
        if isinstance(data.get("synthetic"), dict):
            data = data["synthetic"]
        return cls.from_dict(data)


def _check(ok: bool, problem: str, fix: str = "fix the synthetic scene parameters") -> None:
    if not ok:
        raise InputError(problem, fix)
