"""Classical monocular visual odometry with OpenCV: the ``orb`` and ``klt`` front ends.

Both share one keyframe pipeline (:class:`MonoVOFrontEnd`); they differ only in how they find
correspondences between the last keyframe and the current frame:

* ``orb`` (:class:`OrbFrontEnd`): ORB keypoints bucketed over a grid, brute-force Hamming matching
  against the keyframe's descriptors with Lowe's ratio test (k = 2);
* ``klt`` (:class:`KltFrontEnd`): Shi-Tomasi corners detected per grid cell and tracked frame to
  frame with pyramidal Lucas-Kanade and a forward-backward check; corners are re-detected in the
  empty cells when the tracks thin out, and at every keyframe.

Per frame j with last keyframe k (geometry in :mod:`baselines.two_view`):

1. correspondences k ↔ j; too few, or a median flow to the previous good frame below
   ``static_flow_px`` (a repeated or frozen frame) is a tracking loss;
2. 5-point essential matrix (``cv2.findEssentialMat``, threshold ≈ 1 px) and the cheirality-checked
   decomposition → ``T_k_j`` with a unit translation. The default RANSAC variant is OpenCV's USAC
   with local optimisation (``ransac_method: usac_default``; ``usac_accurate`` gave the same ATE on
   KITTI 00 / 01 / 03 for orb, klt and hybrid, slower): on KITTI 00 it measured 0.12°/frame rotation
   error and 0.6 m ATE against 0.23°/frame and 4.7 m with plain ``ransac``;
3. the inliers are triangulated with that unit baseline; the translation is scaled by the robust
   median ratio of the depths (in camera k) of the points that keyframe k already knows from its own
   pair (k−1, k) — a scale consistent along the trajectory, never ground truth;
4. the scaled pose must carry k's known points (pixel + depth) onto their matches in j; with little
   parallax a wrong rotation plus a compensating translation can satisfy the epipolar constraint
   but not this test, and such an E counts as degenerate (a tracking loss);
5. j becomes a keyframe when the median flow reaches ``keyframe_flow_px`` or the correspondences
   fall below ``keyframe_min_matches``; it then keeps its triangulated points (depths in camera j)
   for the next scale step. Other frames are posed relative to keyframe k and add no structure,
   as in ORB-SLAM's tracking of the reference keyframe, so a slow or stopped camera does not
   accumulate drift from short, noisy baselines.

Every frame reports ``RelativePoseMeasurement(k, j)``; a keyframe also reports the skip measurement
``(k−1, j)`` against the keyframe before the last when it matches it (the pose-graph back end uses
both). A frame whose motion cannot be measured (no features, too few matches or inliers, static,
degenerate E) keeps the previous pose (no motion is invented) and is flagged ``tracking_lost`` with the reason
in ``diagnostics["reason"]``; after ``max_lost_frames`` consecutive losses the current frame becomes
a new keyframe (re-anchoring).

Scale gauge: the trajectory's unit is fixed by the first keyframe pair (translation ∝ median flow,
``flow / keyframe_flow_px``, until structure exists). When a step has too few common points for the
ratio, the last keyframe's speed (units per frame) times the frame gap is used and
``diagnostics["scale_source"]`` says ``"constant_speed"``. ``gt_scale=True`` (diagnosis only) takes
the translation norm from the frames' ground truth instead; the front end's name becomes
``orb[gt-scale]`` / ``klt[gt-scale]`` and every step says ``scale_source="ground_truth"``.
"""

from __future__ import annotations

import time
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any, ClassVar

import cv2
import numpy as np

from vo_core.errors import InputError
from vo_core.presets import at_least, in_range, load_preset_config, non_negative, one_of, positive, require
from vo_core.frame import Frame
from vo_core.frontend import FrontEnd, RelativePoseMeasurement, StepResult, TrackObservations
from vo_core.pose import invert, make_pose, relative_pose

from .hamming import knn2_hamming
from .two_view import (CHEIRALITY_TESTS, TwoViewConfig, back_project, depth_scale_ratio, derotated_parallax,
                       estimate_relative_pose, measurement_sigmas, median_flow_px, transfer_px, triangulate)

__all__ = [
    "MonoVOConfig", "OrbDetectionConfig", "OrbConfig", "KltConfig", "load_config", "MonoVOFrontEnd", "OrbFrontEnd",
    "KltFrontEnd", "Features", "make_orb", "detect_orb_bucketed", "orb_level_to_image", "detect_corners_bucketed", "track_klt",
]


# ------------------------------------------------------------------------------------------------
# Configuration (mirrored by configs/run/orb.yaml and configs/run/klt.yaml)
# ------------------------------------------------------------------------------------------------

@dataclass
class MonoVOConfig(TwoViewConfig):
    """Parameters of the shared keyframe/geometry pipeline (pixels refer to the input images); the
    essential matrix, triangulation and sigma floors are :class:`~baselines.two_view.TwoViewConfig`'s."""

    min_inliers: int = 40
    # Tracking loss.
    min_features: int = 100
    min_matches: int = 60
    static_flow_px: float = 0.5
    max_lost_frames: int = 5
    # Keyframes.
    keyframe_flow_px: float = 8.0
    keyframe_min_matches: int = 300
    #: ... the count rule capped at this fraction of the keyframe's own features: a fixed count makes every
    #: frame of a small or plain image a keyframe (klt on the 416×128 synthetic drive at 25 fps tracks
    #: ~350 corners, under 400 from the start, so its scale chain ran on one-frame baselines).
    keyframe_min_match_fraction: float = 0.5
    # Relative scale.
    min_scale_points: int = 15
    #: A measured pose must move the keyframe's known points (pixel + depth) onto their matches in
    #: the frame within a median error of ``max_structure_error_px + structure_error_flow_fraction ×
    #: median flow`` (depth errors grow with the displacement), else E is rejected as degenerate.
    max_structure_error_px: float = 3.0
    structure_error_flow_fraction: float = 0.2
    # Measurements for the back end.
    skip_measurements: bool = True
    #: USAC's LO-RANSAC instead of usac_accurate's GC-RANSAC: the same ATE on KITTI 00 / 01 / 03 for
    #: orb (0.576 / 0.319 / 3.011 m), klt (0.441 / 0.191 / 0.786 m, 11-px windows) and hybrid
    #: (0.320 / 0.106 / 0.789 m with the linear test below); the essential matrix 0.94 → 0.55 ms.
    ransac_method: str = "usac_default"
    #: How E's decomposition is chosen (``cheirality`` of :func:`~baselines.two_view.estimate_relative_pose`):
    #: ``linear`` (vectorised) gave klt bit-identical poses on KITTI 00 and the same ATE on 00 / 01 / 03,
    #: hybrid the same ATE, orb 0.576 / 0.319 / 3.013 m (was 3.011 on 03); klt's CPU time 41.9 → 36.7 ms a frame.
    cheirality: str = "linear"
    #: When the essential matrix fails (degenerate: a car creeping at a light, little parallax), pose the
    #: frame by PnP-RANSAC on the keyframe's triangulated points (the depths its own pair gave them),
    #: counted as a fallback; off: the frame is lost and holds the previous pose.
    structure_pnp: bool = True
    pnp_threshold_px: float = 2.0
    pnp_min_inliers: int = 40
    pnp_iterations: int = 200

    def __post_init__(self):
        super().__post_init__()
        positive(self, "min_inliers", "min_features", "min_matches", "keyframe_flow_px", "min_scale_points",
                 "keyframe_min_match_fraction", "pnp_threshold_px", "pnp_min_inliers", "pnp_iterations",
                 "max_structure_error_px")
        one_of(self, "cheirality", choices=CHEIRALITY_TESTS)
        require(5 <= self.min_inliers <= self.min_matches,
                f"need 5 <= min_inliers <= min_matches, got {self.min_inliers} and {self.min_matches}",
                "the 5-point solver needs at least 5 inliers; raise min_matches")


@dataclass
class OrbDetectionConfig:
    """Bucketed ORB keypoints (:func:`detect_orb_bucketed`), as ``orb`` and ``orb-map`` detect them."""

    n_features: int = 2000
    #: ORB detects ``n_features × oversample`` keypoints; bucketing keeps the strongest per cell.
    oversample: float = 3.0
    grid_cols: int = 8
    grid_rows: int = 4
    fast_threshold: int = 10
    scale_factor: float = 1.2
    n_levels: int = 8
    #: Descriptor patch (px) and the border ORB leaves free; shrink both on small images, where
    #: 31 px would leave only the band around the horizon.
    patch_size: int = 31
    #: Images shorter than this are upsampled by an integer factor before detection (as SIFT
    #: doubles its input): on 416×128 frames ORB's 31-px patch and border otherwise leave only a
    #: band around the horizon, and level-0 keypoints sit on the integer grid.
    min_detection_height_px: int = 256
    #: Keypoints of the coarser pyramid levels placed by pixel centres (:func:`orb_level_to_image`:
    #: consistent with a centre-aligned resize to 0.01 px, where OpenCV's ``level pixel × scale`` is
    #: 0.1-0.3 px off). Measured worse, so off: ATE KITTI 00 / 01 / 03 / synth25 / dash25, orb 0.576 /
    #: 0.319 / 3.013 / 0.542 / 0.646 m → 0.695 / 0.377 / 3.160 / 0.604 / 0.927; orb-map 0.223 / 0.156 /
    #: 0.473 / 0.171 / 0.066 → 0.215 / 0.164 / 0.899 / 0.195 / 0.116.
    pixel_centres: bool = False

    def __post_init__(self):
        positive(self, "n_features", "oversample", "grid_cols", "grid_rows")
        # Cooperative: a config built on several bases (OrbConfig, OrbMapConfig, HybridConfig) runs
        # every base's checks through one super() chain.
        getattr(super(), "__post_init__", lambda: None)()


@dataclass
class OrbConfig(MonoVOConfig, OrbDetectionConfig):
    """ORB detection and matching on top of :class:`MonoVOConfig`."""

    ratio_test: float = 0.8
    max_hamming: int = 80
    #: Off for ORB: its keyframes' triangulated points are noisier than KLT's, and on the 416×128 synthetic
    #: drive at 25 fps the four frames PnP posed took the ATE from 0.54 to 1.20 m (it helped the 10 fps
    #: held-out drive, 1.37 -> 0.73 m, and left KITTI as it was).
    structure_pnp: bool = False

    def __post_init__(self):
        super().__post_init__()
        at_least(self, self.min_features, "n_features")
        in_range(self, 0.0, 1.0, "ratio_test", bounds="(]")
        at_least(self, 1.0, "oversample")


@dataclass
class KltConfig(MonoVOConfig):
    """Corner detection and Lucas-Kanade tracking on top of :class:`MonoVOConfig`."""

    max_corners: int = 1500
    #: Re-detect in the empty cells when fewer tracks than this are alive.
    redetect_below: int = 1000
    grid_cols: int = 8
    grid_rows: int = 4
    corner_quality: float = 0.01
    min_corner_distance_px: float = 10.0
    #: 11 px: on the real clips (KITTI 00 / 01 / the 03 video, benchmarks/bench_real_clips.py) ATE
    #: 0.441 / 0.191 / 0.786 m against 0.493 / 0.252 / 0.985 m with 15 px (9 px: 0.426 / 0.148 / 0.974,
    #: 13 px on KITTI 00: 0.425, 16 px: 0.463 / 0.276 / 1.452; 21 px: 0.491 / 0.311 / 1.314), and
    #: Lucas-Kanade's CPU time 41 → 18 ms a frame (1200 corners, 1 thread). The cost does not follow the
    #: area (12 px 23 ms, 13 px 29, 15 px 41, 16 px 22: OpenCV's vector loop). On the small synthetic
    #: frames (416×128) 21 px is better (synth25 1.15 vs 1.48 m with 15 px): pass 21 for such small frames.
    #: Seeding Lucas-Kanade with each track's last displacement (OPTFLOW_USE_INITIAL_FLOW, for the ~1 px
    #: lag on 60-100 px highway flows) measured worse: KITTI 01 / 00 0.210 / 0.496 m, 0.260 / 0.553 with
    #: the backward pass seeded too, against 0.191 / 0.441. Re-measuring each keyframe observation for
    #: the back end from the track's first image (Lucas-Kanade started at the chained position) moved a
    #: third of them by a median 0.03-0.19 px on KITTI 01 and left klt+gtsam-ba there at 0.27 m: the lag
    #: is not drift accumulated along the chain, so that was not kept.
    lk_window_px: int = 11
    lk_levels: int = 3
    lk_iterations: int = 30
    fb_threshold_px: float = 1.0
    #: Where the backward (checking) track starts: ``end`` (where the forward track ended: no motion
    #: assumed, an independent check) or ``reference`` (the track's start, which a consistent track
    #: returns to) ...
    backward_seed: str = "end"
    BACKWARD_SEEDS: ClassVar[tuple[str, ...]] = ("end", "reference")
    #: ... and on how many pyramid levels it runs first (-1 or >= lk_levels: one pass on lk_levels); the
    #: tracks it does not bring back are checked again on lk_levels (:func:`tracks_return`).
    lk_back_levels: int = -1
    keyframe_min_matches: int = 400
    #: Re-detect corners in a second thread while the frame's geometry (E, triangulation, scale) runs, as
    #: soon as its tracks are known; the result is used when the frame is committed with new corners (a
    #: keyframe, or tracks below ``redetect_below``) and dropped otherwise. The same corners, so the same
    #: poses (tested). It hides the detection (~4 ms a frame at 1241×376) behind the geometry, so it gains
    #: where there is geometry to hide behind: KITTI 00, klt with a back end's skip measurements 61.1 -> 66.8 fps
    #: (bench_frontends), 51.0 -> 63.5 (best of 8 alternating passes); without them, as vo-run drives it with no
    #: back end, 55.7 -> 56.9, 57.7 -> 57.6, 53.0 -> 48.7, 57.9 -> 57.5 (bench_frontends) and 51.6 -> 55.7: noise.
    overlap_corners: bool = True

    def __post_init__(self):
        super().__post_init__()
        require(self.min_features <= self.max_corners and self.redetect_below <= self.max_corners,
                f"klt: need min_features and redetect_below <= max_corners, got "
                f"{self.min_features}, {self.redetect_below} and {self.max_corners}")
        at_least(self, 5, "lk_window_px")
        non_negative(self, "lk_levels")
        positive(self, "fb_threshold_px")
        at_least(self, -1, "lk_back_levels")
        one_of(self, "backward_seed", choices=type(self).BACKWARD_SEEDS)


def load_config(cls: type, config: Any = None, *, preset_for: str | None = None, **overrides):
    """A front-end config of dataclass type ``cls`` (see :func:`vo_core.presets.load_preset_config`).

    ``preset_for``: the front-end name a preset's ``frontend:`` key must match when it has one.
    """
    return load_preset_config(cls, config, kind_key="frontend", kind=preset_for, flag="--config", **overrides)


# ------------------------------------------------------------------------------------------------
# Features of one frame and the correspondence machinery of each front end
# ------------------------------------------------------------------------------------------------

@dataclass
class Features:
    """Features of one frame.

    Attributes:
        ids: (N,) int64 identifiers, unique within the frame (ORB: keypoint index in this frame;
            KLT: track id, shared by every frame the track lives in).
        pts: N×2 float32 pixel coordinates.
        descriptors: N×32 uint8 ORB descriptors (ORB only).
        gray: H×W uint8 image (KLT keeps it as the next frame's tracking reference).
    """

    ids: np.ndarray
    pts: np.ndarray
    descriptors: np.ndarray | None = None
    gray: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.ids)


@dataclass
class _Keyframe:
    index: int
    T_world_cam: np.ndarray
    features: Features
    #: Ids (of ``features``) with known depth in this keyframe's camera, trajectory units (M,),
    #: their pixels (M×2) and depths (M,).
    struct_ids: np.ndarray
    struct_pts: np.ndarray
    struct_depth: np.ndarray
    #: Translation norm per frame index of the step that created this keyframe (None: unknown).
    speed: float | None
    T_world_gt: np.ndarray | None = None


@dataclass
class _PairEstimate:
    """Measurement of frame j against one keyframe k (``T_k_j``, scaled)."""

    ok: bool
    reason: str = ""
    T_k_j: np.ndarray | None = None
    sigmas: np.ndarray | None = None
    n_matches: int = 0
    n_inliers: int = 0
    flow_px: float = 0.0
    static_flow_px: float | None = None
    reprojection_px: float = float("nan")
    scale: float = float("nan")
    scale_source: str = ""
    n_scale_points: int = 0
    #: Correspondences (keyframe ids, current points) kept for the next static check.
    kf_ids: np.ndarray | None = None
    cur_pts: np.ndarray | None = None
    #: Median transfer error (px) of the keyframe's known points under ``T_k_j``, and their count.
    structure_error_px: float | None = None
    n_structure_points: int = 0
    #: Triangulated points (ids, pixels, depths in camera j), the structure of j should it become
    #: a keyframe.
    cur_ids: np.ndarray | None = None
    cur_pts_struct: np.ndarray | None = None
    cur_depth: np.ndarray | None = None
    #: Median parallax (px) of the E inliers once the rotation is removed (NaN before E).
    parallax_px: float = float("nan")
    #: What gave ``T_k_j``: ``essential`` (E + triangulation), or a :meth:`MonoVOFrontEnd._recover` way.
    pose_source: str = "essential"
    #: Why the essential matrix was not used, when a recovery posed the frame.
    recovered_from: str = ""
    #: Scale candidates a front end weighed (diagnostics, e.g. ``scale_chain``).
    scale_parts: dict = field(default_factory=dict)


def make_orb(cfg: OrbDetectionConfig) -> cv2.ORB:
    """OpenCV's ORB detector for :func:`detect_orb_bucketed` with ``cfg``'s pyramid and oversampling."""
    return cv2.ORB_create(nfeatures=int(cfg.n_features * cfg.oversample), scaleFactor=cfg.scale_factor,
                          nlevels=cfg.n_levels, fastThreshold=cfg.fast_threshold,
                          edgeThreshold=cfg.patch_size, patchSize=cfg.patch_size)


def detect_orb_bucketed(gray: np.ndarray, orb: cv2.ORB, n_features: int, grid_cols: int,
                        grid_rows: int, pixel_centres: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """ORB keypoints spread over a ``grid_cols × grid_rows`` grid, and their descriptors.

    ``orb`` should detect more than ``n_features`` candidates; each cell keeps its strongest
    ``n_features / cells`` (so texture-rich cells cannot take all features), and the quota left
    by poor cells is filled with the strongest remaining keypoints anywhere.

    ``pixel_centres``: positions of keypoints found on coarser pyramid levels as
    :func:`orb_level_to_image` maps them (False: as OpenCV reports them).

    Returns:
        ``(pts N×2 float32, descriptors N×32 uint8, octaves (N,) int64)``, N ≤ n_features (0 on a
        blank image); ``octaves`` is the pyramid level each keypoint was detected on.
    """
    empty = (np.zeros((0, 2), np.float32), np.zeros((0, 32), np.uint8), np.zeros(0, np.int64))
    kps = orb.detect(gray, None)
    if not kps:
        return empty
    h, w = gray.shape[:2]
    xy = cv2.KeyPoint_convert(kps).reshape(-1, 2)  # C++ loop: a Python one over ~6000 cost 1.2 ms a frame
    response = np.array([k.response for k in kps])
    cell = (np.minimum((xy[:, 1] * grid_rows / h).astype(int), grid_rows - 1) * grid_cols
            + np.minimum((xy[:, 0] * grid_cols / w).astype(int), grid_cols - 1))
    quota = int(np.ceil(n_features / (grid_cols * grid_rows)))
    order = np.lexsort((-response, cell))  # by cell, strongest first within a cell
    rank = np.empty(len(kps), dtype=int)
    sorted_cell = cell[order]
    starts = np.searchsorted(sorted_cell, sorted_cell, side="left")
    rank[order] = np.arange(len(order)) - starts
    chosen = rank < quota
    if chosen.sum() < n_features:
        rest = np.flatnonzero(~chosen)
        rest = rest[np.argsort(-response[rest])][: n_features - int(chosen.sum())]
        chosen[rest] = True
    keep = np.flatnonzero(chosen)
    keep = keep[np.argsort(-response[keep])][:n_features]
    kps_kept, desc = orb.compute(gray, [kps[i] for i in keep])
    if desc is None or not kps_kept:
        return empty
    pts = cv2.KeyPoint_convert(kps_kept).reshape(-1, 2)
    octaves = np.array([k.octave for k in kps_kept], dtype=np.int64)
    if pixel_centres:
        pts = orb_level_to_image(pts, octaves, (h, w), orb.getScaleFactor())
    return pts.astype(np.float32), desc, octaves


def orb_level_to_image(pts: np.ndarray, octaves: np.ndarray, image_hw: tuple[int, int],
                       scale_factor: float) -> np.ndarray:
    """Keypoints of OpenCV's ORB (N×2, image pixels as it reports them) mapped by pixel centres.

    OpenCV detects on level images of ``round(W / s) × round(H / s)`` (``s = scale_factor^octave``),
    resized pixel-centre to pixel-centre, but reports a level pixel ``p`` at ``p × s``. The image
    position of that pixel is ``(p + 0.5) × W / W_L − 0.5``. Checked on a KITTI 00 frame: level-L
    keypoints mapped so land on the level-0 keypoints of the frame resized by ``s`` (centre-aligned)
    with a mean residual of ≤ 0.03 px, OpenCV's positions with 0.08-0.27 px, towards the image origin.
    """
    h, w = image_hw
    s = np.asarray(scale_factor, np.float64) ** np.asarray(octaves, np.float64)
    level_w, level_h = np.round(w / s), np.round(h / s)
    p = np.asarray(pts, np.float64) / s[:, None]
    return np.c_[(p[:, 0] + 0.5) * w / level_w - 0.5, (p[:, 1] + 0.5) * h / level_h - 0.5]


def detect_corners_bucketed(gray: np.ndarray, existing: np.ndarray, max_corners: int, grid_cols: int,
                            grid_rows: int, quality: float, min_distance: float) -> np.ndarray:
    """Shi-Tomasi corners in the cells that hold fewer than their share of ``existing`` points.

    Args:
        existing: M×2 points already tracked; new corners keep ``min_distance`` from them.

    Returns:
        K×2 float32 new corners (K ≤ max_corners − M).
    """
    h, w = gray.shape[:2]
    per_cell = int(np.ceil(max_corners / (grid_cols * grid_rows)))
    mask = np.full((h, w), 255, np.uint8)
    # Rounded in one numpy call (half to even, as round()): per-point round() was ~2 ms a frame.
    radius = int(min_distance)
    for x, y in np.rint(np.asarray(existing, np.float64).reshape(-1, 2)).astype(np.int64).tolist():
        cv2.circle(mask, (x, y), radius, 0, -1)
    counts = np.zeros((grid_rows, grid_cols), dtype=int)
    if len(existing):
        ex = np.asarray(existing).reshape(-1, 2)
        r = np.clip((ex[:, 1] * grid_rows / h).astype(int), 0, grid_rows - 1)
        c = np.clip((ex[:, 0] * grid_cols / w).astype(int), 0, grid_cols - 1)
        np.add.at(counts, (r, c), 1)
    new = []
    for r in range(grid_rows):
        y0, y1 = r * h // grid_rows, (r + 1) * h // grid_rows
        for c in range(grid_cols):
            want = per_cell - counts[r, c]
            if want <= 0:
                continue
            x0, x1 = c * w // grid_cols, (c + 1) * w // grid_cols
            pts = cv2.goodFeaturesToTrack(gray[y0:y1, x0:x1], maxCorners=int(want), qualityLevel=quality,
                                          minDistance=min_distance, mask=mask[y0:y1, x0:x1])
            if pts is not None:
                new.append(pts.reshape(-1, 2) + np.array([x0, y0], np.float32))
    return np.concatenate(new).astype(np.float32) if new else np.zeros((0, 2), np.float32)


def track_klt(gray_ref: np.ndarray, gray_cur: np.ndarray, pts_ref: np.ndarray, *, window_px: int,
              levels: int, iterations: int, fb_threshold_px: float, back_seed: str = "end",
              back_levels: int = -1) -> tuple[np.ndarray, np.ndarray]:
    """Pyramidal Lucas-Kanade from ``gray_ref`` to ``gray_cur`` with a forward-backward check
    (:func:`tracks_return`; ``back_seed``: where the backward track starts, ``end`` (no motion) or
    ``reference`` (the track's start), ``back_levels`` its shorter first pass).

    Returns:
        ``(pts_cur N×2 float32, ok (N,) bool)``: ok when both directions converged, the backward
        track returns within ``fb_threshold_px`` of the start and the point stays in the image.
    """
    n = len(pts_ref)
    if n == 0:
        return np.zeros((0, 2), np.float32), np.zeros(0, dtype=bool)
    p0 = np.ascontiguousarray(pts_ref, dtype=np.float32).reshape(-1, 1, 2)
    lk = dict(winSize=(window_px, window_px), maxLevel=levels,
              criteria=(cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, iterations, 0.01))
    p1, st1, _ = cv2.calcOpticalFlowPyrLK(gray_ref, gray_cur, p0, None, **lk)
    p1 = p1.reshape(-1, 2)
    seed = p0.reshape(-1, 2) if back_seed == "reference" else p1
    back = tracks_return(gray_cur, gray_ref, p1, seed, p0.reshape(-1, 2), lk, back_levels, fb_threshold_px)
    h, w = gray_cur.shape[:2]
    inside = (p1[:, 0] >= 0) & (p1[:, 0] <= w - 1) & (p1[:, 1] >= 0) & (p1[:, 1] <= h - 1)
    ok = st1.ravel().astype(bool) & back & inside
    return p1.astype(np.float32), ok


def tracks_return(gray_cur: np.ndarray, gray_ref: np.ndarray, pts_cur: np.ndarray, seed: np.ndarray,
                  pts_ref: np.ndarray, lk: dict, back_levels: int, fb_threshold_px: float) -> np.ndarray:
    """(N,) whether each track ``pts_ref`` → ``pts_cur`` (N×2), tracked back by Lucas-Kanade (``lk``, the
    forward pass's parameters) from ``seed``, converges within ``fb_threshold_px`` of ``pts_ref``.

    With ``0 <= back_levels < lk["maxLevel"]`` the backward pass runs on that shorter pyramid first and only
    the tracks it does not bring back are checked again on the whole one: LK costs about the same on every
    level (each point's window), and a track seeded near its answer (at its start) needs no coarse level,
    so the check costs little more than one level where most tracks are consistent."""
    levels = lk["maxLevel"]
    flags = lk.get("flags", 0) | cv2.OPTFLOW_USE_INITIAL_FLOW

    def back(rows: np.ndarray, max_level: int) -> np.ndarray:
        start = np.ascontiguousarray(pts_cur[rows], np.float32).reshape(-1, 1, 2)
        guess = np.ascontiguousarray(seed[rows], np.float32).reshape(-1, 1, 2)
        pb, st, _ = cv2.calcOpticalFlowPyrLK(gray_cur, gray_ref, start, guess,
                                             **dict(lk, maxLevel=max_level, flags=flags))
        return st.ravel().astype(bool) & (np.linalg.norm(pb.reshape(-1, 2) - pts_ref[rows], axis=1) < fb_threshold_px)

    every = np.arange(len(pts_cur))
    if not 0 <= back_levels < levels:
        return back(every, levels)
    ok = back(every, back_levels)
    again = np.flatnonzero(~ok)
    if len(again):
        ok[again] = back(again, levels)
    return ok


def keyframe_observations(feats: Features, K: np.ndarray, struct_ids: np.ndarray,
                          struct_depth: np.ndarray) -> TrackObservations:
    """A keyframe's tracks for the back end: every feature it keeps (N×2 pixels, their track ids) and,
    where the keyframe triangulated the point from its own step, its depth (trajectory units, NaN elsewhere)."""
    depths = np.full(len(feats), np.nan)
    if len(struct_ids):
        _, a, b = np.intersect1d(feats.ids, struct_ids, assume_unique=True, return_indices=True)
        depths[a] = np.asarray(struct_depth, np.float64)[b]
    return TrackObservations(feats.ids.copy(), feats.pts.astype(np.float64), K, depths)


# ------------------------------------------------------------------------------------------------
# The shared keyframe pipeline
# ------------------------------------------------------------------------------------------------

class MonoVOFrontEnd(FrontEnd):
    """Keyframe-based monocular VO; subclasses supply ``_features``, ``_correspond``, ``_commit``.

    Args:
        config: None (defaults of ``config_class``), a config instance, a mapping or a YAML path.
        gt_scale: DIAGNOSIS ONLY — take each translation's norm from the frames' ground truth
            (``Frame.T_world_cam`` must be set); labelled in ``name`` and in every step.
        **overrides: any field of ``config_class`` (e.g. ``n_features=3000``).
    """

    config_class: type[MonoVOConfig] = MonoVOConfig
    base_name = "monovo"
    #: What ``len(features)`` counts, for messages.
    feature_noun = "features"
    #: True when ``Features.ids`` name one scene point for the whole run (KLT tracks): only then are
    #: a keyframe's features reported as ``StepResult.observations`` for a bundle-adjustment back end
    #: (ORB's ids are per-frame keypoint indices, equal ids in two keyframes are not one point).
    persistent_track_ids = False
    #: vo-run's --gt-scale (diagnosis only)
    cli_options = frozenset({"gt_scale"})

    def __init__(self, config: Any = None, gt_scale: bool = False, **overrides):
        self.config = load_config(self.config_class, config, preset_for=self.base_name, **overrides)
        self.gt_scale = bool(gt_scale)
        self.name = f"{self.base_name}[gt-scale]" if self.gt_scale else self.base_name
        self.reset()

    # --- hooks -------------------------------------------------------------------------------
    def _features(self, frame: Frame) -> Features:
        """Features of ``frame`` (ORB: detected; KLT: tracked from the last good frame)."""
        raise NotImplementedError

    def _correspond(self, kf: _Keyframe, feats: Features):
        """``(kf_ids, kf_pts, cur_ids, cur_pts)`` of the correspondences keyframe ↔ frame."""
        raise NotImplementedError

    def _commit(self, frame: Frame, feats: Features, keyframe: bool) -> Features:
        """Called for every frame that was measured (or re-anchors); returns the features to keep."""
        return feats

    def run(self, frames, progress=None):
        result = super().run(frames, progress)
        result.notes.update(fallbacks=dict(self._fallbacks), fallback_frames=int(sum(self._fallbacks.values())))
        return result

    def _recover(self, kf: _Keyframe, feats: Features, frame: Frame, est: _PairEstimate) -> _PairEstimate:
        """A second way to pose ``frame`` when the essential matrix failed (``est.ok`` False): PnP on the
        keyframe's structure (``structure_pnp``), else the frame is lost. A static frame (repeated or
        frozen image) stays lost: there is no motion to measure, and holding the pose is the answer."""
        cfg = self.config
        if not cfg.structure_pnp or (est.static_flow_px is not None and est.static_flow_px < cfg.static_flow_px):
            return est
        alt = self._structure_pnp(kf, feats, frame, est)
        if alt.ok:
            self._fallbacks["pnp"] += 1
            alt.recovered_from = est.reason
            return alt
        return est

    def _structure_pnp(self, kf: _Keyframe, feats: Features, frame: Frame, est: _PairEstimate,
                       other_depth=None) -> _PairEstimate:
        """PnP-RANSAC (EPnP, then Levenberg-Marquardt) of the keyframe's points of known depth onto their
        correspondences in ``frame``: triangulated depths where the keyframe has them, ``other_depth(kf_pts)``
        ((N,) depths of the N corresponding keyframe pixels, NaN unknown) elsewhere when given (hybrid:
        DepthNet's). The pose and its points carry the structure's scale."""
        cfg = self.config
        fail = _PairEstimate(False, reason=est.reason, n_matches=est.n_matches)
        kf_ids, kf_pts, cur_ids, cur_pts = self._correspond(kf, feats)
        if len(kf_ids) < cfg.pnp_min_inliers:
            return fail
        depth = np.full(len(kf_ids), np.nan) if other_depth is None else other_depth(kf_pts)
        _, a, b = np.intersect1d(kf_ids, kf.struct_ids, assume_unique=True, return_indices=True)
        depth[a] = kf.struct_depth[b]
        use = np.isfinite(depth) & (depth > 0)
        if use.sum() < cfg.pnp_min_inliers:
            return fail
        K = frame.camera.K
        X_k = back_project(kf_pts[use].astype(np.float64), depth[use], K)  # keyframe camera
        x_j = cur_pts[use].astype(np.float64)
        try:
            found, rvec, tvec, inl = cv2.solvePnPRansac(X_k, x_j, K, None, iterationsCount=cfg.pnp_iterations,
                                                        reprojectionError=cfg.pnp_threshold_px, confidence=0.999,
                                                        flags=cv2.SOLVEPNP_EPNP)
        except cv2.error:
            return fail
        if not found or inl is None or len(inl) < cfg.pnp_min_inliers:
            return fail
        inl = inl.ravel()
        rvec, tvec = cv2.solvePnPRefineLM(X_k[inl], x_j[inl], K, None, rvec, tvec)
        T_j_k = make_pose(cv2.Rodrigues(rvec)[0], tvec.ravel())
        T_k_j = invert(T_j_k)
        proj, _ = cv2.projectPoints(X_k[inl], rvec, tvec, K, None)
        reproj = float(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - x_j[inl]) ** 2, axis=1))))
        X_j = X_k[inl] @ T_j_k[:3, :3].T + T_j_k[:3, 3]
        front = X_j[:, 2] > 0
        step = float(np.linalg.norm(T_k_j[:3, 3]))
        return _PairEstimate(True, T_k_j=T_k_j, n_matches=est.n_matches, n_inliers=len(inl), flow_px=est.flow_px,
                             reprojection_px=reproj, scale=step, scale_source="pnp", n_scale_points=len(inl),
                             kf_ids=kf_ids, cur_pts=cur_pts, cur_ids=cur_ids[use][inl][front],
                             cur_pts_struct=x_j[inl][front], cur_depth=X_j[front, 2],
                             sigmas=measurement_sigmas(cfg, len(inl), reproj, step, frame.camera.fx, max(est.flow_px, 1.0)),
                             parallax_px=est.parallax_px, pose_source="pnp")

    def _enough_parallax(self, est: _PairEstimate) -> bool:
        """Whether E's translation is well posed (the classical front ends rely on the structure check)."""
        return True

    def _is_keyframe(self, est: _PairEstimate) -> bool:
        """Whether the measured frame becomes the next keyframe."""
        cfg = self.config
        min_matches = min(cfg.keyframe_min_matches, cfg.keyframe_min_match_fraction * len(self._kf.features))
        return est.flow_px >= cfg.keyframe_flow_px or est.n_matches < min_matches

    # --- state -------------------------------------------------------------------------------
    def reset(self) -> None:
        self._kf: _Keyframe | None = None
        self._kf_prev: _Keyframe | None = None
        #: (kf_ids, pts) of the last good frame's correspondences to ``_kf``, for the static test.
        self._last_good: tuple[np.ndarray, np.ndarray] | None = None
        self._poses: list[np.ndarray] = []
        self._n_lost = 0
        #: The newest keyframe's observations, handed out with its StepResult by :meth:`_finish`.
        self._pending_observations: TrackObservations | None = None
        #: frames posed by each fallback of :meth:`_recover`
        self._fallbacks: dict[str, int] = {"pnp": 0}

    # --- the step ----------------------------------------------------------------------------
    def step(self, frame: Frame) -> StepResult:
        t0 = time.perf_counter()
        cfg = self.config
        if self.gt_scale and frame.T_world_cam is None:
            raise InputError(f"{self.name} needs ground-truth poses in the frames (frame {frame.index} has none)",
                             "use a source with ground truth or drop --gt-scale")
        feats = self._features(frame)
        diag: dict = {"n_features": len(feats), "n_matches": 0, "n_inliers": 0, "parallax_px": None,
                      "keyframe": False, "scale_ratio": None, "scale_source": None, "n_scale_points": 0,
                      "reprojection_px": None, "reference_keyframe": None}

        if self._kf is None:  # the first usable frame anchors the world
            T = self._poses[-1] if self._poses else np.eye(4)
            if len(feats) < cfg.min_features:
                return self._lost(frame, feats, T, f"too few {self.feature_noun} to start ({len(feats)} < {cfg.min_features})",
                                  diag, t0, allow_reanchor=False)
            feats = self._commit(frame, feats, keyframe=True)
            self._set_keyframe(frame, feats, T, np.zeros(0, np.int64), np.zeros((0, 2)), np.zeros(0), None)
            diag.update(keyframe=True, n_features=len(feats), scale_source=self._scale_label("origin"))
            return self._finish(frame, T, [], False, diag, t0)

        if len(feats) < cfg.min_features:
            return self._lost(frame, feats, None, f"too few {self.feature_noun} ({len(feats)} < {cfg.min_features}): "
                              "black, blurred, textureless or abruptly changed frame", diag, t0)
        kf = self._kf
        est = self._measure(kf, feats, frame, check_static=True)
        diag.update(n_matches=est.n_matches, n_inliers=est.n_inliers, parallax_px=est.flow_px,
                    reference_keyframe=kf.index, structure_error_px=est.structure_error_px)
        if est.static_flow_px is not None:
            diag["static_flow_px"] = est.static_flow_px
        if not est.ok:
            est = self._recover(kf, feats, frame, est)
            if not est.ok:
                return self._lost(frame, feats, None, est.reason, diag, t0)
            diag.update(recovered_from=est.recovered_from)

        T = kf.T_world_cam @ est.T_k_j
        measurements = [RelativePoseMeasurement(kf.index, frame.index, est.T_k_j, est.sigmas,
                                                scale_known=self.gt_scale)]
        is_kf = self._is_keyframe(est)
        # Skip measurements link keyframes to the keyframe before the last (what a keyframe pose
        # graph needs); other frames are leaves hanging off their keyframe.
        # Not computed when no back end reads them (vo-run without one): the poses are the same and a
        # skip costs a second matching (orb, KITTI 00: 81 -> 61 ms CPU a frame without; klt 38 -> 35).
        if cfg.skip_measurements and self.extra_measurements and is_kf and self._kf_prev is not None:
            skip = self._measure(self._kf_prev, feats, frame, check_static=False)
            diag["skip_measurement"] = skip.ok
            if skip.ok:
                measurements.append(RelativePoseMeasurement(self._kf_prev.index, frame.index, skip.T_k_j,
                                                            skip.sigmas, scale_known=self.gt_scale))
        feats = self._commit(frame, feats, keyframe=is_kf)
        if is_kf:
            gap = max(frame.index - kf.index, 1)
            self._set_keyframe(frame, feats, T, est.cur_ids, est.cur_pts_struct, est.cur_depth, est.scale / gap)
        else:
            self._last_good = (est.kf_ids, est.cur_pts)
        self._n_lost = 0
        diag.update(keyframe=is_kf, n_features=len(feats), scale_ratio=est.scale, scale_source=est.scale_source,
                    n_scale_points=est.n_scale_points, reprojection_px=est.reprojection_px,
                    pose_source=est.pose_source, derotated_parallax_px=est.parallax_px, **est.scale_parts)
        return self._finish(frame, T, measurements, False, diag, t0)

    # --- pieces ------------------------------------------------------------------------------
    def _measure(self, kf: _Keyframe, feats: Features, frame: Frame, check_static: bool) -> _PairEstimate:
        cfg = self.config
        kf_ids, kf_pts, cur_ids, cur_pts = self._correspond(kf, feats)
        n = len(kf_ids)
        est = _PairEstimate(False, n_matches=n, kf_ids=kf_ids, cur_pts=cur_pts)
        if n < cfg.min_matches:
            est.reason = f"too few matches to keyframe {kf.index} ({n} < {cfg.min_matches})"
            return est
        est.flow_px = median_flow_px(kf_pts, cur_pts)
        if check_static and self._last_good is not None:
            prev_ids, prev_pts = self._last_good
            _, a, b = np.intersect1d(kf_ids, prev_ids, assume_unique=True, return_indices=True)
            if len(a) >= cfg.min_matches:
                est.static_flow_px = median_flow_px(prev_pts[b], cur_pts[a])
                if est.static_flow_px < cfg.static_flow_px:
                    est.reason = (f"static frame: median flow to the previous frame {est.static_flow_px:.2f} px "
                                  f"< {cfg.static_flow_px} px (repeated/frozen image or no motion)")
                    return est
        K = frame.camera.K
        two = estimate_relative_pose(kf_pts, cur_pts, K, threshold_px=cfg.ransac_threshold_px,
                                     confidence=cfg.ransac_confidence, max_iters=cfg.ransac_max_iters,
                                     min_inliers=cfg.min_inliers, method=cfg.ransac_method,
                                     cheirality=cfg.cheirality)
        est.n_inliers = two.n_inliers
        if not two.ok:
            est.reason = two.reason
            return est
        inl = two.inliers
        est.parallax_px = float(np.median(derotated_parallax(kf_pts[inl], cur_pts[inl], K, two.T_i_j)))
        if not self._enough_parallax(est):
            est.reason = f"small parallax to keyframe {kf.index} ({est.parallax_px:.2f} px without rotation)"
            return est
        tri = triangulate(kf_pts[inl], cur_pts[inl], K, two.T_i_j, max_reprojection_px=cfg.max_reprojection_px,
                          min_angle_deg=cfg.min_triangulation_angle_deg)
        tri_kf_ids, tri_cur_ids = kf_ids[inl][tri.valid], cur_ids[inl][tri.valid]
        scale, source, n_scale = self._scale(kf, frame, tri_kf_ids, tri.depth_i[tri.valid], est.flow_px)
        T_k_j = two.T_i_j.copy()
        T_k_j[:3, 3] *= scale
        est.scale, est.scale_source, est.n_scale_points = scale, source, n_scale
        # Verification against what the keyframe already knows: with little parallax a wrong
        # rotation plus a compensating translation can fit the epipolar constraint (the
        # rotation-translation ambiguity), but it cannot move points of known depth onto their
        # matches. This is the check ORB-SLAM's map-point tracking makes implicitly.
        _, a, b = np.intersect1d(kf_ids, kf.struct_ids, assume_unique=True, return_indices=True)
        if len(a) >= cfg.min_scale_points:
            pred = transfer_px(kf.struct_pts[b], kf.struct_depth[b], K, T_k_j)
            err = np.linalg.norm(pred - cur_pts[a], axis=1)
            est.structure_error_px = float(np.median(np.where(np.isfinite(err), err, np.inf)))
            est.n_structure_points = len(a)
            limit = cfg.max_structure_error_px + cfg.structure_error_flow_fraction * est.flow_px
            if est.structure_error_px > limit:
                est.reason = (f"degenerate essential matrix: keyframe {kf.index}'s known points land "
                              f"{est.structure_error_px:.1f} px (median of {len(a)}) from their matches, "
                              f"limit {limit:.1f} px")
                return est
        est.ok = True
        est.T_k_j = T_k_j
        est.reprojection_px = tri.rms_reprojection_px()
        est.cur_ids = tri_cur_ids
        est.cur_pts_struct = cur_pts[inl][tri.valid]
        est.cur_depth = tri.depth_j[tri.valid] * scale
        est.sigmas = measurement_sigmas(self.config, two.n_inliers, est.reprojection_px, scale, frame.camera.fx,
                                        est.flow_px)
        return est

    def _scale(self, kf: _Keyframe, frame: Frame, ids: np.ndarray, depth_unit: np.ndarray,
               flow_px: float) -> tuple[float, str, int]:
        """Norm of ``T_k_j``'s translation: ``(scale, scale_source, n_points)``."""
        cfg = self.config
        gap = max(frame.index - kf.index, 1)
        if self.gt_scale:
            s = float(np.linalg.norm(relative_pose(kf.T_world_gt, frame.T_world_cam)[:3, 3]))
            return s, "ground_truth", 0
        if len(kf.struct_ids):
            _, a, b = np.intersect1d(ids, kf.struct_ids, assume_unique=True, return_indices=True)
            s, n = depth_scale_ratio(kf.struct_depth[b], depth_unit[a], min_points=cfg.min_scale_points)
            if s is not None:
                return s, "triangulation", n
        else:
            n = 0
        if kf.speed is not None:
            return kf.speed * gap, "constant_speed", n
        # Gauge: no structure yet, the first pair fixes the unit (≈ 1 at the keyframe threshold).
        return max(flow_px / cfg.keyframe_flow_px, 1e-3), "gauge", n

    def _set_keyframe(self, frame: Frame, feats: Features, T: np.ndarray, struct_ids, struct_pts, struct_depth,
                      speed: float | None) -> None:
        self._kf_prev = self._kf
        self._kf = _Keyframe(frame.index, T.copy(), feats, np.asarray(struct_ids, np.int64),
                             np.asarray(struct_pts, np.float64).reshape(-1, 2), np.asarray(struct_depth, np.float64),
                             speed, frame.T_world_cam)
        self._last_good = (feats.ids, feats.pts)
        if self.persistent_track_ids:
            self._pending_observations = keyframe_observations(feats, frame.camera.K, self._kf.struct_ids,
                                                               self._kf.struct_depth)

    def _lost(self, frame: Frame, feats: Features, T: np.ndarray | None, reason: str, diag: dict,
              t0: float, allow_reanchor: bool = True) -> StepResult:
        cfg = self.config
        if T is None:
            # No motion is invented for a frame that was not measured: the pose is held. Constant
            # velocity turned one noise frame into 5 units of false path, and a frozen image is not a
            # moving camera; the next good frame is measured against the keyframe again.
            T = self._poses[-1].copy() if self._poses else np.eye(4)
        self._n_lost += 1
        diag.update(reason=reason, scale_source=self._scale_label("held"))
        if allow_reanchor and self._n_lost > cfg.max_lost_frames and len(feats) >= cfg.min_features:
            # The old keyframe is too far away to come back to: start again from here at the
            # held pose, keeping the last speed as the scale of the next step.
            speed = self._kf.speed if self._kf is not None else None
            feats = self._commit(frame, feats, keyframe=True)
            self._set_keyframe(frame, feats, T, np.zeros(0, np.int64), np.zeros((0, 2)), np.zeros(0), speed)
            self._kf_prev = None
            self._n_lost = 0
            diag.update(keyframe=True, reanchored=True)
        return self._finish(frame, T, [], True, diag, t0)

    def _scale_label(self, source: str) -> str:
        return "ground_truth" if self.gt_scale else source

    def _finish(self, frame: Frame, T: np.ndarray, measurements, lost: bool, diag: dict, t0: float) -> StepResult:
        self._poses = (self._poses + [T])[-2:]
        if self.gt_scale:
            diag["scale_source"] = "ground_truth"
        keyframe = bool(diag.get("keyframe"))
        observations, self._pending_observations = (self._pending_observations if keyframe else None), None
        diag["time_s"] = time.perf_counter() - t0
        return StepResult(frame.index, frame.timestamp, T, measurements, lost, diag, keyframe, observations)


# ------------------------------------------------------------------------------------------------
# ORB
# ------------------------------------------------------------------------------------------------

class OrbFrontEnd(MonoVOFrontEnd):
    """``orb``: bucketed ORB features, ratio-test matching to the keyframe, shared geometry.

    Options: every field of :class:`OrbConfig` (defaults mirrored in ``configs/run/orb.yaml``).
    """

    config_class = OrbConfig
    base_name = "orb"

    #: Keypoints depend on the frame alone: run() detects them in the read-ahead thread (KITTI 00, one
    #: OpenCV thread: 28.7 -> 43.2 fps, poses identical; two: 40.8 -> 48.1).
    prepares = True

    def reset(self) -> None:
        super().reset()
        self._orb = make_orb(self.config)
        self._orb_ahead = make_orb(self.config)  # prepare()'s own detector: it runs in another thread

    def prepare(self, frame: Frame) -> Features:
        return self._detect(frame, self._orb_ahead)

    def _features(self, frame: Frame) -> Features:
        prepared = self._prepared_for(frame)
        return prepared if prepared is not None else self._detect(frame, self._orb)

    def _detect(self, frame: Frame, orb: cv2.ORB) -> Features:
        cfg: OrbConfig = self.config
        gray = frame.gray
        up = max(1, int(np.ceil(cfg.min_detection_height_px / gray.shape[0])))
        if up > 1:
            gray = cv2.resize(gray, (gray.shape[1] * up, gray.shape[0] * up), interpolation=cv2.INTER_LINEAR)
        pts, desc, _ = detect_orb_bucketed(gray, orb, cfg.n_features, cfg.grid_cols, cfg.grid_rows,
                                           pixel_centres=cfg.pixel_centres)
        if up > 1:  # pixel centres: u_small = (u_big + 0.5) / up − 0.5
            pts = ((pts + 0.5) / up - 0.5).astype(np.float32)
        return Features(np.arange(len(pts), dtype=np.int64), pts, desc)

    def _correspond(self, kf: _Keyframe, feats: Features):
        cfg: OrbConfig = self.config
        a, b = kf.features, feats
        empty = (np.zeros(0, np.int64), np.zeros((0, 2), np.float32)) * 2
        if len(a) < 2 or len(b) < 2:
            return empty
        # The two nearest (Hamming) as arrays: BFMatcher.knnMatch's pairs without a DMatch object per
        # pair, whose conversion in a Python loop cost more than the matching (KITTI 00: 7.3 ms a frame).
        dist, idx = knn2_hamming(a.descriptors, b.descriptors)
        ok = (idx[:, 1] >= 0) & (dist[:, 0] < cfg.ratio_test * dist[:, 1]) & (dist[:, 0] <= cfg.max_hamming)
        if not ok.any():
            return empty
        q = np.flatnonzero(ok)
        t, d = idx[ok, 0].astype(np.int64), dist[ok, 0]
        # One keyframe feature per current feature: keep the closest when several pick the same one.
        order = np.lexsort((d, t))
        first = np.ones(len(order), dtype=bool)
        first[1:] = t[order][1:] != t[order][:-1]
        keep = order[first]
        q, t = q[keep], t[keep]
        return a.ids[q], a.pts[q], b.ids[t], b.pts[t]


# ------------------------------------------------------------------------------------------------
# KLT
# ------------------------------------------------------------------------------------------------

class KltFrontEnd(MonoVOFrontEnd):
    """``klt``: Shi-Tomasi corners tracked by pyramidal Lucas-Kanade, shared geometry.

    Tracks are followed frame to frame from the last *good* frame (a black or frozen frame is not
    tracked into, so the tracks survive it). Options: every field of :class:`KltConfig` (defaults
    mirrored in ``configs/run/klt.yaml``).
    """

    config_class = KltConfig
    base_name = "klt"
    feature_noun = "tracked features"
    #: A track keeps its id while Lucas-Kanade follows it; a re-detected corner gets a new one.
    persistent_track_ids = True

    #: the thread of ``overlap_corners``, made on first use
    _corner_worker: ThreadPoolExecutor | None = None
    #: (the tracked features, their new corners being detected in the corner thread) during a step
    _corner_job: tuple[Features, Future] | None = None

    def reset(self) -> None:
        super().reset()
        self._ref: Features | None = None
        self._next_id = 0
        self._drop_corner_job()

    def _features(self, frame: Frame) -> Features:
        cfg: KltConfig = self.config
        gray = frame.gray
        if self._ref is None or self._ref.gray.shape != gray.shape:
            return self._with_new_corners(Features(np.zeros(0, np.int64), np.zeros((0, 2), np.float32), gray=gray))
        pts, ok = track_klt(self._ref.gray, gray, self._ref.pts, window_px=cfg.lk_window_px, levels=cfg.lk_levels,
                            iterations=cfg.lk_iterations, fb_threshold_px=cfg.fb_threshold_px,
                            back_seed=cfg.backward_seed, back_levels=cfg.lk_back_levels)
        return self._tracked(Features(self._ref.ids[ok], pts[ok], gray=gray))

    def step(self, frame: Frame) -> StepResult:
        try:
            return super().step(frame)
        finally:
            self._drop_corner_job()  # a lost frame's corners, never committed

    def _tracked(self, feats: Features) -> Features:
        """The frame's tracks, once known: with ``overlap_corners`` their new corners start in the corner thread."""
        if self.config.overlap_corners:
            if self._corner_worker is None:
                self._corner_worker = ThreadPoolExecutor(max_workers=1, thread_name_prefix="klt-corners")
            self._corner_job = (feats, self._corner_worker.submit(self._new_corners, feats))
        return feats

    def _new_corners(self, feats: Features) -> np.ndarray:
        cfg: KltConfig = self.config
        return detect_corners_bucketed(feats.gray, feats.pts, cfg.max_corners, cfg.grid_cols, cfg.grid_rows,
                                       cfg.corner_quality, cfg.min_corner_distance_px)

    def _correspond(self, kf: _Keyframe, feats: Features):
        _, a, b = np.intersect1d(kf.features.ids, feats.ids, assume_unique=True, return_indices=True)
        return kf.features.ids[a], kf.features.pts[a], feats.ids[b], feats.pts[b]

    def _commit(self, frame: Frame, feats: Features, keyframe: bool) -> Features:
        cfg: KltConfig = self.config
        if keyframe or len(feats) < cfg.redetect_below:
            feats = self._with_new_corners(feats)
        self._ref = feats
        return feats

    def _drop_corner_job(self) -> None:
        # Waited for, never left running: it would take a core from the next frame's tracking.
        if self._corner_job is not None:
            self._corner_job[1].result()
            self._corner_job = None

    def _with_new_corners(self, feats: Features) -> Features:
        job, self._corner_job = self._corner_job, None
        if job is not None and job[0] is feats:
            new = job[1].result()
        else:
            if job is not None:
                job[1].result()  # another frame's: waited for, not used
            new = self._new_corners(feats)
        ids = np.arange(self._next_id, self._next_id + len(new), dtype=np.int64)
        self._next_id += len(new)
        return Features(np.concatenate([feats.ids, ids]), np.concatenate([feats.pts, new]).astype(np.float32),
                        gray=feats.gray)
