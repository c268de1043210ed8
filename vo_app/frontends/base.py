"""What the learned and hybrid front ends share: options, the provider, the depth-scale chain.

Both are online and frame-to-frame: frame t is posed from frame t−1 (``T_world_t = T_world_{t−1} @
T_{t−1}_t``, :mod:`vo_core.pose`), every translation is in the units of the network depth of frame
t−1 times that frame's factor ``k_{t−1}``, and after each step the factor of the new frame is carried
forward with :func:`~vo_app.frontends.depth_scale.implied_depth_ratio` (see
:mod:`vo_app.frontends.depth_scale` for why). Frame 0 has ``k = 1``: the trajectory is in the
network's depth units (metres as far as training taught it), never in ground-truth units.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable

import cv2
import numpy as np

from vo_core.errors import InputError
from vo_core.frame import Frame
from vo_core.frontend import FrontEnd, ProgressFn, RunResult, StepResult
from vo_core.pose import invert
from vo_core.presets import at_least, in_range, load_preset_config, non_negative, one_of, positive
from .depth_scale import anchored_scale, implied_depth_ratio
from .network_runner import DEFAULT_WEIGHTS, ENGINES, PRECISIONS, GeometryProvider, NetworkRunner

__all__ = ["NetworkOptions", "NetworkFrontEndConfig", "NetworkFrontEnd", "FrameState", "open_provider",
           "posenet_sigmas"]


@dataclass
class NetworkOptions:
    """What every network front end's config has: how the networks run, and PoseNet's sigmas."""

    #: Inference precision of the networks (``fp32``; ``bf16`` autocast, a speed option).
    precision: str = "fp32"
    #: Inference engine: ``auto`` (ONNX Runtime where it can run, with int8 where the weights ship their
    #: calibration ranges, else torch), ``torch``, ``onnx`` (DepthNet and PoseNet in ONNX Runtime, FlowNet
    #: in torch, :mod:`vo_app.frontends.onnx_engine`) or ``onnx-int8`` (DepthNet and FlowNet's decoder
    #: with int8 convolutions, :mod:`vo_app.frontends.onnx_int8`).
    engine: str = "auto"
    #: torch intra-op threads, process-wide (0: leave the process's setting, which the CLIs choose
    #: once with ``--threads``, see :mod:`vo_core.threads`).
    torch_threads: int = 0
    #: Standard deviations given to a PoseNet measurement (PoseNet reports no uncertainty).
    posenet_sigma_rot_rad: float = 0.005
    posenet_sigma_trans_rel: float = 0.1

    def __post_init__(self):
        one_of(self, "precision", choices=PRECISIONS)
        one_of(self, "engine", choices=ENGINES)
        non_negative(self, "torch_threads", fix="use 0 (keep the process setting) or e.g. 1")
        positive(self, "posenet_sigma_rot_rad", "posenet_sigma_trans_rel")
        # Cooperative: a config built on several bases (OrbConfig, OrbMapConfig, HybridConfig) runs
        # every base's checks through one super() chain.
        getattr(super(), "__post_init__", lambda: None)()


@dataclass
class NetworkFrontEndConfig(NetworkOptions):
    """Options of the frame-to-frame network front ends (mirrored in ``configs/run/learned.yaml``).

    Depths are network units, pixels those of the network input.
    """

    #: Fraction by which each frame's log depth factor is pulled back to the network's own scale.
    scale_anchor: float = 0.1
    #: Grid spacing (px) of the points whose depth carries the scale to the next frame.
    scale_grid_step_px: int = 4
    #: Depths within this factor of the ends of the provider's depth range carry no scale: DepthNet's
    #: sigmoid saturates there (the sky sits at its maximum). Relative, not metres, because a
    #: self-supervised network's depth unit is whatever training made it.
    scale_depth_margin: float = 1.5
    scale_min_points: int = 50
    #: Frames whose 64×20 thumbnail has a smaller standard deviation (gray levels) are blank: lost.
    min_image_contrast: float = 3.0
    #: Frames whose thumbnail correlates less with the last good frame's are noise or a cut: lost.
    min_frame_correlation: float = 0.3

    def __post_init__(self):
        super().__post_init__()
        in_range(self, 0.0, 1.0, "scale_anchor", fix="0: pure chain, 1: trust every frame's depth")
        positive(self, "scale_grid_step_px", "scale_min_points")
        at_least(self, 1.0, "scale_depth_margin")


def _thumbnail(frame: Frame) -> np.ndarray:
    """64×20 float32 gray thumbnail (area-averaged) of a frame."""
    return cv2.resize(frame.gray, (64, 20), interpolation=cv2.INTER_AREA).astype(np.float32)


def posenet_sigmas(T_i_j: np.ndarray, sigma_rot_rad: float, sigma_trans_rel: float, factor: float = 1.0) -> np.ndarray:
    """Standard deviations of a PoseNet measurement (it reports none): fixed for the rotation, a fraction
    of the translation's length (floored) for the translation, in GTSAM's (r, t) order."""
    s_t = max(sigma_trans_rel * float(np.linalg.norm(T_i_j[:3, 3])), 1e-6)
    return factor * np.array([sigma_rot_rad] * 3 + [s_t] * 3)


def open_provider(frontend: str, needs: tuple[str, ...], weights=None, device: str = "cpu",
                  provider: GeometryProvider | None = None, precision: str = "fp32",
                  torch_threads: int = 0, engine: str = "auto",
                  default_weights: str | Path | None = None) -> GeometryProvider:
    """The given provider, or the networks of ``weights`` (default: ``default_weights``, a shipped checkpoint).

    ``torch_threads`` 0 leaves the process's thread count as it is (the CLIs set it once,
    :mod:`vo_core.threads`). Raises :class:`InputError` when the checkpoint lacks a network in ``needs``.
    """
    if provider is not None:
        if weights is not None:
            raise InputError("both a provider and --weights were given", "pass only one of them")
        return provider
    runner = NetworkRunner.from_checkpoint(weights, device, precision, torch_threads or None, engine,
                                           default=default_weights)
    missing = [n for n in needs if getattr(runner, n) is None]
    if missing:
        raise InputError(f"front end {frontend} needs {', '.join(missing)} but the checkpoint has none",
                         "pass --weights with all three networks")
    return runner


@dataclass
class FrameState:
    """What a front end keeps of a posed frame."""

    frame: Frame
    T_world_cam: np.ndarray
    #: H×W network depth, None for a frame whose depth was not computed (``learned``'s ``depth_every``)
    depth: np.ndarray | None
    #: depth in trajectory units = ``k · depth``
    k: float


class NetworkFrontEnd(FrontEnd):
    """Base of :class:`~vo_app.frontends.learned.LearnedFrontEnd` and
    :class:`~vo_app.frontends.hybrid.HybridFrontEnd`.

    Args:
        config: YAML path (``configs/run/<name>.yaml`` layout), mapping or config instance.
        weights: checkpoint path (default: the class's :attr:`default_weights`, a shipped checkpoint).
        device: torch device for the networks (``cpu``, ``cuda``, ``cuda:N``).
        provider: a ready :class:`~vo_app.frontends.network_runner.GeometryProvider` instead of a
            checkpoint (the oracle in tests, or networks built in memory); excludes ``weights``.
        **overrides: single config options.
    """

    cli_options = frozenset({"device", "weights"})
    #: one pose per frame from PoseNet, no feature tracks for a bundle adjustment
    persistent_track_ids = False

    config_class: type = NetworkFrontEndConfig
    #: the shipped checkpoint used without ``weights``
    default_weights: Path = DEFAULT_WEIGHTS
    #: networks the front end needs (``NetworkRunner`` attribute names).
    needs: tuple[str, ...] = ("depth_net", "pose_net")

    def __init__(self, config: Any = None, weights=None, device: str = "cpu",
                 provider: GeometryProvider | None = None, **overrides):
        self.config = load_preset_config(self.config_class, config, kind_key="frontend", kind=self.name,
                                         **overrides)
        self.provider = open_provider(self.name, self.needs, weights, device, provider, self.config.precision,
                                      self.config.torch_threads, self.config.engine, self.default_weights)
        lo, hi = self.provider.depth_range()
        #: depths of the provider that carry scale (see ``scale_depth_margin``)
        self._depth_lo, self._depth_hi = lo * self.config.scale_depth_margin, hi / self.config.scale_depth_margin
        self.reset()

    def reset(self) -> None:
        self.provider.reset()
        #: the latest posed frames, oldest first (only as many as a step looks back: a triplet's
        #: three, or back to the latest frame with a depth), so a long run holds no images.
        self._states: list[FrameState] = []
        self._n_frames = 0
        self._counts: dict[str, int] = {}
        #: (frame, 64×20 float thumbnail) of the last frame :meth:`_unusable` passed
        self._last_thumb: tuple | None = None
        self._scale_carried = 0

    # --- shared steps ----------------------------------------------------------------------------
    def _push(self, state: FrameState) -> None:
        self._states.append(state)
        self._n_frames += 1
        # Keep two (a triplet's older frames) or back to the latest frame with a depth, which the
        # scale chain starts from.
        with_depth = [k for k, s in enumerate(self._states) if s.depth is not None]
        first = min(len(self._states) - 2, with_depth[-1] if with_depth else 0)
        del self._states[:max(first, 0)]

    def _first(self, frame: Frame, depth: np.ndarray, t0: float) -> StepResult:
        self._push(FrameState(frame, np.eye(4), depth, 1.0))
        return StepResult(frame.index, frame.timestamp, np.eye(4),
                          diagnostics={"scale_factor": 1.0, "seconds": time.perf_counter() - t0})

    def _scaled(self, T_a_b: np.ndarray, k: float) -> np.ndarray:
        """A provider pose (translation in network depth units of frame a) in trajectory units."""
        T = np.array(T_a_b, dtype=np.float64)
        T[:3, 3] *= k
        return T

    def _carry_scale(self, depth: np.ndarray | None, K: np.ndarray, T_world_cur: np.ndarray
                     ) -> tuple[float, dict]:
        """The factor of the new frame, from the motion since the latest frame with a depth."""
        cfg = self.config
        prev = self._states[-1]
        if depth is None:
            return prev.k, {"scale_factor": prev.k, "scale_chain": "no_depth"}
        ref = next(s for s in reversed(self._states) if s.depth is not None)
        T_ref_cur = invert(ref.T_world_cam) @ T_world_cur
        k_chain, n = implied_depth_ratio(ref.depth, depth, K, T_ref_cur, k_a=ref.k,
                                         step=cfg.scale_grid_step_px, min_depth=self._depth_lo,
                                         max_depth=self._depth_hi, min_points=cfg.scale_min_points)
        if k_chain is None:
            # Nothing to compare (all sky, or the network saw no depth in range): keep the factor.
            self._scale_carried += 1
            return ref.k, {"scale_factor": ref.k, "scale_points": n, "scale_chain": "carried"}
        k = anchored_scale(k_chain, cfg.scale_anchor)
        return k, {"scale_factor": k, "scale_points": n, "scale_chain": "depth"}

    def _posenet_sigmas(self, T_i_j: np.ndarray, factor: float = 1.0) -> np.ndarray:
        cfg = self.config
        return posenet_sigmas(T_i_j, cfg.posenet_sigma_rot_rad, cfg.posenet_sigma_trans_rel, factor)

    def _lost(self, frame: Frame, depth: np.ndarray, reason: str, t0: float) -> StepResult:
        """The motion could not be measured: hold the pose (no motion invented), keep the factor.

        The lost frame is not kept as a state: the next frame is measured from the last good one.
        """
        T = self._states[-1].T_world_cam.copy() if self._states else np.eye(4)
        self._count(f"lost:{reason.split(' (')[0]}")
        return StepResult(frame.index, frame.timestamp, T, tracking_lost=True,
                          diagnostics={"reason": reason, "seconds": time.perf_counter() - t0})

    def _unusable(self, frame: Frame) -> str | None:
        """Why ``frame`` cannot be measured against the last good frame, or None.

        The networks answer on any image, so PoseNet reports steady forward motion on a black or a
        noise frame; these are told apart from real frames by the image itself: a blank frame has
        no contrast, and a noise frame (or a cut to another scene) is uncorrelated with the last
        good frame, which a driving camera's consecutive frames never are (thumbnail correlation
        ≥ 0.8 measured on KITTI, ~0 for noise).
        """
        cfg = self.config
        thumb = _thumbnail(frame)
        if float(thumb.std()) < cfg.min_image_contrast:
            return f"blank frame (thumbnail contrast {float(thumb.std()):.1f} < {cfg.min_image_contrast} gray levels)"
        if self._states:
            # The last usable frame's thumbnail is kept: almost always the last good state's.
            ref_frame, last = self._states[-1].frame, self._last_thumb
            ref = last[1] if last is not None and last[0] is ref_frame else _thumbnail(ref_frame)
            corr = float(np.corrcoef(thumb.ravel(), ref.ravel())[0, 1])
            if not corr >= cfg.min_frame_correlation:
                return (f"frame unrelated to the last good one (thumbnail correlation {corr:.2f} < "
                        f"{cfg.min_frame_correlation}): noise, a cut, or a covered lens")
        self._last_thumb = (frame, thumb)
        return None

    def _count(self, key: str) -> None:
        self._counts[key] = self._counts.get(key, 0) + 1

    def summary(self) -> dict:
        """Counts for the run summary (``RunResult.notes``)."""
        return {"provider": self.provider.describe(), "config": dict(vars(self.config)),
                "scale_carried_frames": self._scale_carried, "counts": dict(sorted(self._counts.items()))}

    def run(self, frames: Iterable[Frame], progress: ProgressFn | None = None) -> RunResult:
        result = super().run(frames, progress)
        result.notes.update(self.summary())
        return result
