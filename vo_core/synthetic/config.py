"""Scene parameters of the synthetic drive (defaults mirrored in ``configs/run/synthetic.yaml``)."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

from ..presets import above, at_least, build_config, in_range, non_negative, positive, read_yaml, require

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
        at_least(self, 2, "num_frames", fix=_FIX)
        require(self.width >= 8 and self.height >= 8,
                f"synthetic image size {self.width}x{self.height} is too small", "use at least 8x8, e.g. 416x128")
        in_range(self, 10.0, 170.0, "fov_deg", bounds="()", fix=_FIX)
        in_range(self, 0.0, 0.04, "curvature", fix="use e.g. 0.01 (100 m turn radius)")
        positive(self, "speed", "fps", fix=_FIX)
        above(self, 0.2, "camera_height", fix=_FIX)
        non_negative(self, "num_moving_objects", "buildings_per_100m", "poles_per_100m", "parked_cars_per_100m",
                     "hedges_per_100m", fix=_FIX)
        above(self, 50.0, "far", fix=_FIX)
        in_range(self, 0.5, 8.0, "texture_filter_px", fix=_FIX)
        in_range(self, 0.0, 0.5, "occlusion_tolerance", bounds="()", fix=_FIX)
        above(self, 1.0, "lead_speed_ratio", fix="the lead car must pull away: use e.g. 1.5")

    @property
    def length_m(self) -> float:
        """Distance the camera drives along the centre line."""
        return (self.num_frames - 1) * self.speed

    def replace(self, **changes) -> "SyntheticConfig":
        return SyntheticConfig.from_dict({**asdict(self), **changes})

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, values: dict, file: str | Path | None = None) -> "SyntheticConfig":
        """The scene of a mapping of fields (names and types checked, :func:`vo_core.presets.build_config`)."""
        return build_config(cls, values, file=file, noun="synthetic scene parameter")

    @classmethod
    def from_yaml(cls, path) -> "SyntheticConfig":
        """Read a YAML mapping of the fields (flat, or under a top-level ``synthetic:`` key)."""
        data = read_yaml(path, "synthetic scene file")
        if isinstance(data.get("synthetic"), dict):
            data = data["synthetic"]
        return cls.from_dict(data, file=path)


_FIX = "fix the synthetic scene parameters"
