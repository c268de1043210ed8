"""``orb-map``: ORB features tracked against a local map, the tracking thread of ORB-SLAM in monovo's API.

Experimental: the default ``orb`` is still the frame-to-frame one (:class:`baselines.opencv_vo.OrbFrontEnd`,
an essential matrix per frame and a depth-ratio scale chain), because this tracker is worse on KITTI 01
(0.62 vs 0.32 m ATE) and zig-zags on the 25 fps synthetic drive, while it is better on KITTI 00 (0.22 vs
0.58 m) and the KITTI 03 video (0.62 vs 3.01 m). See ``configs/run/orb-map.yaml``.

Per frame (geometry in :mod:`baselines.two_view`, the map in :mod:`baselines.local_map`):

1. bucketed ORB keypoints (:func:`baselines.opencv_vo.detect_orb_bucketed`);
2. **initialisation** (no map yet): descriptor matches to a reference frame → 5-point essential
   matrix → triangulation; the map starts when the inliers have enough parallax and enough points
   triangulate. The first baseline fixes the trajectory's unit (1; after a re-initialisation the last
   tracked speed), and from then on only map points carry the scale;
3. **tracking** (a map exists): the constant-velocity motion model predicts ``T_world_cam``; the
   local map's points (those seen in the last ``local_keyframes`` keyframes) are projected and
   matched by guided search in a window around each projection (best Hamming distance, ratio test);
   PnP-RANSAC poses the frame, a motion-only refinement (Levenberg-Marquardt on the inliers,
   outliers reclassified) polishes it, then a second, narrower search at the refined pose collects
   more matches and the pose is refined again (ORB-SLAM's *track with motion model* followed by
   *track local map*);
4. **keyframes** when the tracked points fall below ``kf_track_ratio`` of the last keyframe's, when
   the derotated parallax to the last keyframe reaches ``kf_parallax_px``, or after
   ``kf_max_frames``; a new keyframe triangulates its unmapped keypoints with those of the previous
   ``triangulation_keyframes`` keyframes (matched along epipolar lines of the tracked poses, checked
   for reprojection, positive depth and parallax), and points seen too rarely are culled;
5. **loss**: when the motion-model search fails, the frame is matched by descriptor against the
   map points of each of the last ``relocalise_keyframes`` keyframes and posed by PnP-RANSAC
   (relocalisation, the map and its scale are kept); only after ``max_lost_frames`` consecutive
   losses is the map re-initialised by an essential matrix. A lost frame keeps the previous pose (no
   motion invented) and says why in ``diagnostics["reason"]``, one of :data:`LOSS_REASONS`, with
   the numbers in ``diagnostics["reason_detail"]``.

For a bundle-adjustment back end every keyframe's :class:`~vo_core.frontend.StepResult` has
``keyframe=True`` and ``observations`` (map point ids, unique for the run, their pixels, K and depths
in that camera). Every posed frame also reports ``RelativePoseMeasurement(last keyframe, frame)``.

Keypoints are refined to sub-pixel corners (``subpixel``), and every keyframe runs a local bundle
adjustment (:mod:`baselines.local_ba`) over the last ``ba_keyframes`` keyframes, iterated until it
converges (``ba_iterations``, ``ba_rel_tol``): the window's scale is its weakest direction, and a BA
stopped after 3 iterations left each window a little short of the held keyframes' scale, which on
the KITTI 03 video added up to a map ~20 % smaller by frame 300 (t_err 5.4 %).

The focal length is self-calibrated (``focal_sigma``, as COLMAP refines it in its bundle adjustment):
every local BA refines one fx = fy multiplier, and while the map is young (``focal_calibration_keyframes``)
the BA spans all of its keyframes with only the first held and the first baseline's length, so that
the estimate can move before most of the map is built; tracking, triangulation and the observations
reported to a back end use the estimate (``notes["focal_scale"]``: estimate / given fx).

What is not here (ORB-SLAM's local-mapping and loop-closing threads): map-point fusion,
covisibility graph, loop closure.
"""

from __future__ import annotations

import time
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any, Iterable

import cv2
import numpy as np
from scipy.spatial import cKDTree

from vo_core.errors import InputError
from vo_core.presets import at_least, in_range, positive
from vo_core.frame import Frame
from vo_core.frontend import FrontEnd, ProgressFn, RelativePoseMeasurement, RunResult, StepResult, TrackObservations
from vo_core.pose import invert, make_pose, pose_from_vector, pose_to_vector, relative_pose

from .local_ba import local_bundle_adjustment, project_with_jacobian, refine_pose, scale_focal
from .local_map import (MapKeyframe, MapPoints, Observations, best_per_query, knn2, project, search_by_projection,
                        search_epipolar)
from .opencv_vo import OrbDetectionConfig, detect_orb_bucketed, load_config, make_orb
from .patch_align import PatchImage, affine_from_depth, align_patches
from .two_view import (TwoViewConfig, derotated_parallax, estimate_relative_pose, initial_parallax,
                       measurement_sigmas, triangulate)

__all__ = ["OrbMapConfig", "OrbMapFrontEnd", "LOSS_REASONS"]

#: Every value ``diagnostics["reason"]`` of a lost frame can take.
LOSS_REASONS = {
    "no_features": "too few ORB keypoints (black, blurred, textureless frame)",
    "few_matches": "too few matches to the map (or, before the map exists, to the reference frame)",
    "pnp_failed": "PnP-RANSAC found no pose with enough inliers",
    "few_inliers": "the refined pose keeps too few map points",
    "low_parallax": "initialisation: the reference frame and this one see too little parallax",
    "init_failed": "initialisation: no essential matrix or too few triangulated points",
}


# ------------------------------------------------------------------------------------------------
# Configuration (mirrored by configs/run/orb.yaml)
# ------------------------------------------------------------------------------------------------

@dataclass
class OrbMapConfig(TwoViewConfig, OrbDetectionConfig):
    """Parameters of map-based ORB tracking (pixels refer to the input images); the essential matrix of
    initialisation, triangulation and the sigma floors are :class:`~baselines.two_view.TwoViewConfig`'s, the
    keypoints :class:`~baselines.opencv_vo.OrbDetectionConfig`'s."""

    min_features: int = 100
    #: Refine the ORB keypoints to sub-pixel corners (cv2.cornerSubPix, window ±subpixel_window_px) before
    #: anything uses them; moves larger than subpixel_max_shift_px are undone.
    subpixel: bool = True
    subpixel_window_px: int = 2
    subpixel_max_shift_px: float = 1.0
    # Initialisation (essential matrix; also after max_lost_frames losses).
    init_ratio_test: float = 0.8
    init_max_hamming: int = 80
    init_min_inliers: int = 80
    #: the first map waits for this median parallax (two_view.initial_parallax: derotated, capped at
    #: init_parallax_max_over_raw × the raw displacement, since a wrong rotation from E inflates it)
    init_min_parallax_px: float = 3.0
    init_parallax_max_over_raw: float = 1.5
    init_min_points: int = 60
    #: ORB-SLAM's model selection, as a gate: while a homography (RANSAC, the same threshold) explains more
    #: than this fraction of the essential matrix's inliers, the motion is too close to a rotation for E
    #: to be trusted and the pair waits (low_parallax). On the 416×128 synthetic drive at 25 fps the first
    #: pair's ratio was 0.80 with E's translation 48 deg off; KITTI's first pairs are 0.2-0.56. 1: off.
    #: ATE on that drive 3.43 -> 0.16 m (the map starts 3 frames later); KITTI 00 / 01 / 03 unchanged.
    init_max_homography_ratio: float = 0.7
    # Triangulation (initial map and new points); RANSAC and the rest: TwoViewConfig.
    min_triangulation_angle_deg: float = 0.3
    # Tracking by guided search.
    search_radius_px: float = 15.0
    refine_radius_px: float = 4.0
    max_hamming: int = 80
    search_ratio: float = 0.9
    min_matches: int = 30
    pnp_threshold_px: float = 2.5
    pnp_iterations: int = 100
    pnp_confidence: float = 0.99
    refine_rounds: int = 3
    min_tracked: int = 30
    pose_min_observations: int = 3
    #: Weigh each keypoint by scale_factor^(-2 octave), ORB-SLAM's information of a keypoint found on a
    #: coarser pyramid level (64 % of the 2000 are above level 0 on KITTI), in the motion-only
    #: refinement (local_ba.refine_pose) and the local BA (its kernel on the whitened error), and scale
    #: its inlier thresholds by scale_factor^octave (the chi-square test); off: unweighted
    #: (solvePnPRefineLM) with fixed thresholds.
    octave_weights: bool = True
    #: The final pose uses only points whose widest triangulation angle reaches this (0: all): a depth's
    #: relative error grows as 1 / angle, and the pose inherits the depths' scale. Smaller-angle points
    #: are still matched and kept as inliers (they steer the rotation, not the scale). Off by default:
    #: 1.5 helped the real clips a little but broke the 416×128 synthetic drive (configs/run/orb-map.yaml).
    pose_min_angle_deg: float = 0.0
    #: The soft form of that gate: a map point's depth is uncertain by ``Z · σ / angle`` along the ray
    #: from the keyframe that created it (σ this angular sigma of the triangulation, in degrees; 0: off),
    #: and the motion-only refinement whitens each keypoint by its pixel sigma (octave) plus that depth
    #: uncertainty projected into the frame, so a low-angle point still steers the rotation but barely
    #: the translation along its flow (the information a 2×2 matrix, as a BA would marginalise it).
    pose_depth_sigma_deg: float = 0.0
    # Keyframes and new points.
    kf_track_ratio: float = 0.9
    kf_parallax_px: float = 5.0
    kf_max_frames: int = 2
    kf_min_frames: int = 2
    triangulation_keyframes: int = 4
    epipolar_px: float = 2.0
    new_point_max_hamming: int = 50
    new_point_ratio: float = 0.8
    new_point_min_angle_deg: float = 1.0
    #: New points only from keypoints found at or below this octave in both keyframes (7: all): coarse
    #: octaves' flow reads long on the synthetic drive; the real clips want them (configs/run/orb-map.yaml).
    new_point_max_octave: int = 7
    #: > 0: each keyframe observation of a map point (what the local BA fits) is moved by Lucas-Kanade (this
    #: window, full resolution, at most 1 px) from the point's latest earlier keyframe observation, so that the
    #: observations of a point follow its flow: ORB's detected flow reads long at coarse octaves as the image
    #: expands (benchmarks/bench_keypoint_bias.py) and made the map's new points near. 0: detected positions.
    obs_lk_window_px: int = 0
    #: ... with this many pyramid levels above full resolution, and kept only where tracking it back lands
    #: within obs_lk_fb_px of where it came from (0: no check)
    obs_lk_levels: int = 0
    obs_lk_fb_px: float = 0.0
    #: > 0: each keyframe observation of a map point is aligned (baselines.patch_align, SVO's feature
    #: alignment) against the point's first kept observation: that keyframe's patch of 2 x this half size,
    #: warped by the affine map its pose, the new keyframe's and the point's depth predict, searched from the
    #: detected keypoint; kept where it moves at most obs_align_max_shift_px with an RMS residual under
    #: obs_align_max_residual gray levels. The same surface point in every view, where a re-detected keypoint
    #: slides as the image expands. 0: detected positions.
    obs_align_half_px: int = 0
    obs_align_max_shift_px: float = 1.0
    obs_align_max_residual: float = 12.0
    #: keyframes whose images stay as alignment references (a point older than them starts from the
    #: oldest kept observation, itself aligned)
    obs_align_keyframes: int = 30
    thin_map_points: int = 300
    # Local bundle adjustment at every keyframe.
    local_ba: bool = True
    ba_keyframes: int = 10
    ba_fixed_keyframes: int = 2
    ba_iterations: int = 10
    ba_huber_px: float = 2.45
    ba_rel_tol: float = 0.001
    #: Self-calibration of the focal length (COLMAP refines it in its bundle adjustment): every local BA
    #: also refines one multiplier of fx and fy, with a prior of this relative sigma around the current
    #: estimate (a random walk from the given K, 0: K held); tracking, triangulation and the reported
    #: observations use the estimate. On the real KITTI clips COLMAP's own self-calibration lands at
    #: 0.972 / 0.977 x the published fx (KITTI 00 / 01; ATE 0.383 -> 0.189, 0.347 -> 0.100 m).
    focal_sigma: float = 0.005
    #: the estimate stays within this relative change of the given focal length
    focal_max_change: float = 0.2
    #: > 0 (with focal_sigma): while the map has at most this many keyframes, each local BA spans all of them
    #: with only the first held and the first baseline's length held (the map's unit), so the focal length is
    #: not pinned by a second held keyframe posed at the given K, and its prior sigma is
    #: focal_calibration_sigma (a young map is where the estimate has to move); then the normal window.
    focal_calibration_keyframes: int = 30
    focal_calibration_sigma: float = 0.01
    # The local map and culling.
    local_keyframes: int = 5
    cull_min_visible: int = 5
    cull_found_ratio: float = 0.25
    cull_min_observations: int = 3
    # Loss.
    relocalise_keyframes: int = 5
    reloc_ratio_test: float = 0.8
    reloc_min_inliers: int = 40
    max_lost_frames: int = 10
    #: A keyframe's mapping (new points along epipolar lines, the local BA, culling) runs in a second
    #: thread while the next frame is decoded and its ORB keypoints detected, as ORB-SLAM's local-mapping
    #: thread does; the next frame is tracked against the finished map, so the map and every tracked pose
    #: are the same as without it. What differs: a keyframe reports its tracked pose (not the BA's
    #: refinement of it), and so does its relative-pose measurement. Off: with OpenCV's two threads
    #: (the policy on two cores) it gained 2 % (KITTI 00 27.5 -> 28.0 fps), with one 15 % (22.7 ->
    #: 26.2), and the pose graph lost the refined keyframes (orb-map+gtsam on the KITTI 03 video 0.33
    #: -> 0.45 m).
    async_mapping: bool = False

    def __post_init__(self):
        super().__post_init__()
        positive(self, "min_features", "init_min_inliers", "init_min_points", "search_radius_px", "refine_radius_px",
                 "max_hamming", "min_matches", "pnp_threshold_px", "pnp_iterations", "refine_rounds", "min_tracked", "kf_parallax_px",
                 "kf_max_frames", "triangulation_keyframes", "epipolar_px", "new_point_max_hamming",
                 "local_keyframes", "relocalise_keyframes", "reloc_min_inliers", "ba_keyframes",
                 "ba_fixed_keyframes", "ba_iterations", "ba_huber_px", "max_lost_frames", "subpixel_window_px",
                 "subpixel_max_shift_px")
        at_least(self, 0.0, "ba_rel_tol", "pose_min_angle_deg", "pose_depth_sigma_deg", "focal_sigma")
        at_least(self, 0, "focal_calibration_keyframes", "obs_lk_window_px", "obs_lk_levels", "obs_lk_fb_px",
                 "new_point_max_octave", "obs_align_half_px")
        positive(self, "obs_align_max_shift_px", "obs_align_max_residual", "obs_align_keyframes")
        positive(self, "focal_calibration_sigma")
        at_least(self, 1.0, "init_parallax_max_over_raw")
        in_range(self, 0.0, 1.0, "focal_max_change", bounds="[)")
        in_range(self, 0.0, 1.0, "init_max_homography_ratio", bounds="(]")
        in_range(self, 0.0, 1.0, "init_ratio_test", "search_ratio", "new_point_ratio", "reloc_ratio_test",
                 "kf_track_ratio", "pnp_confidence", bounds="(]")
        at_least(self, self.min_features, "n_features")
        at_least(self, 6, "min_matches", "min_tracked")


# ------------------------------------------------------------------------------------------------
# Results of the pieces
# ------------------------------------------------------------------------------------------------

@dataclass
class _Tracked:
    """A frame posed against the map (or why not)."""

    ok: bool
    reason: str = ""
    detail: str = ""
    T_world_cam: np.ndarray | None = None
    #: Keypoint rows of the frame and map rows of the inlier matches (M,).
    kp_rows: np.ndarray | None = None
    map_rows: np.ndarray | None = None
    n_matches: int = 0
    n_inliers: int = 0
    reprojection_px: float = float("nan")
    pose_source: str = "map"
    reference_keyframe: int | None = None


def _fail(reason: str, detail: str, n_matches: int = 0, n_inliers: int = 0) -> _Tracked:
    return _Tracked(False, reason, detail, n_matches=n_matches, n_inliers=n_inliers)


def _pose_to_rt(T_world_cam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """OpenCV's (rvec, tvec) of ``T_cam_world`` (world → camera), float64 3×1 each."""
    T_cw = invert(T_world_cam)
    rvec, _ = cv2.Rodrigues(T_cw[:3, :3])
    return rvec.reshape(3, 1), T_cw[:3, 3].reshape(3, 1).copy()


def _rt_to_pose(rvec: np.ndarray, tvec: np.ndarray) -> np.ndarray:
    """``T_world_cam`` from OpenCV's world → camera (rvec, tvec)."""
    R, _ = cv2.Rodrigues(np.asarray(rvec, np.float64).reshape(3, 1))
    return invert(make_pose(R, np.asarray(tvec, np.float64).reshape(3)))


def _reprojection_px(X: np.ndarray, uv: np.ndarray, T_world_cam: np.ndarray, K: np.ndarray) -> np.ndarray:
    """(N,) pixel error of N×3 world points against N×2 observations; inf behind the camera."""
    proj, _ = project(X, T_world_cam, K)
    err = np.linalg.norm(proj - uv, axis=1)
    return np.where(np.isfinite(err), err, np.inf)


# ------------------------------------------------------------------------------------------------
# The front end
# ------------------------------------------------------------------------------------------------

class OrbMapFrontEnd(FrontEnd):
    """``orb``: map-based ORB tracking (module docstring). Options: every field of :class:`OrbMapConfig`.

    Args:
        config: None (defaults), an :class:`OrbMapConfig`, a mapping or a YAML preset path.
        gt_scale: DIAGNOSIS ONLY — the initial (and every re-initial) baseline takes its length from
            the frames' ground truth, so the map starts in metres; labelled in ``name``.
    """

    config_class = OrbMapConfig
    base_name = "orb-map"
    #: map-point ids name one scene point for the whole run: its keyframes feed bundle adjustment
    persistent_track_ids = True
    cli_options = frozenset({"gt_scale"})

    def __init__(self, config: Any = None, gt_scale: bool = False, **overrides):
        self.config: OrbMapConfig = load_config(OrbMapConfig, config, preset_for=self.base_name, **overrides)
        self.gt_scale = bool(gt_scale)
        self.name = f"{self.base_name}[gt-scale]" if self.gt_scale else self.base_name
        cfg = self.config
        self._orb = make_orb(cfg)
        self._orb_ahead = make_orb(cfg)  # prepare()'s own detector: it runs in the read-ahead thread
        #: the mapping thread (async_mapping), made on first use
        self._worker: ThreadPoolExecutor | None = None
        self._pending: tuple[Future, MapKeyframe] | None = None
        self.reset()

    # --- state -------------------------------------------------------------------------------
    def reset(self) -> None:
        self._join_mapping()  # a keyframe of the last run must not write into this one's map
        self._map = MapPoints()
        self._obs = Observations()
        self._keyframes: list[MapKeyframe] = []
        self._kf_counter = 0
        #: Map points the last keyframe observes (the reference of the track-ratio rule).
        self._kf_tracked = 0
        #: Initialisation reference: (frame index, pts, desc, T_world_cam, T_world_gt) while no map exists.
        self._init_ref: tuple | None = None
        self._last_T: np.ndarray | None = None
        #: The last reported pose (what a lost frame holds).
        self._held_T: np.ndarray | None = None
        self._last_index: int | None = None
        #: Motion model: 6-vector (translation, axis-angle) of ``T_last_cur`` per frame; None unknown.
        self._velocity: np.ndarray | None = None
        #: Translation norm per frame of the last tracked motion (scale of a re-initialisation).
        self._speed: float | None = None
        self._n_lost = 0
        self._counts = {"relocalised": 0, "reinitialised": 0, "keyframes": 0, "culled_points": 0}
        #: The focal length's estimate as a multiplier of the frames' fx, fy (focal_sigma; 1: as given).
        self._focal_scale = 1.0
        #: The map's first keyframe counter and first baseline length (its unit), set at initialisation.
        self._map_first_counter = 0
        self._map_unit = 1.0
        #: Keyframes whose images are alignment references (obs_align_half_px), by counter, oldest first,
        #: with their images as the alignment reads them.
        self._align_refs: dict[int, tuple[MapKeyframe, PatchImage]] = {}

    def _camera_K(self, frame: Frame) -> np.ndarray:
        """The intrinsics this front end works with: the frame's, at the focal length's estimate."""
        K = frame.camera.K
        return K if self._focal_scale == 1.0 else scale_focal(K, self._focal_scale)

    # --- the step ----------------------------------------------------------------------------
    def step(self, frame: Frame) -> StepResult:
        t0 = time.perf_counter()
        cfg = self.config
        if self.gt_scale and frame.T_world_cam is None:
            raise InputError(f"{self.name} needs ground-truth poses in the frames (frame {frame.index} has none)",
                             "use a source with ground truth or drop --gt-scale")
        pts, desc, self._octaves = self._prepared_for(frame) or self._detect(frame.gray, self._orb)
        self._join_mapping()  # the last keyframe's mapping ran while this frame was detected
        diag: dict = {"n_features": len(pts), "n_matches": 0, "n_inliers": 0, "keyframe": False,
                      "scale_source": "map", "pose_source": None, "reference_keyframe": None,
                      "reprojection_px": None, "n_map_points": len(self._map)}
        if len(pts) < cfg.min_features:
            return self._lost(frame, None, "no_features", f"{len(pts)} ORB keypoints < {cfg.min_features}", diag, t0)
        if not self._keyframes or self._init_ref is not None:
            return self._initialise(frame, pts, desc, diag, t0)

        K = self._camera_K(frame)
        tree = cKDTree(pts)
        gap = frame.index - self._last_index
        T_pred = self._last_T @ pose_from_vector(self._velocity * gap) if self._velocity is not None else self._last_T
        trk = self._track_local_map(frame, pts, desc, tree, T_pred, cfg.search_radius_px, wide_retry=True)
        if not trk.ok:
            rel = self._relocalise(frame, pts, desc, tree)
            if not rel.ok:
                diag.update(n_matches=trk.n_matches, n_inliers=trk.n_inliers, relocalisation=rel.detail)
                return self._lost(frame, pts, trk.reason, trk.detail, diag, t0, desc=desc)
            trk = rel
            self._counts["relocalised"] += 1
        T = trk.T_world_cam
        kf_ref = self._keyframes[-1]
        diag.update(n_matches=trk.n_matches, n_inliers=trk.n_inliers, reprojection_px=trk.reprojection_px,
                    pose_source=trk.pose_source, reference_keyframe=trk.reference_keyframe or kf_ref.index)
        parallax = self._parallax_to_keyframe(kf_ref, trk, pts, K, T)
        diag["derotated_parallax_px"] = parallax
        since = frame.index - kf_ref.index
        is_kf = (since >= cfg.kf_max_frames or trk.n_inliers < cfg.kf_track_ratio * self._kf_tracked
                 or (np.isfinite(parallax) and parallax >= cfg.kf_parallax_px))
        # Not sooner than kf_min_frames after the last one (the cost is BA + triangulation), unless the
        # map is thinning out.
        is_kf &= since >= cfg.kf_min_frames or trk.n_inliers < cfg.thin_map_points
        self._accept(frame.index, T)
        observations = None
        if is_kf and cfg.async_mapping:
            # Everything this step reports is read before the mapping thread starts writing the map.
            measurement = self._measurement(kf_ref, frame.index, T, trk, K)
            diag.update(keyframe=True, n_map_points=len(self._map))
            observations = self._insert_keyframe(frame, pts, desc, T, trk.kp_rows, trk.map_rows, defer=True)
            return self._finish(frame, T, [measurement], False, diag, t0, True, observations)
        if is_kf:  # local BA refines this frame's pose too: report the refined one
            observations = self._insert_keyframe(frame, pts, desc, T, trk.kp_rows, trk.map_rows)
            T = self._last_T.copy()
        measurement = self._measurement(kf_ref, frame.index, T, trk, K)
        diag.update(keyframe=is_kf, n_map_points=len(self._map))
        return self._finish(frame, T, [measurement], False, diag, t0, is_kf, observations)

    def run(self, frames: Iterable[Frame], progress: ProgressFn | None = None) -> RunResult:
        result = super().run(frames, progress)
        self._join_mapping()
        result.notes.update(self._counts)
        cfg = self.config
        if cfg.focal_sigma > 0:
            result.notes["focal_scale"] = self._focal_scale  # the self-calibrated fx / the given fx
            # An estimate held at its bound is not a calibration: the motion did not determine the focal length (a
            # wrong first map pulls it there too), or the given one is farther off than the bound allows.
            result.notes["focal_at_bound"] = bool(abs(self._focal_scale - 1.0) >= cfg.focal_max_change * (1 - 1e-9))
            result.notes["focal_max_change"] = cfg.focal_max_change
        return result

    # --- the mapping thread ------------------------------------------------------------------
    def _join_mapping(self) -> None:
        """Wait for the last keyframe's mapping (re-raising its error); the motion model then starts
        from the keyframe's refined pose, as when the mapping runs in line."""
        if self._pending is None:
            return
        job, kf = self._pending
        self._pending = None
        job.result()
        self._take_refined_pose(kf)

    def _take_refined_pose(self, kf: MapKeyframe) -> None:
        """After ``kf``'s mapping: the motion model starts from the BA's pose of it when it is the last frame."""
        if self._last_index == kf.index:
            self._last_T = kf.T_world_cam.copy()

    # --- features ----------------------------------------------------------------------------
    #: Keypoints depend on the frame alone: run() detects them in the read-ahead thread (KITTI 00, two
    #: OpenCV threads: 21.7 -> 26.0 fps, one: 18.7 -> 23.4; poses identical).
    prepares = True

    def prepare(self, frame: Frame) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self._detect(frame.gray, self._orb_ahead)

    def _detect(self, gray: np.ndarray, orb: cv2.ORB) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Bucketed ORB keypoints (N×2 float32), descriptors (N×32 uint8) and octaves (N,) of an H×W
        image; reads only the config (it runs in the read-ahead thread, see :meth:`prepare`)."""
        cfg = self.config
        up = max(1, int(np.ceil(cfg.min_detection_height_px / gray.shape[0])))
        if up > 1:  # small images are upsampled for detection (see OrbConfig.min_detection_height_px)
            gray = cv2.resize(gray, (gray.shape[1] * up, gray.shape[0] * up), interpolation=cv2.INTER_LINEAR)
        pts, desc, octaves = detect_orb_bucketed(gray, orb, cfg.n_features, cfg.grid_cols, cfg.grid_rows,
                                                 pixel_centres=cfg.pixel_centres)
        if cfg.subpixel and len(pts):
            pts = self._subpixel(gray, pts)
        if up > 1:  # pixel centres: u_small = (u_big + 0.5) / up − 0.5
            pts = ((pts + 0.5) / up - 0.5).astype(np.float32)
        return pts, desc, octaves

    def _subpixel(self, gray: np.ndarray, pts: np.ndarray) -> np.ndarray:
        """Keypoints moved to the sub-pixel corner nearby (FAST's are integer pixels of their pyramid level);
        those that would move further than ``subpixel_max_shift_px`` keep their position."""
        cfg = self.config
        w = int(cfg.subpixel_window_px)
        h_img, w_img = gray.shape[:2]
        inside = ((pts[:, 0] >= w + 1) & (pts[:, 0] <= w_img - w - 2) & (pts[:, 1] >= w + 1)
                  & (pts[:, 1] <= h_img - w - 2))
        if not inside.any():
            return pts
        ref = pts[inside].reshape(-1, 1, 2).copy()
        cv2.cornerSubPix(gray, ref, (w, w), (-1, -1),
                         (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 10, 0.01))
        ref = ref.reshape(-1, 2)
        moved = np.linalg.norm(ref - pts[inside], axis=1)
        ok = np.isfinite(moved) & (moved <= cfg.subpixel_max_shift_px)
        out = pts.copy()
        rows = np.flatnonzero(inside)[ok]
        out[rows] = ref[ok]
        return out.astype(np.float32)

    def _knn(self, desc_query: np.ndarray, desc_train: np.ndarray, ratio: float,
             max_distance: int) -> tuple[np.ndarray, np.ndarray]:
        """Brute-force Hamming matches with Lowe's ratio test, one train row per query: (q, t) rows."""
        empty = np.zeros(0, np.int64)
        if len(desc_query) < 2 or len(desc_train) < 2:
            return empty, empty
        q, t, d = knn2(desc_query, desc_train)
        q, t, _ = best_per_query(q, t, d, max_distance=max_distance, ratio=ratio)
        return q, t

    # --- initialisation ----------------------------------------------------------------------
    def _initialise(self, frame: Frame, pts, desc, diag: dict, t0: float) -> StepResult:
        """Essential matrix against the reference frame; starts the map when well posed."""
        cfg = self.config
        held = self._last_T if self._last_T is not None else np.eye(4)
        if self._init_ref is None:  # the very first usable frame anchors the world
            self._init_ref = (frame.index, pts, desc, held.copy(), frame.T_world_cam, self._octaves.copy())
            self._accept(frame.index, held)
            diag.update(keyframe=True, pose_source="origin", scale_source="origin")
            self._keyframes = [MapKeyframe(frame.index, 0, held.copy(), pts, desc, np.full(len(pts), -1, np.int64),
                                           self._octaves.copy())]
            self._kf_counter = 1
            return self._finish(frame, held, [], False, diag, t0, True, None)
        ref_index, ref_pts, ref_desc, T_world_ref, T_gt_ref, ref_octaves = self._init_ref
        K = self._camera_K(frame)
        q, t = self._knn(ref_desc, desc, cfg.init_ratio_test, cfg.init_max_hamming)
        diag.update(n_matches=len(q), reference_keyframe=ref_index, initialising=True)
        if len(q) < cfg.init_min_inliers:
            # The reference has drifted out of view: this frame becomes the new reference.
            self._restart_reference(frame, pts, desc, held)
            return self._lost(frame, None, "few_matches",
                              f"{len(q)} matches to initialisation reference {ref_index} < {cfg.init_min_inliers}",
                              diag, t0, keep_reference=True)
        two = estimate_relative_pose(ref_pts[q], pts[t], K, threshold_px=cfg.ransac_threshold_px,
                                     confidence=cfg.ransac_confidence, max_iters=cfg.ransac_max_iters,
                                     min_inliers=cfg.init_min_inliers, method=cfg.ransac_method)
        diag["n_inliers"] = two.n_inliers
        if not two.ok:
            return self._lost(frame, None, "init_failed", two.reason, diag, t0, keep_reference=True)
        inl = two.inliers
        if cfg.init_max_homography_ratio < 1.0:
            _, h_mask = cv2.findHomography(ref_pts[q], pts[t], cv2.USAC_ACCURATE, cfg.ransac_threshold_px,
                                           confidence=cfg.ransac_confidence, maxIters=cfg.ransac_max_iters)
            h_ratio = 0.0 if h_mask is None else float(h_mask.sum()) / max(two.n_inliers, 1)
            diag["homography_ratio"] = h_ratio
            if h_ratio > cfg.init_max_homography_ratio:
                return self._lost(frame, None, "low_parallax",
                                  f"a homography explains {h_ratio:.2f} of the essential matrix's inliers > "
                                  f"{cfg.init_max_homography_ratio} (reference {ref_index})", diag, t0,
                                  keep_reference=True)
        # The essential matrix's own rotation can be wrong at low parallax and inflate the derotated parallax (the
        # synthetic drive, seed 0, one replay: 10.1 px derotated against 1.6 px raw from a 1 m step, a map that fits
        # to 0.26 px and then pulls the focal length to its -20 % bound: path -70 %); two_view.initial_parallax.
        parallax, derotated, raw = initial_parallax(ref_pts[q][inl], pts[t][inl], K, two.T_i_j,
                                                    max_over_raw=cfg.init_parallax_max_over_raw)
        diag.update(derotated_parallax_px=derotated, raw_parallax_px=raw)
        if parallax < cfg.init_min_parallax_px:
            return self._lost(frame, None, "low_parallax",
                              f"median parallax {parallax:.2f} px (derotated {derotated:.2f}, raw {raw:.2f}) < "
                              f"{cfg.init_min_parallax_px} px to reference {ref_index}", diag, t0, keep_reference=True)
        tri = triangulate(ref_pts[q][inl], pts[t][inl], K, two.T_i_j, max_reprojection_px=cfg.max_reprojection_px,
                          min_angle_deg=cfg.min_triangulation_angle_deg)
        if tri.n_valid < cfg.init_min_points:
            return self._lost(frame, None, "init_failed",
                              f"{tri.n_valid} triangulated points < {cfg.init_min_points} (reference {ref_index})",
                              diag, t0, keep_reference=True)
        gap = frame.index - ref_index
        if self.gt_scale:
            baseline, source = float(np.linalg.norm(relative_pose(T_gt_ref, frame.T_world_cam)[:3, 3])), "ground_truth"
        elif self._speed is not None:
            baseline, source = self._speed * gap, "constant_speed"
        else:
            baseline, source = 1.0, "gauge"
        T_ref_cur = two.T_i_j.copy()
        T_ref_cur[:3, 3] *= baseline
        T = T_world_ref @ T_ref_cur
        # The map: points in the world frame, observed by the reference keyframe and this one.
        v = tri.valid
        X_world = (tri.X_i[v] * baseline) @ T_world_ref[:3, :3].T + T_world_ref[:3, 3]
        ref_rows, cur_rows = q[inl][v], t[inl][v]
        self._map.clear()
        ref_kf = MapKeyframe(ref_index, self._kf_counter, T_world_ref.copy(), ref_pts, ref_desc,
                             np.full(len(ref_pts), -1, np.int64), ref_octaves)
        self._map_first_counter, self._map_unit = self._kf_counter, baseline
        self._kf_counter += 1
        self._keyframes = [ref_kf]
        ids = self._map.add(X_world, desc[cur_rows], self._kf_counter, angle_deg=tri.angle_deg[v],
                            ref_centre=T_world_ref[:3, 3])
        ref_kf.point_ids[ref_rows] = ids
        self._obs = Observations()
        self._obs.add(ids, ref_kf.counter, ref_rows, ref_pts[ref_rows])
        self._init_ref = None
        self._velocity = pose_to_vector(T_ref_cur) / gap
        self._accept(frame.index, T)
        observations = self._insert_keyframe(frame, pts, desc, T, cur_rows, np.arange(len(ids)), triangulate_new=False)
        err = tri.rms_reprojection_px()
        diag.update(keyframe=True, pose_source="essential", scale_source=source, n_map_points=len(self._map),
                    reprojection_px=err, initialised=True)
        trk = _Tracked(True, T_world_cam=T, n_inliers=len(ids), reprojection_px=err)
        measurement = self._measurement(ref_kf, frame.index, T, trk, K)
        return self._finish(frame, T, [measurement], False, diag, t0, True, observations)

    def _restart_reference(self, frame: Frame, pts, desc, T_world: np.ndarray) -> None:
        self._init_ref = (frame.index, pts, desc, T_world.copy(), frame.T_world_cam, self._octaves.copy())

    # --- tracking ----------------------------------------------------------------------------
    def _track_local_map(self, frame: Frame, pts, desc, tree: cKDTree, T_pred: np.ndarray, radius_px: float,
                         wide_retry: bool = False) -> _Tracked:
        """Guided search of the local map around its projections at ``T_pred``, PnP, refinement,
        a second search at the refined pose, refinement again."""
        cfg = self.config
        K = self._camera_K(frame)
        h, w = frame.gray.shape[:2]
        rows = np.flatnonzero(self._map.last_kf >= self._kf_counter - cfg.local_keyframes)
        if len(rows) < cfg.min_matches:
            return _fail("few_matches", f"local map has {len(rows)} points < {cfg.min_matches}")

        def search(T: np.ndarray, radius: float):
            uv, _ = project(self._map.X[rows], T, K)
            vis = np.isfinite(uv).all(axis=1) & (uv[:, 0] >= 0) & (uv[:, 0] <= w - 1) & (uv[:, 1] >= 0) & (uv[:, 1] <= h - 1)
            vrows = rows[vis]
            mr, kr, _ = search_by_projection(uv[vis], self._map.desc[vrows], tree, desc, radius,
                                             max_distance=cfg.max_hamming, ratio=cfg.search_ratio)
            return vrows, vrows[mr], kr

        vrows, mrows, krows = search(T_pred, radius_px)
        if len(mrows) < cfg.min_matches and wide_retry:  # ORB-SLAM doubles the window before giving up
            vrows, mrows, krows = search(T_pred, 2.0 * radius_px)
        if len(mrows) < cfg.min_matches:
            return _fail("few_matches", f"{len(mrows)} map points matched around their projections < {cfg.min_matches}",
                         len(mrows))
        T, inl = self._pnp(self._map.X[mrows], pts[krows], K, T_pred)
        if T is None or inl.sum() < cfg.min_tracked:
            return _fail("pnp_failed", f"PnP-RANSAC on {len(mrows)} matches kept {0 if T is None else int(inl.sum())} "
                         f"inliers < {cfg.min_tracked}", len(mrows), 0 if T is None else int(inl.sum()))
        T, inl = self._refine(self._map.X[mrows], pts[krows], K, T, inl, weights=self._weights(krows))
        # Second pass: the refined pose predicts much better, so a narrow window finds the rest.
        vrows, mrows, krows = search(T, cfg.refine_radius_px)
        if len(mrows) < cfg.min_tracked:
            return _fail("few_inliers", f"{len(mrows)} map points near their projections at the refined pose "
                         f"< {cfg.min_tracked}", len(mrows))
        weights = self._weights(krows)
        inl = _reprojection_px(self._map.X[mrows], pts[krows], T, K) <= 2.0 * self._threshold(weights)
        # The final pose from confirmed points only (seen by pose_min_observations keyframes): a point
        # from two keyframes carries the selection bias of its triangulation-angle cut (near), and
        # posing with it shrank the scale on KITTI 03; unconfirmed points are still matched (that is
        # how they get confirmed) and kept when they fit the pose. Points triangulated under less than
        # pose_min_angle_deg do not pose it either (their depth, and so the scale, is the least certain).
        confirmed = self._map.n_obs[mrows] >= cfg.pose_min_observations
        if cfg.pose_min_angle_deg > 0:
            confirmed &= self._map.angle_deg[mrows] >= cfg.pose_min_angle_deg
        if (inl & confirmed).sum() >= cfg.min_tracked:
            T, _ = self._refine(self._map.X[mrows], pts[krows], K, T, inl & confirmed, restrict=confirmed,
                                weights=weights, map_rows=mrows)
            inl = _reprojection_px(self._map.X[mrows], pts[krows], T, K) <= self._threshold(weights)
        else:
            T, inl = self._refine(self._map.X[mrows], pts[krows], K, T, inl, weights=weights, map_rows=mrows)
        n_inl = int(inl.sum())
        if n_inl < cfg.min_tracked:
            return _fail("few_inliers", f"{n_inl} inliers after refinement < {cfg.min_tracked}", len(mrows), n_inl)
        self._map.n_visible[vrows] += 1
        self._map.n_found[mrows[inl]] += 1
        err = _reprojection_px(self._map.X[mrows[inl]], pts[krows[inl]], T, K)
        return _Tracked(True, T_world_cam=T, kp_rows=krows[inl], map_rows=mrows[inl], n_matches=len(mrows),
                        n_inliers=n_inl, reprojection_px=float(np.sqrt(np.mean(err ** 2))))

    def _pnp(self, X: np.ndarray, uv: np.ndarray, K: np.ndarray, T_guess: np.ndarray | None,
             iterations: int | None = None) -> tuple[np.ndarray | None, np.ndarray]:
        """PnP-RANSAC of N×3 world points and N×2 pixels: ``(T_world_cam or None, inliers (N,) bool)``."""
        cfg = self.config
        n = len(X)
        none = (None, np.zeros(n, dtype=bool))
        if n < 6:
            return none
        kwargs = dict(iterationsCount=iterations or cfg.pnp_iterations, reprojectionError=cfg.pnp_threshold_px,
                      confidence=cfg.pnp_confidence)
        try:
            if T_guess is not None:
                rvec, tvec = _pose_to_rt(T_guess)
                ok, rvec, tvec, idx = cv2.solvePnPRansac(X.astype(np.float64), uv.astype(np.float64), K, None, rvec,
                                                         tvec, True, flags=cv2.SOLVEPNP_ITERATIVE, **kwargs)
            else:
                ok, rvec, tvec, idx = cv2.solvePnPRansac(X.astype(np.float64), uv.astype(np.float64), K, None,
                                                         flags=cv2.SOLVEPNP_EPNP, **kwargs)
        except cv2.error:
            return none
        if not ok or idx is None or not np.all(np.isfinite(rvec)) or not np.all(np.isfinite(tvec)):
            return none
        inl = np.zeros(n, dtype=bool)
        inl[idx.ravel()] = True
        return _rt_to_pose(rvec, tvec), inl

    def _refine(self, X: np.ndarray, uv: np.ndarray, K: np.ndarray, T: np.ndarray,
                inl: np.ndarray, restrict: np.ndarray | None = None, weights: np.ndarray | None = None,
                map_rows: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Motion-only refinement: Levenberg-Marquardt on the inliers, outliers reclassified each round
        (ORB-SLAM's ``PoseOptimization`` rounds, with a hard threshold instead of its Huber kernel)."""
        cfg = self.config
        threshold = self._threshold(weights)
        for _ in range(cfg.refine_rounds):
            if inl.sum() < 6:
                break
            if weights is not None:
                info = weights if map_rows is None else self._depth_information(map_rows, T, K, weights)
                T = refine_pose(T, X[inl], uv[inl], K, info[inl])
            else:
                rvec, tvec = _pose_to_rt(T)
                try:
                    rvec, tvec = cv2.solvePnPRefineLM(X[inl].astype(np.float64), uv[inl].astype(np.float64), K,
                                                      None, rvec, tvec)
                except cv2.error:
                    break
                if not (np.all(np.isfinite(rvec)) and np.all(np.isfinite(tvec))):
                    break
                T = _rt_to_pose(rvec, tvec)
            new = _reprojection_px(X, uv, T, K) <= threshold
            if restrict is not None:
                new &= restrict
            if np.array_equal(new, inl):
                break
            inl = new
        return T, inl

    def _threshold(self, weights: np.ndarray | None):
        """The inlier threshold (px) of keypoints of these information ``weights``: ``pnp_threshold_px``
        times each keypoint's octave sigma (ORB-SLAM's chi-square test), or as it is without weights."""
        return self.config.pnp_threshold_px if weights is None else self.config.pnp_threshold_px / np.sqrt(weights)

    def _depth_information(self, rows: np.ndarray, T_world_cam: np.ndarray, K: np.ndarray,
                           weights: np.ndarray) -> np.ndarray:
        """Information (N×2×2, octave-0 pixels) of the map points ``rows`` seen at ``T_world_cam`` with
        keypoint ``weights``: the inverse of ``I / w + δ δᵀ``, δ the pixel shift of a one-sigma depth
        error along the point's creation ray (``pose_depth_sigma_deg``); scalar ``weights`` when off."""
        sigma = np.radians(self.config.pose_depth_sigma_deg)
        if sigma <= 0:
            return weights
        m = self._map
        X = m.X[rows]
        ray = X - m.ref_centre[rows]
        depth = np.linalg.norm(ray, axis=1)
        angle = np.radians(np.maximum(m.angle_deg[rows], 1e-3))
        step = (ray / np.maximum(depth, 1e-12)[:, None]) * (depth * sigma / angle)[:, None]  # N×3, world
        R_cw = T_world_cam[:3, :3].T
        Xc = (X - T_world_cam[:3, 3]) @ R_cw.T
        _, J = project_with_jacobian(Xc, K)
        delta = np.einsum("nij,nj->ni", J, step @ R_cw.T)  # the step in camera coordinates, to pixels
        # (I/w + δδᵀ)⁻¹ = w (I − w δδᵀ / (1 + w |δ|²))   (Sherman-Morrison)
        w = np.asarray(weights, np.float64)
        outer = delta[:, :, None] * delta[:, None, :]
        shrink = (w / (1.0 + w * np.sum(delta ** 2, axis=1)))[:, None, None]
        return w[:, None, None] * (np.eye(2) - shrink * outer)

    def _octave_information(self, octaves: np.ndarray) -> np.ndarray:
        """``scale_factor^(-2 octave)``: ORB-SLAM's inverse variance of a keypoint found on a coarser level."""
        return self.config.scale_factor ** (-2.0 * octaves)

    def _weights(self, rows: np.ndarray) -> np.ndarray | None:
        """Information weights of the current frame's keypoints ``rows`` (None without ``octave_weights``)."""
        return self._octave_information(self._octaves[rows]) if self.config.octave_weights else None

    def _relocalise(self, frame: Frame, pts, desc, tree: cKDTree) -> _Tracked:
        """Descriptor matches to the map points of the previous keyframes (newest first), PnP-RANSAC
        without a prior, then the local-map search at that pose."""
        cfg = self.config
        K = self._camera_K(frame)
        tried = []
        for kf in reversed(self._keyframes[-cfg.relocalise_keyframes:]):
            mapped = np.flatnonzero(kf.point_ids >= 0)
            rows, present = self._map.rows(kf.point_ids[mapped])
            mapped, rows = mapped[present], rows[present]
            q, t = self._knn(kf.desc[mapped], desc, cfg.reloc_ratio_test, cfg.max_hamming)
            if len(q) < cfg.reloc_min_inliers:
                tried.append(f"{kf.index}: {len(q)} matches")
                continue
            T, inl = self._pnp(self._map.X[rows[q]], pts[t], K, None, iterations=5 * cfg.pnp_iterations)
            if T is None or inl.sum() < cfg.reloc_min_inliers:
                tried.append(f"{kf.index}: PnP {0 if T is None else int(inl.sum())} inliers")
                continue
            T, inl = self._refine(self._map.X[rows[q]], pts[t], K, T, inl)
            trk = self._track_local_map(frame, pts, desc, tree, T, cfg.refine_radius_px)
            if trk.ok:
                trk.pose_source = "relocalised"
                trk.reference_keyframe = kf.index
                return trk
            tried.append(f"{kf.index}: {trk.reason}")
        return _fail("relocalisation_failed", "relocalisation against keyframes " + "; ".join(tried))

    def _parallax_to_keyframe(self, kf: MapKeyframe, trk: _Tracked, pts, K, T) -> float:
        """Median derotated parallax (px) of the tracked map points the last keyframe also observes."""
        ids = self._map.ids[trk.map_rows]
        _, a, b = np.intersect1d(kf.point_ids, ids, assume_unique=False, return_indices=True)
        if len(a) < 10:
            return float("nan")
        T_kf_cur = relative_pose(kf.T_world_cam, T)
        return float(np.median(derotated_parallax(kf.pts[a].astype(np.float64), pts[trk.kp_rows[b]].astype(np.float64),
                                                  K, T_kf_cur)))

    # --- keyframes and the map ---------------------------------------------------------------
    def _insert_keyframe(self, frame: Frame, pts, desc, T: np.ndarray, kp_rows: np.ndarray, map_rows: np.ndarray,
                         triangulate_new: bool = True, defer: bool = False) -> TrackObservations:
        """Make the frame a keyframe: record its observations, then map it (:meth:`_map_keyframe`: new
        points with the previous keyframes, local BA, culling), in the mapping thread when ``defer``;
        returns its observations for a bundle-adjustment back end (the map points it tracked)."""
        cfg = self.config
        K = self._camera_K(frame)
        counter = self._kf_counter
        self._kf_counter += 1
        self._counts["keyframes"] += 1
        m = self._map
        m.n_obs[map_rows] += 1
        m.last_kf[map_rows] = counter
        m.widen_angles(map_rows, T[:3, 3])
        m.desc[map_rows] = desc[kp_rows]  # the newest look of a point matches the next frames best
        kf = MapKeyframe(frame.index, counter, T.copy(), pts, desc, np.full(len(pts), -1, np.int64),
                         self._octaves.copy(),
                         frame.gray if cfg.obs_lk_window_px > 0 or cfg.obs_align_half_px > 0 else None)
        kf.point_ids[kp_rows] = m.ids[map_rows]
        if cfg.obs_align_half_px > 0:
            self._align_refs[counter] = (kf, PatchImage(kf.gray))
            while len(self._align_refs) > cfg.obs_align_keyframes:
                del self._align_refs[next(iter(self._align_refs))]
        self._obs.add(m.ids[map_rows], counter, kp_rows, self._observed_uv(kf, m.ids[map_rows], pts[kp_rows], K))
        # Oldest first: the widest baseline triangulates a keypoint when several could.
        partners = self._keyframes[-cfg.triangulation_keyframes:] if triangulate_new else []
        keep = max(cfg.relocalise_keyframes, cfg.triangulation_keyframes, cfg.ba_keyframes)
        if self._calibrating():
            keep = max(keep, cfg.focal_calibration_keyframes)
        self._keyframes = (self._keyframes + [kf])[-keep:]
        self._kf_tracked = len(map_rows)
        # What a track back end gets: the map points this keyframe tracked, not the two-view points it is
        # about to triangulate (unconfirmed, many culled within two keyframes; the back end meets the
        # survivors in the next keyframes). orb-map+gtsam-ba KITTI 00 / 01 / 03 0.347 / 0.525 / 1.433 m
        # with them, 0.366 / 0.498 / 0.644 m without.
        observations = self._observations(kf, K)
        if defer:
            self._pending = (self._mapping_worker().submit(self._map_keyframe, kf, partners, K), kf)
            return observations
        self._map_keyframe(kf, partners, K)
        self._take_refined_pose(kf)
        return observations

    def _map_keyframe(self, kf: MapKeyframe, partners: list[MapKeyframe], K: np.ndarray) -> None:
        """New points between ``kf`` and each of ``partners``, the local BA (which refines ``kf``'s
        pose too), culling."""
        cfg = self.config
        for prev in partners:
            self._new_points(prev, kf, K, kf.counter)
        if cfg.local_ba and len(self._keyframes) > cfg.ba_fixed_keyframes:
            self._local_ba(K)
        self._cull(kf.counter)

    def _observations(self, kf: MapKeyframe, K: np.ndarray) -> TrackObservations:
        """The map points ``kf`` observes now: ids, pixels and depths at its pose."""
        m = self._map
        rows, present = m.rows(kf.point_ids)
        seen = (kf.point_ids >= 0) & present
        _, depth = project(m.X[rows[seen]], kf.T_world_cam, K)
        return TrackObservations(kf.point_ids[seen], kf.pts[seen], K, depth)

    def _mapping_worker(self) -> ThreadPoolExecutor:
        if self._worker is None:
            self._worker = ThreadPoolExecutor(max_workers=1, thread_name_prefix="orb-map-mapping")
        return self._worker

    def _new_points(self, prev: MapKeyframe, kf: MapKeyframe, K: np.ndarray, counter: int) -> int:
        """Triangulate keypoints unmapped in both keyframes (matched along epipolar lines)."""
        cfg = self.config
        m = self._map
        _, prev_present = m.rows(prev.point_ids)
        ua = np.flatnonzero(((prev.point_ids < 0) | ~prev_present) & (prev.octaves <= cfg.new_point_max_octave))
        ub = np.flatnonzero((kf.point_ids < 0) & (kf.octaves <= cfg.new_point_max_octave))
        T_a_b = relative_pose(prev.T_world_cam, kf.T_world_cam)
        if len(ua) == 0 or len(ub) == 0 or np.linalg.norm(T_a_b[:3, 3]) <= 0:
            return 0
        ra, rb = search_epipolar(prev.pts[ua], prev.desc[ua], kf.pts[ub], kf.desc[ub], K, T_a_b,
                                 max_line_px=cfg.epipolar_px, max_distance=cfg.new_point_max_hamming,
                                 ratio=cfg.new_point_ratio)
        if len(ra) == 0:
            return 0
        a, b = ua[ra], ub[rb]
        # A thin map (a sharp turn, points leaving the view) takes what it can get: low-angle points
        # are noisier (and, cut at a threshold, biased near) but better than losing track.
        thin = int((kf.point_ids >= 0).sum()) < cfg.thin_map_points
        uv_b = kf.pts[b].astype(np.float64)
        if cfg.obs_align_half_px > 0 and prev.gray is not None and kf.gray is not None:
            uv_b = self._aligned_pair(prev, kf, prev.pts[a], uv_b, T_a_b, K)
        tri = triangulate(prev.pts[a], uv_b, K, T_a_b, max_reprojection_px=cfg.max_reprojection_px,
                          min_angle_deg=cfg.min_triangulation_angle_deg if thin else cfg.new_point_min_angle_deg)
        v = tri.valid
        if not v.any():
            return 0
        Tw = prev.T_world_cam
        X_world = tri.X_i[v] @ Tw[:3, :3].T + Tw[:3, 3]
        ids = m.add(X_world, kf.desc[b[v]], counter, angle_deg=tri.angle_deg[v], ref_centre=Tw[:3, 3])
        prev.point_ids[a[v]] = ids
        kf.point_ids[b[v]] = ids
        self._obs.add(ids, prev.counter, a[v], prev.pts[a[v]])
        aligned = cfg.obs_align_half_px > 0  # the second views are aligned already
        self._obs.add(ids, kf.counter, b[v], uv_b[v] if aligned else self._relocalised(kf, ids, uv_b[v]))
        return len(ids)

    def _aligned_pair(self, prev: MapKeyframe, kf: MapKeyframe, uv_a: np.ndarray, uv_b: np.ndarray, T_a_b: np.ndarray,
                      K: np.ndarray) -> np.ndarray:
        """``kf``'s keypoints ``uv_b`` (N×2) of new matches aligned against ``prev``'s patches at ``uv_a``,
        warped at the depth the detected pair triangulates to: a new point's second view is the same surface
        point as its first (see obs_align_half_px); unchanged where that fails."""
        first = triangulate(uv_a, uv_b, K, T_a_b, max_reprojection_px=np.inf)
        return self._align_at_depth(self._patch_image(prev), uv_a, first.X_i[:, 2], invert(T_a_b), K,
                                    self._patch_image(kf), uv_b)

    def _align_at_depth(self, ref_image: PatchImage, uv_ref: np.ndarray, depth: np.ndarray, T_cur_ref: np.ndarray,
                        K: np.ndarray, cur_image: PatchImage, uv_start: np.ndarray) -> np.ndarray:
        """``uv_start`` (N×2) aligned against the reference patches at ``uv_ref`` (N×2), warped for surfaces at
        ``depth`` (N,) in the reference camera (obs_align_half_px's settings); unchanged where the depth is not
        ahead of the camera or the alignment fails."""
        cfg = self.config
        out = np.asarray(uv_start, np.float64).reshape(-1, 2).copy()
        ahead = np.isfinite(depth) & (depth > 0)
        if not ahead.any():
            return out
        uv_ref = np.asarray(uv_ref, np.float64)[ahead]
        A = affine_from_depth(uv_ref, depth[ahead], T_cur_ref, K)
        res = align_patches(ref_image, uv_ref, A, cur_image, out[ahead], half=int(cfg.obs_align_half_px),
                            max_shift_px=cfg.obs_align_max_shift_px, max_residual=cfg.obs_align_max_residual)
        out[np.flatnonzero(ahead)[res.ok]] = res.uv[res.ok]
        return out

    def _observed_uv(self, kf: MapKeyframe, pids: np.ndarray, uv: np.ndarray, K: np.ndarray) -> np.ndarray:
        """The pixels (N×2) recorded as ``kf``'s observations of map points ``pids`` detected at ``uv``:
        aligned (obs_align_half_px), moved by Lucas-Kanade (obs_lk_window_px) or as detected."""
        if self.config.obs_align_half_px > 0:
            return self._aligned(kf, pids, uv, K)
        return self._relocalised(kf, pids, uv)

    def _patch_image(self, kf: MapKeyframe) -> PatchImage:
        """``kf``'s image as the alignment reads it (kept with the references)."""
        held = self._align_refs.get(kf.counter)
        return held[1] if held is not None and held[0] is kf else PatchImage(kf.gray)

    def _aligned(self, kf: MapKeyframe, pids: np.ndarray, uv: np.ndarray, K: np.ndarray) -> np.ndarray:
        """``uv`` (N×2) of ``kf``'s observations of map points ``pids`` (unique), each aligned against the
        point's earliest observation in a reference keyframe (``obs_align_half_px``); unchanged where there is
        none or the alignment fails."""
        out = np.asarray(uv, np.float64).reshape(-1, 2).copy()
        refs = self._align_refs
        if kf.gray is None or len(pids) == 0 or not refs:
            return out
        obs = self._obs
        ref_obs, rows = obs.rows_per_point(pids, kf.counter, among=np.fromiter(refs, np.int64))
        if len(ref_obs) == 0:
            return out
        map_rows, present = self._map.rows(obs.pid[ref_obs])
        cur = self._patch_image(kf)
        for counter in np.unique(obs.kf[ref_obs]):
            ref, ref_image = refs[int(counter)]
            if ref.gray.shape != kf.gray.shape:
                continue
            sel = np.flatnonzero((obs.kf[ref_obs] == counter) & present)
            if not len(sel):
                continue
            _, depth = project(self._map.X[map_rows[sel]], ref.T_world_cam, K)
            out[rows[sel]] = self._align_at_depth(ref_image, obs.uv[ref_obs[sel]], depth,
                                                  relative_pose(kf.T_world_cam, ref.T_world_cam), K, cur,
                                                  out[rows[sel]])
        return out

    def _relocalised(self, kf: MapKeyframe, pids: np.ndarray, uv: np.ndarray) -> np.ndarray:
        """``uv`` (N×2) of ``kf``'s observations of map points ``pids`` (unique), each moved by Lucas-Kanade from
        the point's latest earlier keyframe observation (``obs_lk_window_px``); unchanged where there is none,
        its keyframe is gone, or LK fails or moves it more than 1 px."""
        cfg = self.config
        w = int(cfg.obs_lk_window_px)
        out = np.asarray(uv, np.float64).reshape(-1, 2).copy()
        if w <= 0 or kf.gray is None or len(pids) == 0:
            return out
        obs = self._obs
        latest, rows = obs.rows_per_point(pids, kf.counter, latest=True)
        if len(latest) == 0:
            return out
        grays = {k.counter: k.gray for k in self._keyframes if k.gray is not None}
        for counter in np.unique(obs.kf[latest]):
            gray = grays.get(int(counter))
            if gray is None or gray.shape != kf.gray.shape:
                continue
            sel = obs.kf[latest] == counter
            r = rows[sel]
            p0 = obs.uv[latest[sel]].astype(np.float32).reshape(-1, 1, 2)
            lk = dict(winSize=(w, w), maxLevel=int(cfg.obs_lk_levels), flags=cv2.OPTFLOW_USE_INITIAL_FLOW,
                      criteria=(cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.001))
            q, st, _ = cv2.calcOpticalFlowPyrLK(gray, kf.gray, p0, out[r].astype(np.float32).reshape(-1, 1, 2), **lk)
            ok = st.ravel().astype(bool)
            if cfg.obs_lk_fb_px > 0:
                back, st2, _ = cv2.calcOpticalFlowPyrLK(kf.gray, gray, q, p0.copy(), **lk)
                ok &= st2.ravel().astype(bool) & (np.linalg.norm((back - p0).reshape(-1, 2), axis=1) < cfg.obs_lk_fb_px)
            q = q.reshape(-1, 2)
            ok &= np.linalg.norm(q - out[r], axis=1) <= 1.0
            out[r[ok]] = q[ok]
        return out

    def _calibrating(self) -> bool:
        """Whether the local BA still spans the whole young map for the focal length (focal_calibration_keyframes)."""
        cfg = self.config
        return (cfg.focal_sigma > 0 and cfg.focal_calibration_keyframes > 0
                and self._kf_counter - self._map_first_counter <= cfg.focal_calibration_keyframes)

    def _local_ba(self, K: np.ndarray) -> None:
        """Bundle-adjust the last ``ba_keyframes`` keyframes (the oldest ``ba_fixed_keyframes`` held,
        which fixes the gauge and the scale) and the points they observe; observations that stay
        far from their point afterwards are removed (and unlinked from their keyframe)."""
        cfg = self.config
        m, obs = self._map, self._obs
        calibrating = self._calibrating()
        if calibrating:
            window = [kf for kf in self._keyframes if kf.counter >= self._map_first_counter]
        else:
            window = self._keyframes[-cfg.ba_keyframes:]
        by_counter = {kf.counter: kf for kf in window}
        rows, present = m.rows(obs.pid)
        sel = np.flatnonzero(present & np.isin(obs.kf, list(by_counter)))
        if len(sel) == 0:
            return
        # Points observed at least twice in the window.
        uniq, inv, counts = np.unique(rows[sel], return_inverse=True, return_counts=True)
        ok = counts[inv] >= 2
        sel, inv = sel[ok], inv[ok]
        uniq, inv = np.unique(rows[sel], return_inverse=True)
        if len(uniq) < 10:
            return
        poses = {kf.counter: kf.T_world_cam for kf in window}
        fixed = {kf.counter for kf in window[: cfg.ba_fixed_keyframes]}
        focal_sigma = cfg.focal_calibration_sigma if calibrating else cfg.focal_sigma
        range_prior = None
        if calibrating and len(window) > 2 and window[0].counter == self._map_first_counter:
            # One keyframe held and the first baseline's length: the gauge and the map's unit, while the
            # second keyframe's pose (made at the given K) is free to follow the focal length.
            fixed = {window[0].counter}
            range_prior = (window[0].counter, window[1].counter, self._map_unit, 1e-3 * self._map_unit)
        weight = None
        if cfg.octave_weights:
            octave = np.zeros(len(sel))
            for c, kf in by_counter.items():
                o = obs.kf[sel] == c
                octave[o] = kf.octaves[obs.kp[sel][o]]
            weight = self._octave_information(octave)
        res = local_bundle_adjustment(poses, fixed, m.X[uniq], inv, obs.kf[sel], obs.uv[sel], K,
                                      iterations=cfg.ba_iterations, huber_px=cfg.ba_huber_px,
                                      rel_tol=cfg.ba_rel_tol, obs_weight=weight, focal_sigma=focal_sigma,
                                      range_prior=range_prior)
        if not res.cost_after < res.cost_before:
            return
        if focal_sigma > 0:
            old = self._focal_scale
            self._focal_scale = float(np.clip(old * res.focal_scale, 1.0 - cfg.focal_max_change,
                                              1.0 + cfg.focal_max_change))
            K = scale_focal(K, self._focal_scale / old)  # the checks below at the refined focal length
        for c, T in res.poses.items():
            by_counter[c].T_world_cam = T
        m.X[uniq] = res.X
        # Outlier observations (ORB-SLAM's chi-square test after local BA) and points behind a camera.
        bad = sel[res.error_px * (1.0 if weight is None else np.sqrt(weight)) > cfg.ba_huber_px]
        depth_bad = np.zeros(len(sel), dtype=bool)
        for c, kf in by_counter.items():
            o = obs.kf[sel] == c
            if o.any():
                _, z = project(m.X[rows[sel][o]], kf.T_world_cam, K)
                depth_bad[np.flatnonzero(o)[z <= 0]] = True
        bad = np.union1d(bad, sel[depth_bad])
        for o in bad:
            kf = by_counter.get(int(obs.kf[o]))
            if kf is not None and kf.point_ids[obs.kp[o]] == obs.pid[o]:
                kf.point_ids[obs.kp[o]] = -1
        keep = np.ones(len(obs), dtype=bool)
        keep[bad] = False
        obs.keep(keep)
        m.n_obs[:] = 0
        r2, p2 = m.rows(obs.pid)
        np.add.at(m.n_obs, r2[p2], 1)

    def _cull(self, counter: int) -> None:
        """ORB-SLAM's map-point culling: found in too few of the frames that should see it, or not
        confirmed by a third keyframe within two; points out of every window are forgotten."""
        cfg = self.config
        m = self._map
        ratio_bad = (m.n_visible >= cfg.cull_min_visible) & (m.n_found < cfg.cull_found_ratio * m.n_visible)
        unconfirmed = (counter - m.first_kf >= 2) & (m.n_obs < cfg.cull_min_observations)
        stale = m.last_kf < counter - max(cfg.local_keyframes, cfg.relocalise_keyframes)
        if self._calibrating():
            # The young map's BA spans all its keyframes: points out of view still tie the oldest (held)
            # keyframes to the newest; without them the newest form a block with a free scale (the
            # 300-frame synthetic drive's path -6.7 % instead of -3.8 %, KITTI 01 ATE 0.173 vs 0.156 m).
            stale[:] = False
        self._counts["culled_points"] += m.cull(~(ratio_bad | unconfirmed | stale))
        _, present = m.rows(self._obs.pid)
        oldest = self._keyframes[0].counter if self._keyframes else counter
        self._obs.keep(present & (self._obs.kf >= oldest))

    # --- outputs -----------------------------------------------------------------------------
    def _accept(self, index: int, T: np.ndarray) -> None:
        """Update the motion model with a posed frame."""
        if self._last_T is not None and self._last_index is not None and index > self._last_index:
            gap = index - self._last_index
            v = pose_to_vector(relative_pose(self._last_T, T)) / gap
            if self._keyframes and self._init_ref is None:
                self._velocity = v
                self._speed = float(np.linalg.norm(v[:3]))
        self._last_T, self._last_index = T.copy(), index
        self._n_lost = 0

    def _measurement(self, kf: MapKeyframe, index: int, T: np.ndarray, trk: _Tracked,
                     K: np.ndarray) -> RelativePoseMeasurement:
        """``T_kf_j`` with the two-view sigmas (:func:`~baselines.two_view.measurement_sigmas`; the translation
        at its floor: a pose from the map has no one pair's parallax)."""
        cfg = self.config
        T_kf_j = relative_pose(kf.T_world_cam, T)
        sigmas = measurement_sigmas(cfg, trk.n_inliers, trk.reprojection_px, float(np.linalg.norm(T_kf_j[:3, 3])),
                                    K[0, 0])
        return RelativePoseMeasurement(kf.index, index, T_kf_j, sigmas, scale_known=self.gt_scale)

    def _lost(self, frame: Frame, pts, reason: str, detail: str, diag: dict, t0: float, desc=None,
              keep_reference: bool = False) -> StepResult:
        """A frame that was not posed: previous pose held, the reason recorded; after
        ``max_lost_frames`` consecutive losses the map is dropped and initialisation restarts here."""
        cfg = self.config
        T = self._held_T.copy() if self._held_T is not None else np.eye(4)
        self._n_lost += 1
        diag.update(reason=reason, reason_detail=detail, scale_source="held")
        if (not keep_reference and self._init_ref is None and self._keyframes and self._n_lost > cfg.max_lost_frames
                and pts is not None and len(pts) >= cfg.min_features):
            self._map.clear()
            self._restart_reference(frame, pts, desc, T)
            self._counts["reinitialised"] += 1
            diag["reinitialising"] = True
        return self._finish(frame, T, [], True, diag, t0, False, None)

    def _finish(self, frame: Frame, T: np.ndarray, measurements, lost: bool, diag: dict, t0: float,
                keyframe: bool, observations: TrackObservations | None) -> StepResult:
        if self.gt_scale:
            diag["scale_source"] = "ground_truth"
        diag["time_s"] = time.perf_counter() - t0
        self._held_T = T.copy()
        return StepResult(frame.index, frame.timestamp, T, measurements, lost, diag, keyframe=keyframe,
                          observations=observations)
