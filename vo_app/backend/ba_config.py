"""Typed parameters of the sliding-window bundle-adjustment back end, mirroring
``configs/backend/gtsam_ba.yaml`` (``vo-run --backend gtsam-ba``).

``load_ba_config(config)`` takes None (the defaults below), a :class:`GtsamBAConfig`, a mapping of
option names or the path of a YAML preset laid out like ``configs/backend/gtsam_ba.yaml``
(``backend: gtsam-ba`` and an ``options:`` mapping; a partial mapping overrides only what it names).
Unknown names and values of the wrong type raise :class:`~vo_core.errors.InputError`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from vo_core.configs import config_path
from vo_core.errors import InputError
from vo_core.presets import at_least, in_range, non_negative, one_of, positive

from .config import load_backend_preset

__all__ = ["GtsamBAConfig", "BA_KERNELS", "DEFAULT_BA_YAML", "load_ba_config"]

DEFAULT_BA_YAML = config_path("backend", "gtsam_ba.yaml")

#: Robust kernels on the whitened reprojection error (pixels / ``pixel_sigma``).
BA_KERNELS = ("huber", "cauchy", "none")


@dataclass(frozen=True)
class GtsamBAConfig:
    """Parameters of :class:`~vo_app.backend.bundle_adjustment.GtsamBABackend` (why: the YAML preset)."""

    #: A front-end keyframe becomes a back-end keyframe only this many source frames after the last.
    keyframe_every: int = 3
    #: Keyframes in each windowed solve (the newest ones); older keyframes are frozen.
    window_keyframes: int = 8
    #: The oldest keyframes of the window are held at their estimate: gauge (6 DoF) and the
    #: monocular scale (the distance between them), so the first baseline fixes the unit.
    fixed_keyframes: int = 2
    #: Frozen keyframes before the window whose views of the window's landmarks join each solve
    #: at their fixed poses (0: the window's views only).
    frozen_keyframes: int = 10
    #: > 0: at most this many of a landmark's views from frozen keyframes join a solve (its oldest);
    #: 0: all of them.
    frozen_views: int = 1
    #: While the first window fills, this many first keyframes are held, each once the next has
    #: come (1: the first alone, and the first baseline's length).
    first_fixed_keyframes: int = 1
    #: > 0: a front-end track is cut into landmarks spanning at most this many keyframes (KLT
    #: tracks drift along their life); 0: one landmark per track.
    max_track_keyframes: int = 0
    #: > 0: and a new landmark once the track moved this many pixels from the segment's first view
    #: (KLT under-tracks large displacements); 0: no pixel limit.
    max_track_px: float = 0.0
    #: > 0: a track's pixel sigma grows with its age (keyframes since the landmark's first view):
    #: sigma² = pixel_sigma² + (track_drift_px · age)², KLT's accumulated drift; 0: constant sigma.
    track_drift_px: float = 0.3
    #: Levenberg-Marquardt iterations per keyframe (a warm start needs few).
    max_iterations: int = 2
    #: Landmarks of one solve, those with the most observations in the window first (cost cap).
    max_landmarks: int = 300
    #: A track becomes a landmark once this many window keyframes saw it.
    min_observations: int = 2
    #: Smallest ray angle (deg) between a landmark's two most distant views to triangulate it.
    min_parallax_deg: float = 0.5
    #: Use the front end's depth (``TrackObservations.depths``) for a track whose views have too
    #: little parallax to triangulate.
    depth_init: bool = True
    #: Standard deviation of a tracked pixel (px) and the robust kernel on the whitened error.
    pixel_sigma: float = 1.0
    kernel: str = "huber"
    kernel_param: float = 1.5
    #: After each solve observations reprojecting farther than this (px) are dropped for good.
    outlier_px: float = 4.0
    #: Landmarks nearer than this multiple of the window's mean keyframe baseline are dropped
    #: (a point at or behind the camera after a bad triangulation).
    min_depth_baselines: float = 0.5
    #: The front end's relative pose between consecutive keyframes (its chain, rescaled) as a
    #: between factor with these sigmas (rad, and relative to the step's length).
    odometry_sigma_rot: float = 0.01
    odometry_sigma_trans_rel: float = 0.1
    #: > 0: the front end's length of each keyframe step (rescaled) as a range factor of this
    #: sigma relative to the length: a prior on the window's scale alone, separate from the
    #: odometry factor's direction and rotation; 0: none.
    scale_sigma_rel: float = 0.0
    #: > 0: each keyframe step's length is pulled (a range factor, this sigma relative to the length) to
    #: the length that puts the road under the keyframe at the reference height (the median road height
    #: of the first ``ground_calibration`` measurements): a scale that cannot drift on a road; 0: off.
    ground_sigma_rel: float = 0.05
    ground_calibration: int = 10
    #: Road points are triangulated between a keyframe and their oldest view in this many keyframes before it.
    ground_span: int = 3
    #: The road region: rows below this fraction of the image height (taken as 2 cy), within this
    #: half-width (fraction of 2 cx) of the principal point; at least this many plane inliers.
    road_top: float = 0.6
    road_half_width: float = 0.3
    ground_min_points: int = 20
    #: A road height further than this from the reference (|log ratio|) is not the road (a car, a barrier).
    ground_gate: float = 0.2
    #: > 0: a solve is rejected (the window keeps its previous estimate) when a free keyframe's
    #: step comes out longer or shorter than the front end's by more than this factor, or turned
    #: from its direction by more than guard_step_deg: a collapsed window, not a refinement.
    guard_step_ratio: float = 1.5
    guard_step_deg: float = 10.0
    #: Keyframe steps whose length ratio (BA / front end) gives the front end's current scale in
    #: the back end's unit (median over that many recent steps).
    scale_ratio_steps: int = 0
    #: The final trajectory's frames between two keyframes: the front end's motion from each of them,
    #: scaled to the interval's refined length, blended by the frame's place between them (the
    #: refinement's correction spread over the interval, no jump at the next keyframe); False: each
    #: frame composed onto its own keyframe's final estimate, as online. Online poses are unchanged.
    interpolate_frames: bool = True
    #: > 0: every solve refines one focal length (fx = fy, principal point held) with a prior of this
    #: sigma, relative, at its last estimate (COLMAP refines the focal length in its bundle
    #: adjustment; orb-map's ``focal_sigma``); 0: the front end's K is held.
    focal_sigma: float = 0.0
    #: The focal length's estimate stays within this fraction of the front end's first.
    focal_max_change: float = 0.2

    def __post_init__(self):
        one_of(self, "kernel", choices=BA_KERNELS, what="robust kernel")
        at_least(self, 1, "fixed_keyframes", "first_fixed_keyframes", "keyframe_every", "max_iterations",
                 "max_landmarks")
        at_least(self, self.fixed_keyframes + 1, "window_keyframes")
        at_least(self, 2, "min_observations")
        non_negative(self, "frozen_keyframes", "frozen_views", "scale_ratio_steps", "max_track_keyframes",
                     "max_track_px", "scale_sigma_rel", "ground_sigma_rel", "guard_step_ratio", "track_drift_px", "focal_sigma")
        at_least(self, 1, "ground_calibration", "ground_span")
        at_least(self, 3, "ground_min_points")
        in_range(self, 0.0, 1.0, "road_top", "road_half_width")
        positive(self, "ground_gate")
        positive(self, "guard_step_deg", "min_parallax_deg", "pixel_sigma", "kernel_param", "outlier_px",
                 "min_depth_baselines", "odometry_sigma_rot", "odometry_sigma_trans_rel", "focal_max_change")
        if self.focal_max_change >= 1:
            raise InputError(f"focal_max_change {self.focal_max_change} would let the focal length reach zero",
                             "give a fraction below 1, e.g. 0.2")
        if 0 < self.guard_step_ratio <= 1:
            raise InputError(f"guard_step_ratio {self.guard_step_ratio} would reject every solve",
                             "give 0 (no guard) or a factor above 1, e.g. 1.5")


def load_ba_config(config: Any = None, **overrides) -> GtsamBAConfig:
    """Defaults, then a preset (path, mapping or instance), then keyword overrides."""
    return load_backend_preset(GtsamBAConfig, "gtsam-ba", config, **overrides)
