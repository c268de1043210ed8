"""``hybrid``: the networks' flow and depth inside keyframe geometry (DF-VO's idea, at full resolution).

Zhan et al. (DF-VO, ICRA 2020) showed that two-view geometry on learned correspondences beats
regressing the pose with PoseNet; the networks then supply what geometry cannot. Solved at the
networks' resolution (208×64, 1 px ≈ 0.5°) that geometry was 6× worse than ``klt`` on KITTI, so
here every geometric step happens on the input frames with their full K:

* **Correspondences (FlowNet + sub-pixel refinement).** Corners are tracked from the last good
  frame to the new one. FlowNet's forward flow, upsampled to the frame, is each track's initial
  guess; Lucas-Kanade over ``lk_levels`` pyramid levels refines it, and the track is kept when
  the refined backward track (seeded at the track's start, or by FlowNet's backward flow:
  ``backward_seed``; on the finest level first, ``lk_back_levels``) returns within
  ``fb_threshold_px`` of where it started (``refine: false`` keeps the network flow as it is, with
  its own forward-backward check ``flow_fb_threshold_px`` in full-resolution pixels).
* **Keyframes by parallax.** Each frame is measured against the last keyframe, as in ``klt``
  (:class:`baselines.opencv_vo.MonoVOFrontEnd`): 5-point E, triangulation, the structure check. A
  frame becomes the next keyframe once the median parallax left after removing E's rotation
  reaches ``keyframe_parallax_px`` or fewer than ``keyframe_track_ratio`` of the keyframe's tracks
  remain, so a stopped car or a 30 fps camera never builds geometry on a baseline of a pixel.
* **Scale that holds.** The translation is scaled by the depths the keyframe already knows from its
  own pair (the triangulation chain of ``klt``), pulled in log space a fraction ``ground_anchor``
  towards the scale that puts the triangulated road at the camera's height (the road under a car
  stays at one height, so this scale cannot drift; the reference height is the median of the first
  road measurements, or ``camera_height_m`` for metres), and optionally ``depth_anchor`` towards
  DepthNet's scale of the same points (off by default: the shipped network's depth is compressed
  and scene-dependent). An anchor further than ``anchor_gate`` from the chain is an outlier and
  ignored. The first pair takes DepthNet's scale: without a camera height the trajectory is in the
  network's depth units (metres as far as training taught it).
* **Fallbacks, counted.** When E is degenerate (small parallax, a stopped car, the structure check)
  the pose comes from **PnP** (RANSAC) on the keyframe's 3-D points: triangulated where known,
  DepthNet's depth elsewhere. Only when that fails too does **PoseNet** give the motion from the
  last good frame. A blank, textureless or noise frame (too few tracks) is a tracking loss: the
  pose is held, no motion invented.

Networks' share: FlowNet's flow (initial guess and outlier check of every track), DepthNet's depth
(the first scale, the PnP points, an optional anchor; run only where one of them reads it,
``depth_on_demand``), PoseNet (last resort). Geometry's share:
rotation and translation direction (E), triangulation, the scale chain, the road plane, PnP.
Diagnostics per frame: ``pose_source`` (``essential``/``pnp``/``posenet``), ``scale_chain``,
``scale_ground``, ``scale_depth`` (where DepthNet's scale can be used) and the ``scale_ratio`` used;
``notes["fallbacks"]`` counts PnP and PoseNet frames.
"""

from __future__ import annotations

from concurrent.futures import Future, ThreadPoolExecutor, wait
from dataclasses import dataclass
from typing import Any, Callable, ClassVar, Literal

import cv2
import numpy as np

from baselines.opencv_vo import Features, KltConfig, KltFrontEnd, _Keyframe, _PairEstimate, load_config, tracks_return
from baselines.two_view import depth_scale_ratio
from vo_core.ground_plane import fit_ground_plane, road_region
from vo_core.frame import Frame
from vo_core.pose import invert
from vo_core.presets import at_least, in_range, non_negative, one_of, positive, require
from .base import NetworkOptions, open_provider, posenet_sigmas
from .depth_scale import back_project, sample_nearest
from .network_runner import DEFAULT_WEIGHTS, GeometryProvider

__all__ = ["HybridConfig", "HybridFrontEnd", "FALLBACKS"]

#: Pose sources other than the essential matrix (keys of ``notes["fallbacks"]``), in the order tried.
FALLBACKS = ("pnp", "posenet")


@dataclass
class HybridConfig(KltConfig, NetworkOptions):
    """Options of ``hybrid`` (mirrored by ``configs/run/hybrid.yaml``); pixels are the input frames'.

    Every option of :class:`~baselines.opencv_vo.KltConfig` applies (the keyframe geometry is
    ``klt``'s; ``lk_levels`` is the pyramid of the refinement around FlowNet's guess), and those of
    :class:`~vo_app.frontends.base.NetworkOptions` (precision, engine, threads, PoseNet's sigmas).
    """

    #: 15 px, not klt's 11: 11 px measured ATE 0.324 / 0.122 m on KITTI 00 / 01 against 0.320 / 0.106 m.
    lk_window_px: int = 15
    lk_levels: int = 2
    #: Refine FlowNet's matches with Lucas-Kanade at the input resolution (off: the network flow alone).
    refine: bool = True
    #: Forward-backward limit of unrefined network flow, input pixels.
    flow_fb_threshold_px: float = 3.0
    #: Where the refined backward track starts: ``reference`` (the track's own start, which a consistent
    #: forward track returns to), ``network`` (FlowNet's backward flow, an independent guess; FlowNet then
    #: decodes both directions) or ``forward`` (the forward flow where the track ended, negated); with
    #: either of ``reference`` and ``forward`` FlowNet decodes the forward flow alone. ``reference`` with
    #: ``lk_back_levels: 0`` is the default: 22 % less CPU a frame than ``network`` on its whole pyramid, at
    #: the same accuracy (configs/run/hybrid.yaml has the figures). ``refine: false`` needs the network's
    #: backward flow for its check and ignores this.
    backward_seed: Literal["network", "reference", "forward"] = "reference"
    BACKWARD_SEEDS: ClassVar[tuple[str, ...]] = ("network", "reference", "forward")
    #: The backward pass on the finest level first (``tracks_return``; -1: on lk_levels at once).
    lk_back_levels: int = 0
    #: Median derotated parallax (px) to the keyframe that makes a new keyframe ...
    keyframe_parallax_px: float = 3.0
    #: ... or when fewer than this fraction of the keyframe's tracks reach the frame.
    keyframe_track_ratio: float = 0.7
    #: ... and below which E's translation is not trusted (the frame is posed by PnP).
    min_parallax_px: float = 1.0
    #: Fraction by which each step's log scale is pulled towards DepthNet's (0: pure chain).
    depth_anchor: float = 0.0
    #: Rows above this fraction of the image height carry no depth scale (sky, far field).
    depth_top_crop: float = 0.4
    #: Depths within this factor of DepthNet's clamped ends carry no scale (its sigmoid saturates).
    depth_margin: float = 1.5
    min_depth_points: int = 30
    #: Fraction by which each step's log scale is pulled towards the road plane's (0: off). The road
    #: under a car is at a fixed height, so the height of the triangulated road against a reference
    #: height is a scale that cannot drift.
    ground_anchor: float = 0.1
    #: The reference height: ``chain`` (the median road height of the first ``ground_calibration``
    #: road measurements, in trajectory units) or ``depth`` (DepthNet's road height at the keyframe,
    #: the same pixels every frame). Ignored when ``camera_height_m`` is given.
    ground_reference: Literal["chain", "depth"] = "chain"
    ground_calibration: int = 10
    #: Camera height above the road (m) when known: the trajectory is then in metres (0: unknown).
    camera_height_m: float = 0.0
    #: Anchors further than this from the chain's scale (|log ratio|) are ignored for the step.
    anchor_gate: float = 0.2
    #: The road region: rows below this fraction of the image height, within this half-width
    #: (fraction of the width) of the principal point.
    road_top: float = 0.6
    road_half_width: float = 0.3
    ground_min_points: int = 20
    #: Run DepthNet of each new frame in a second thread while FlowNet, the tracking and the geometry
    #: run (its depth is read only if the frame becomes a keyframe): two single-threaded networks side by
    #: side on two cores, as ``learned`` does. The same poses (tested); KITTI 00 16.0 -> 20.7 fps, the
    #: 25 fps synthetic drive 22.3 -> 26.1 fps, where fewer frames are keyframes.
    overlap_depth: bool = True
    #: What the second thread of ``overlap_depth`` runs DepthNet on: ``frames`` (every new frame, beside
    #: its own step; read if the frame becomes a keyframe) or ``keyframes`` (each new keyframe, after its
    #: step, beside the next frames' steps, read where the depth is first needed): DepthNet on a fraction of
    #: the frames, for a wait where the next step needs the depth before it is ready. The same poses (tested);
    #: bench_real_clips, one thread, frames -> keyframes: synth25 26.9 -> 29.7 fps, dash25 23.1 -> 23.7,
    #: KITTI 03 23.1 -> 23.2 (at 10 fps nearly every frame is a keyframe); bench_frontends KITTI 00 22.5 -> 25.6.
    overlap_depth_on: Literal["frames", "keyframes"] = "keyframes"
    #: Run DepthNet of a keyframe only when its depth is read: the first pair's scale, the PnP and PoseNet
    #: fallbacks (hybrid's other use of it, ``depth_anchor`` or ``ground_reference: depth``, reads it every step,
    #: and so turns this off), instead of on every keyframe. ``scale_depth`` is then reported only where it can
    #: be used (no chain yet), and a keyframe whose own points give no depth factor takes the last factor
    #: computed rather than its predecessor's (the same where every keyframe's is computed).
    depth_on_demand: bool = True
    #: Run FlowNet of each consecutive pair in the read-ahead thread (``FrontEnd.prepare``), a frame ahead of
    #: the tracking that uses it; a pair whose first frame is not the tracking's reference (a lost frame
    #: between) is computed in the step as before. The same poses (tested); KITTI 00, two OpenCV threads:
    #: 20.4-22.0 -> 25.1-26.6 fps.
    overlap_flow: bool = True
    #: The finest FlowNet level decoded (2: the whole network; 3 or 4: coarser, without the context
    #: network, a cheaper initial guess for the Lucas-Kanade refinement; configs/run/hybrid.yaml has
    #: what each costs on KITTI).
    flow_level: int = 2

    def __post_init__(self):
        super().__post_init__()
        positive(self, "flow_fb_threshold_px", "keyframe_parallax_px", "min_depth_points", "anchor_gate")
        in_range(self, 0.0, 1.0, "keyframe_track_ratio", "road_top", bounds="()")
        in_range(self, 0.0, 1.0, "depth_anchor", "ground_anchor")
        in_range(self, 0.0, 1.0, "depth_top_crop", bounds="[)")
        one_of(self, "flow_level", choices=(2, 3, 4))
        one_of(self, "overlap_depth_on")
        in_range(self, 0.0, 0.5, "road_half_width", bounds="(]")
        require(self.depth_anchor + self.ground_anchor <= 1.0,
                f"hybrid: depth_anchor + ground_anchor must be <= 1, got {self.depth_anchor!r} + {self.ground_anchor!r}")
        non_negative(self, "camera_height_m", "min_parallax_px")
        at_least(self, 3, "ground_min_points")
        at_least(self, 1, "ground_calibration")
        at_least(self, -1, "lk_back_levels")
        at_least(self, 1.0, "depth_margin")
        one_of(self, "ground_reference")


class _KeyframeDepth:
    """DepthNet's view of a keyframe, made from its depth map when first read (which may still be
    running in the DepthNet thread)."""

    def __init__(self, depth: np.ndarray | Future | Callable[[], np.ndarray], factor_of: Callable[[np.ndarray], float]):
        self._depth, self._factor_of, self._factor = depth, factor_of, None

    @property
    def depth(self) -> np.ndarray:
        """h×w network depth (working resolution of the provider), network units."""
        if isinstance(self._depth, Future):
            self._depth = self._depth.result()
        elif callable(self._depth):  # depth_on_demand: DepthNet runs now, on first read
            self._depth = self._depth()
        return self._depth

    @property
    def factor(self) -> float:
        """Trajectory units per network depth unit at this keyframe (from its triangulated points)."""
        if self._factor is None:
            self._factor, self._factor_of = float(self._factor_of(self.depth)), None
        return self._factor


def sample_flow(flow: np.ndarray, pts: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """Flow of an h×w×2 map (its own pixels) at N×2 points of a W×H image, in W×H pixels.

    Bilinear: flow is smooth where tracks are kept (the forward-backward check rejects the rest).
    Pixel centres map as ``u_small = (u + 0.5)·w/W − 0.5``.
    """
    h, w = flow.shape[:2]
    W, H = size
    sx, sy = W / w, H / h
    map_x = ((pts[:, 0] + 0.5) / sx - 0.5).astype(np.float32).reshape(-1, 1)
    map_y = ((pts[:, 1] + 0.5) / sy - 0.5).astype(np.float32).reshape(-1, 1)
    f = cv2.remap(np.ascontiguousarray(flow, dtype=np.float32), map_x, map_y, cv2.INTER_LINEAR,
                  borderMode=cv2.BORDER_REPLICATE).reshape(-1, 2)
    return f.astype(np.float64) * np.array([sx, sy])


class HybridFrontEnd(KltFrontEnd):
    """FlowNet-seeded tracks, keyframe geometry at full resolution, DepthNet scale, PnP and PoseNet
    fallbacks (see the module docstring).

    Args:
        config: YAML path (``configs/run/hybrid.yaml`` layout), mapping or :class:`HybridConfig`.
        weights: checkpoint (default: :attr:`default_weights`, shipped).
        device: torch device of the networks.
        provider: a ready :class:`~vo_app.frontends.network_runner.GeometryProvider` (the oracle in
            tests) instead of a checkpoint.
        **overrides: single options.
    """

    name = "hybrid"
    base_name = "hybrid"
    cli_options = frozenset({"device", "weights", "camera_height_m"})
    config_class = HybridConfig
    needs = ("depth_net", "pose_net", "flow_net")
    #: v1 (208×64), not learned's v2: hybrid poses by geometry and takes only flow seeds and a depth
    #: scale from the networks. With v2 it loses the longest real clip and runs at 0.4× the frame rate
    #: (bench_real_clips, KITTI 03 301-800 / 00 / 01 / synth25 / dash25: v2 1.017 / 0.305 / 0.109 / 0.243 /
    #: 0.150 m, v1 0.730 / 0.314 / 0.143 / 0.277 / 0.115; FlowNet at 416×128 97 ms a frame pair, README).
    default_weights = DEFAULT_WEIGHTS

    def __init__(self, config: Any = None, weights=None, device: str = "cpu",
                 provider: GeometryProvider | None = None, **overrides):
        self.config = load_config(HybridConfig, config, preset_for=self.base_name, **overrides)
        self.gt_scale = False
        self.provider = open_provider(self.name, self.needs, weights, device, provider, self.config.precision,
                                      self.config.torch_threads, self.config.engine, self.default_weights)
        self.provider.flow_level = self.config.flow_level
        lo, hi = self.provider.depth_range()
        self._depth_lo, self._depth_hi = lo * self.config.depth_margin, hi / self.config.depth_margin
        self.reset()

    #: the thread of ``overlap_depth``, made on first use
    _worker: ThreadPoolExecutor | None = None

    #: the last keyframe's DepthNet run of ``overlap_depth_on: keyframes`` (it may outlive its run's last step)
    _keyframe_job: Future | None = None

    def reset(self) -> None:
        if self._keyframe_job is not None:
            wait([self._keyframe_job])  # a new run starts on a provider no earlier run still writes to
            self._keyframe_job = None
        super().reset()
        self.provider.reset()
        #: (frame index, DepthNet of that frame running in the worker) while a step is in progress
        self._depth_job: tuple[int, Future] | None = None
        self._ref_frame: Frame | None = None
        self._ref_pose: np.ndarray | None = None
        self._kf_depth: dict[int, _KeyframeDepth] = {}
        self._fallbacks = {k: 0 for k in FALLBACKS}
        self._recovered_from: dict[str, int] = {}
        self._step_scale: dict = {}
        #: road heights (trajectory units) of the first steps, the chain reference (``ground_reference: chain``)
        self._ground_samples: list[float] = []
        self._metric = False
        #: (network depth size, frame size) → the road pixels of the depth map and their rays, cached
        self._road_rays: tuple | None = None
        #: the frame prepare() saw last (read-ahead thread only)
        self._ahead_prev: Frame | None = None
        #: the last keyframe depth factor made (the fallback of a keyframe without one of its own)
        self._last_factor = 1.0

    @property
    def prepares(self) -> bool:
        return self.config.overlap_flow

    def prepare(self, frame: Frame):
        """FlowNet of (the frame read before this one, this one): ``(that frame, (flow_ab, flow_ba))``."""
        prev, self._ahead_prev = self._ahead_prev, frame
        if prev is None or prev.image.shape != frame.image.shape:
            return None
        return prev, self._flows(prev, frame)

    @property
    def _forward_only(self) -> bool:
        return self.config.refine and self.config.backward_seed != "network"

    def _flows(self, a: Frame, b: Frame) -> tuple[np.ndarray, np.ndarray | None]:
        """``(flow a→b, flow b→a or None when the tracking does not read it)``."""
        if self._forward_only:
            return self.provider.flow(a, b), None
        return self.provider.flow_pair(a, b)

    def step(self, frame: Frame):
        if not self.config.overlap_depth or self._depth_on_demand:  # no DepthNet in the worker
            return super().step(frame)
        self.provider.prepare(frame)  # the frame's input is made here, so the threads only read it
        if self._depth_on_keyframes:
            return super().step(frame)  # _set_keyframe starts DepthNet
        job = self._depth_worker().submit(self.provider.depth, frame)
        self._depth_job = (frame.index, job)
        try:
            return super().step(frame)
        finally:
            self._depth_job = None
            wait([job])  # never leave DepthNet running into the next frame (a frame that was no keyframe)

    @property
    def _depth_on_demand(self) -> bool:
        """DepthNet of a keyframe only when its depth is read (``depth_on_demand``, where nothing reads it every step)."""
        cfg: HybridConfig = self.config
        every_frame = cfg.overlap_depth and cfg.overlap_depth_on == "frames"
        return (cfg.depth_on_demand and cfg.depth_anchor == 0 and cfg.ground_reference == "chain"
                and not every_frame)

    @property
    def _depth_on_keyframes(self) -> bool:
        """DepthNet of each new keyframe in the second thread (``overlap_depth_on: keyframes``)."""
        return self.config.overlap_depth and self.config.overlap_depth_on == "keyframes"

    def _depth_worker(self) -> ThreadPoolExecutor:
        if self._worker is None:
            self._worker = ThreadPoolExecutor(max_workers=1, thread_name_prefix="depthnet")
        return self._worker

    def _keyframe_depth(self, frame: Frame) -> np.ndarray | Future | Callable[[], np.ndarray]:
        """DepthNet of the new keyframe ``frame``: the overlapped run's result when there is one (computed
        once either way), with ``depth_on_demand`` a call made when it is first read, or with
        ``overlap_depth_on: keyframes`` its run, started now."""
        if self._depth_job is not None and self._depth_job[0] == frame.index:
            return self._depth_job[1].result()
        if self._depth_on_demand:
            return lambda: self.provider.depth(frame)
        if self._depth_on_keyframes:
            self._keyframe_job = self._depth_worker().submit(self.provider.depth, frame)
            return self._keyframe_job
        return self.provider.depth(frame)

    # --- correspondences ---------------------------------------------------------------------
    def _features(self, frame: Frame) -> Features:
        if self._ref is None or self._ref.gray.shape != frame.image.shape[:2] or len(self._ref) == 0:
            return super()._features(frame)
        gray = frame.gray  # a conversion for colour frames: once per frame
        pts, ok = self._track(frame, gray)
        return self._tracked(Features(self._ref.ids[ok], pts[ok].astype(np.float32), gray=gray))

    def _track(self, frame: Frame, gray: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The reference frame's tracks in ``frame`` (``gray``): ``(N×2 pixels, (N,) kept)``."""
        cfg: HybridConfig = self.config
        ref = self._ref
        size = (gray.shape[1], gray.shape[0])
        prepared = self._prepared_for(frame)
        if prepared is not None and prepared[0] is self._ref_frame:
            flow_ab, flow_ba = prepared[1]
        else:
            flow_ab, flow_ba = self._flows(self._ref_frame, frame)
        p = ref.pts.astype(np.float64)
        guess = p + sample_flow(flow_ab, p, size)
        if cfg.refine:
            lk = dict(winSize=(cfg.lk_window_px, cfg.lk_window_px), maxLevel=cfg.lk_levels,
                      criteria=(cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, cfg.lk_iterations, 0.01),
                      flags=cv2.OPTFLOW_USE_INITIAL_FLOW)
            q, st1, _ = cv2.calcOpticalFlowPyrLK(ref.gray, gray, p.astype(np.float32).reshape(-1, 1, 2),
                                                 guess.astype(np.float32).reshape(-1, 1, 2), **lk)
            q = q.reshape(-1, 2).astype(np.float64)
            if flow_ba is not None:
                back_guess = q + sample_flow(flow_ba, q, size)
            else:
                back_guess = p if cfg.backward_seed == "reference" else q - sample_flow(flow_ab, q, size)
            ok = st1.ravel().astype(bool) & tracks_return(gray, ref.gray, q, back_guess, p, lk, cfg.lk_back_levels,
                                                          cfg.fb_threshold_px)
        else:
            q = guess
            fb = np.linalg.norm(q + sample_flow(flow_ba, q, size) - p, axis=1)
            ok = fb < cfg.flow_fb_threshold_px
        W, H = size
        ok &= np.isfinite(q).all(axis=1) & (q[:, 0] >= 0) & (q[:, 0] <= W - 1) & (q[:, 1] >= 0) & (q[:, 1] <= H - 1)
        return q, ok

    def _commit(self, frame: Frame, feats: Features, keyframe: bool) -> Features:
        feats = super()._commit(frame, feats, keyframe)
        self._ref_frame = frame
        return feats

    # --- keyframes and scale -----------------------------------------------------------------
    def _measure(self, kf: _Keyframe, feats: Features, frame: Frame, check_static: bool) -> _PairEstimate:
        self._step_scale = {}
        est = super()._measure(kf, feats, frame, check_static)
        est.scale_parts = self._step_scale
        return est

    def _enough_parallax(self, est: _PairEstimate) -> bool:
        return est.parallax_px >= self.config.min_parallax_px

    def _is_keyframe(self, est: _PairEstimate) -> bool:
        cfg: HybridConfig = self.config
        # Tracks thinning out, relative to what the keyframe had (an absolute count would make every
        # frame of a small or plain image a keyframe).
        if est.n_matches < cfg.keyframe_track_ratio * len(self._kf.features):
            return True
        return est.pose_source == "essential" and est.parallax_px >= cfg.keyframe_parallax_px

    def _set_keyframe(self, frame: Frame, feats: Features, T: np.ndarray, struct_ids, struct_pts, struct_depth,
                      speed: float | None) -> None:
        super()._set_keyframe(frame, feats, T, struct_ids, struct_pts, struct_depth, speed)
        kf = self._kf
        # Without a factor of its own (no structure yet: the first keyframe) a keyframe keeps the last
        # one's, network units at the start. Read now, so that no chain of unread keyframes builds up;
        # its depth was made a keyframe ago. With depth_on_demand nothing is made that is not read: the
        # fallback is then the last factor made.
        previous = self._kf_depth.get(self._kf_prev.index) if self._kf_prev is not None else None
        if previous is None:
            fallback = 1.0
        elif self._depth_on_demand:
            fallback = self._last_factor
        else:
            fallback = previous.factor
        struct_pts, struct_depth, min_points = kf.struct_pts, kf.struct_depth, self.config.min_depth_points

        def factor_of(depth: np.ndarray) -> float:
            factor, _ = depth_scale_ratio(struct_depth, self._net_depth_at(depth, struct_pts, frame),
                                          min_points=min_points)
            self._last_factor = fallback if factor is None else factor
            return self._last_factor

        # DepthNet's depth is used on keyframes only.
        self._kf_depth[kf.index] = _KeyframeDepth(self._keyframe_depth(frame), factor_of)
        keep = {kf.index} | ({self._kf_prev.index} if self._kf_prev is not None else set())
        self._kf_depth = {i: v for i, v in self._kf_depth.items() if i in keep}

    def _net_depth_at(self, depth: np.ndarray, pts: np.ndarray, frame: Frame, top_crop: float = 0.0) -> np.ndarray:
        """DepthNet depth (network units) at N×2 input pixels; NaN outside its reliable range and above
        ``top_crop`` of the image."""
        h, w = depth.shape
        H, W = frame.image.shape[:2]
        small = (np.asarray(pts, np.float64).reshape(-1, 2) + 0.5) * np.array([w / W, h / H]) - 0.5
        d, inside = sample_nearest(depth, small)
        ok = inside & np.isfinite(d) & (d > self._depth_lo) & (d < self._depth_hi)
        ok &= np.asarray(pts).reshape(-1, 2)[:, 1] >= top_crop * H
        return np.where(ok, d, np.nan)

    def _scale(self, kf: _Keyframe, frame: Frame, ids: np.ndarray, depth_unit: np.ndarray,
               flow_px: float) -> tuple[float, str, int]:
        cfg: HybridConfig = self.config
        s_chain, n_chain = None, 0
        if len(kf.struct_ids):
            _, a, b = np.intersect1d(ids, kf.struct_ids, assume_unique=True, return_indices=True)
            s_chain, n_chain = depth_scale_ratio(kf.struct_depth[b], depth_unit[a], min_points=cfg.min_scale_points)
        # The step's triangulated points (unit baseline) at their keyframe pixels.
        _, a, b = np.intersect1d(ids, kf.features.ids, assume_unique=True, return_indices=True)
        pts, d_unit = kf.features.pts[b].astype(np.float64), depth_unit[a]
        s_depth, n_depth = None, 0
        net = self._kf_depth.get(kf.index)
        if net is not None and (kf.struct_ids.size == 0 or not self._depth_on_demand):  # where _combine can use it
            d_net = self._net_depth_at(net.depth, pts, frame, cfg.depth_top_crop)
            # In trajectory units the network's depth is d_net × 1: the first pair set the unit.
            s_depth, n_depth = depth_scale_ratio(d_net, d_unit, min_points=cfg.min_depth_points)
        road_height = self._road_plane(frame, pts, d_unit)   # unit-baseline units
        s_ground = None
        reference = None if road_height is None else self._ground_reference_height(kf, frame, road_height)
        if reference is not None:
            s_ground = reference / road_height.height
        self._step_scale = {"scale_chain": s_chain, "scale_depth": s_depth, "scale_ground": s_ground}
        s, source, n = self._combine(kf, s_chain, n_chain, s_depth, n_depth, s_ground)
        if s is not None:
            if road_height is not None and len(self._ground_samples) < cfg.ground_calibration:
                self._ground_samples.append(road_height.height * s)  # the road's height in trajectory units
            return s, source, n
        if kf.speed is not None:
            return kf.speed * max(frame.index - kf.index, 1), "constant_speed", 0
        return max(flow_px / cfg.keyframe_parallax_px, 1e-3), "gauge", 0

    def _combine(self, kf: _Keyframe, s_chain, n_chain, s_depth, n_depth, s_ground) -> tuple[float | None, str, int]:
        """The step's scale from the chain and the anchors that are there."""
        cfg: HybridConfig = self.config
        if s_ground is not None and cfg.camera_height_m > 0 and not self._metric:
            # The first road seen in metres fixes the unit; the steps before it were in DepthNet's.
            self._metric = True
            return s_ground, "ground", 0
        if s_chain is not None:
            # The chain, pulled in log space towards the anchors that are there.
            logs, weights, names = [np.log(s_chain)], [1.0], ["triangulation"]
            for value, weight, label in ((s_depth, cfg.depth_anchor, "depth"), (s_ground, cfg.ground_anchor, "ground")):
                # An anchor that disagrees with the chain by more than anchor_gate (log) is an outlier
                # (a car or a barrier taken for the road, blurred road tracks): the chain is right
                # from step to step, an anchor only corrects its slow drift.
                if value is not None and weight > 0 and abs(np.log(value / s_chain)) <= cfg.anchor_gate:
                    logs.append(np.log(value))
                    weights.append(weight)
                    weights[0] -= weight
                    names.append(label)
            return float(np.exp(np.dot(weights, logs))), "+".join(names), n_chain
        # No chain for this step: the road keeps the trajectory's unit. DepthNet's own scale sets it only
        # where there is no unit yet (no structure: the first pair, or after a re-anchor); otherwise
        # the keyframe's speed (the caller) carries it, as in klt.
        if s_ground is not None and cfg.ground_anchor > 0:
            return s_ground, "ground", 0
        if s_depth is not None and not kf.struct_ids.size:
            return s_depth, "depth", n_depth
        return None, "", 0

    def _road_plane(self, frame: Frame, pts: np.ndarray, depth: np.ndarray):
        """The road plane of a step's points (N×2 keyframe pixels at ``depth``, camera of the keyframe), or None."""
        cfg: HybridConfig = self.config
        K = frame.camera.K
        H, W = frame.image.shape[:2]
        road = road_region(pts, K[0, 2], W, H, cfg.road_top, cfg.road_half_width)
        return fit_ground_plane(back_project(pts[road], depth[road], K), min_inliers=cfg.ground_min_points)

    def _ground_reference_height(self, kf: _Keyframe, frame: Frame, plane) -> float | None:
        """The camera's height above the road in trajectory units, or None while it is not known."""
        cfg: HybridConfig = self.config
        if cfg.camera_height_m > 0:
            return cfg.camera_height_m
        if cfg.ground_reference == "depth":
            net = self._kf_depth.get(kf.index)
            return None if net is None else self._net_road_height(net.depth, plane.normal, frame)
        if len(self._ground_samples) < cfg.ground_calibration:
            return None
        return float(np.median(self._ground_samples))

    def _net_road_height(self, depth: np.ndarray, normal: np.ndarray, frame: Frame) -> float | None:
        """Median height of DepthNet's road pixels along ``normal`` (network units): the same pixels
        every frame, so a network whose depth is biased but consistent gives a steady height."""
        cfg: HybridConfig = self.config
        h, w = depth.shape
        key = (h, w, frame.camera.size)
        if self._road_rays is None or self._road_rays[0] != key:
            Kn = frame.camera.rescaled(w, h).K
            v, u = np.mgrid[0:h, 0:w]
            sel = road_region(np.c_[u.ravel(), v.ravel()], Kn[0, 2], w, h, cfg.road_top,
                              cfg.road_half_width).reshape(h, w)
            rays = np.stack([u[sel], v[sel], np.ones(sel.sum())], axis=1) @ np.linalg.inv(Kn).T
            self._road_rays = (key, sel, rays)
        _, sel, rays = self._road_rays
        d = depth[sel].astype(np.float64)
        ok = np.isfinite(d) & (d > self._depth_lo) & (d < self._depth_hi)
        if ok.sum() < cfg.ground_min_points:
            return None
        heights = (rays[ok] * d[ok, None]) @ normal
        heights = heights[heights > 0]
        return float(np.median(heights)) if len(heights) >= cfg.ground_min_points else None

    # --- fallbacks ---------------------------------------------------------------------------
    def _recover(self, kf: _Keyframe, feats: Features, frame: Frame, est: _PairEstimate) -> _PairEstimate:
        reason = est.reason.split(" (")[0].split(":")[0]
        for source in FALLBACKS:
            if source == "pnp" and not self.config.structure_pnp:
                continue
            alt = self._pnp(kf, feats, frame, est) if source == "pnp" else self._posenet(kf, frame, est)
            if alt.ok:
                self._fallbacks[source] += 1
                self._recovered_from[reason] = self._recovered_from.get(reason, 0) + 1
                alt.recovered_from = est.reason
                return alt
        return est

    def _pnp(self, kf: _Keyframe, feats: Features, frame: Frame, est: _PairEstimate) -> _PairEstimate:
        # Triangulated depth where the keyframe knows it, DepthNet's (in trajectory units) elsewhere.
        net = self._kf_depth.get(kf.index)
        if net is None:
            return _PairEstimate(False, reason=est.reason, n_matches=est.n_matches)
        return self._structure_pnp(kf, feats, frame, est,
                                   lambda kf_pts: net.factor * self._net_depth_at(net.depth, kf_pts, frame))

    def _posenet(self, kf: _Keyframe, frame: Frame, est: _PairEstimate) -> _PairEstimate:
        cfg: HybridConfig = self.config
        net = self._kf_depth.get(kf.index)
        if self._ref_frame is None or self._ref_pose is None or net is None:
            return _PairEstimate(False, reason=est.reason, n_matches=est.n_matches)
        T_ref_cur = np.array(self.provider.pose_pair(self._ref_frame, frame), dtype=np.float64)
        T_ref_cur[:3, 3] *= net.factor  # PoseNet's translation is in network depth units
        if not np.all(np.isfinite(T_ref_cur)):
            return _PairEstimate(False, reason=f"{est.reason}; PoseNet gave no finite pose", n_matches=est.n_matches)
        T_k_j = invert(kf.T_world_cam) @ self._ref_pose @ T_ref_cur
        step = float(np.linalg.norm(T_k_j[:3, 3]))
        sigmas = posenet_sigmas(T_k_j, cfg.posenet_sigma_rot_rad, cfg.posenet_sigma_trans_rel)
        return _PairEstimate(True, T_k_j=T_k_j, sigmas=sigmas, n_matches=est.n_matches, flow_px=est.flow_px,
                             scale=step, scale_source="posenet", kf_ids=est.kf_ids, cur_pts=est.cur_pts,
                             cur_ids=np.zeros(0, np.int64), cur_pts_struct=np.zeros((0, 2)), cur_depth=np.zeros(0),
                             parallax_px=est.parallax_px, pose_source="posenet")

    # --- bookkeeping -------------------------------------------------------------------------
    def _finish(self, frame: Frame, T: np.ndarray, measurements, lost: bool, diag: dict, t0: float):
        if not lost:
            self._ref_pose = T.copy()
        return super()._finish(frame, T, measurements, lost, diag, t0)

    def summary(self) -> dict:
        """What hybrid adds to the run summary (``RunResult.notes``; the fallback counts come from
        :meth:`MonoVOFrontEnd.run <baselines.opencv_vo.MonoVOFrontEnd.run>`)."""
        return {"provider": self.provider.describe(), "config": dict(vars(self.config)),
                "recovered_from": dict(sorted(self._recovered_from.items()))}

    def run(self, frames, progress=None):
        result = super().run(frames, progress)
        result.notes.update(self.summary())
        return result
