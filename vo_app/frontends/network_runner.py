"""What the learned and hybrid front ends ask of the networks, and the runner that answers with them.

A :class:`GeometryProvider` answers, for frames at its *working resolution* (camera
:meth:`~GeometryProvider.camera`): the depth of a frame, the PoseNet pose of a pair or a triplet, and
the forward and backward flow of a pair. Two providers exist:

* :class:`NetworkRunner` — the trained DepthNet/PoseNet/FlowNet, batch 1, on a torch device, at the
  checkpoint's input resolution (frames are resized to it, ``K`` with
  :meth:`vo_core.camera.Camera.rescaled`);
* :class:`vo_app.testing.oracle.OracleProvider` — the ground truth the synthetic frames carry, in
  place of the networks (tests).

Images smaller than the network input are an error, not upscaled: an upscaled image has no detail at
the scale the networks were trained on, and the user can do better (a larger video, or a checkpoint
trained at a smaller size). Larger images are resized to the input (aspect ratio not kept, as
monodepth2 and SfMLearner do on KITTI; ``K`` absorbs the anisotropic scaling exactly).
"""

from __future__ import annotations

import threading
from abc import ABC, abstractmethod
from collections import OrderedDict
from pathlib import Path

import cv2
import numpy as np
import torch

from jointgeo.checkpoint import load_networks
from jointgeo.device import resolve_device
from vo_core.camera import Camera
from vo_core.errors import InputError
from vo_core.frame import Frame

from .onnx_engine import OnnxNetworks, file_sha256, flow_decoder_feed, input_array, onnx_available

__all__ = ["DEFAULT_WEIGHTS", "ENGINES", "ROADS_WEIGHTS", "WEIGHTS_DIR", "GeometryProvider", "NetworkRunner", "image_to_tensor"]

PRECISIONS = ("fp32", "bf16")
#: Inference engines: ``torch`` (eager, channels-last), ``onnx`` (ONNX Runtime for DepthNet and
#: PoseNet, FlowNet stays in torch; :mod:`vo_app.frontends.onnx_engine` says why and what it buys),
#: ``onnx-int8`` (the same with DepthNet's and FlowNet's decoder's convolutions in int8, from calibration
#: ranges shipped beside the weights; :mod:`vo_app.frontends.onnx_int8`) or ``auto``: ``onnx-int8`` where the weights have
#: ranges for their input size, else ``onnx`` where it can run (CPU, fp32, onnxruntime installed, a
#: checkpoint file to key its cache), else ``torch``.
ENGINES = ("auto", "torch", "onnx", "onnx-int8")
ONNX_ENGINES = ("onnx", "onnx-int8")


def resolve_engine(engine: str, device: torch.device, precision: str, cacheable: bool,
                   int8_ready: bool = False) -> str:
    """The engine ``auto`` stands for here (other names unchanged, checked by the runner)."""
    if engine != "auto":
        return engine
    fits = device.type == "cpu" and precision == "fp32" and cacheable
    if not (fits and onnx_available()):
        return "torch"
    return "onnx-int8" if int8_ready else "onnx"

#: The folder of the shipped checkpoints, each with its model card.
WEIGHTS_DIR = Path(__file__).resolve().parents[1] / "weights"
#: The first shipped checkpoint (v1: 208×64, trained on synthetic drives and KITTI 00): ``hybrid``'s
#: default (``vo-run --frontend hybrid`` without ``--weights``) and ``vo-train --init default``'s.
DEFAULT_WEIGHTS = WEIGHTS_DIR / "default.pt"
#: v2 (416×128, trained on real roads with PoseNet's rotation-equivariance term): ``learned``'s default.
#: Each front end defaults to the checkpoint it measured best with (HybridFrontEnd, LearnedFrontEnd).
ROADS_WEIGHTS = WEIGHTS_DIR / "v2_416x128.pt"


def image_to_tensor(image: np.ndarray, size: tuple[int, int], device: torch.device) -> torch.Tensor:
    """H×W×3 BGR (or H×W gray) uint8 → ``1×3×h×w`` float RGB in [0, 1] at ``size = (w, h)``.

    ``INTER_AREA`` for the downscaling: it averages, so it does not alias fine texture into the
    networks' input. Resized before the colour conversion: a gray frame is averaged once, not three
    times (the same tensor; 2.1 → 1.2 ms a KITTI frame).
    """
    if (image.shape[1], image.shape[0]) != tuple(size):
        image = cv2.resize(image, tuple(size), interpolation=cv2.INTER_AREA)
    rgb = cv2.cvtColor(image, cv2.COLOR_GRAY2RGB if image.ndim == 2 else cv2.COLOR_BGR2RGB)
    t = torch.from_numpy(rgb).to(device).permute(2, 0, 1)[None].float()
    return t / 255.0


class GeometryProvider(ABC):
    """Depth, pose and flow for frames, at one working resolution; poses follow :mod:`vo_core.pose`.

    Depths are in the provider's units (the network's: a monocular network knows metric scale only
    as well as its training taught it); PoseNet translations are in the units of the depth of the
    pair's first (target) frame, as self-supervised training ties them.
    """

    name = "provider"

    def reset(self) -> None:
        """Forget cached per-frame results (a new sequence starts)."""

    @abstractmethod
    def camera(self, frame: Frame) -> Camera:
        """Intrinsics at the working resolution for ``frame``."""

    @abstractmethod
    def depth(self, frame: Frame) -> np.ndarray:
        """H×W float32 depth of ``frame`` (working resolution); NaN where there is no measurement."""

    def depth_range(self) -> tuple[float, float]:
        """``(lo, hi)``: depths at or beyond these ends are not measurements (a clamp, the sky)."""
        return 0.0, float("inf")

    def prepare(self, frame: Frame) -> None:
        """Make what every network needs of ``frame`` now (its resized input), so that calls for it
        from two threads afterwards only read it."""

    @abstractmethod
    def pose_pair(self, a: Frame, b: Frame) -> np.ndarray:
        """4×4 ``T_a_b`` (camera b in camera a)."""

    @abstractmethod
    def pose_triplet(self, prev: Frame, cur: Frame, nxt: Frame) -> tuple[np.ndarray, np.ndarray]:
        """``(T_cur_prev, T_cur_next)``, each 4×4."""

    #: The finest PWC-Net pyramid level the flow is decoded to: 2 is the whole network; 3 stops one
    #: level earlier without the context network (a coarser flow for a fraction of the cost, for a
    #: caller that refines it, :meth:`jointgeo.nets.FlowNet.decode`). Providers without a network ignore it.
    flow_level: int = 2

    @abstractmethod
    def flow_pair(self, a: Frame, b: Frame) -> tuple[np.ndarray, np.ndarray]:
        """``(flow a→b, flow b→a)``, each H×W×2 float32 (u, v) px at the working resolution."""

    def flow(self, a: Frame, b: Frame) -> np.ndarray:
        """Flow a→b alone (H×W×2 as in :meth:`flow_pair`); a network provider decodes one direction,
        half :meth:`flow_pair`'s cost."""
        return self.flow_pair(a, b)[0]

    def describe(self) -> dict:
        return {"provider": self.name}


class NetworkRunner(GeometryProvider):
    """Batch-1 inference of the three networks on one device, each frame's results computed once.

    Args:
        depth_net, pose_net, flow_net: :mod:`jointgeo` networks (put in eval mode here).
        input_size: ``(width, height)`` the networks run at (the checkpoint's training resolution).
        device: torch device name.
        metadata: the checkpoint's metadata (:func:`jointgeo.checkpoint.load_networks`); its path,
            architecture, stage and iteration are reported in the run summary.
        precision: ``"fp32"``, or ``"bf16"``: autocast to bfloat16, a speed option for CPUs with
            AMX/AVX-512-BF16 and for GPUs (see ``benchmarks/bench_learned.py`` for what it buys and
            costs in accuracy).
        threads: torch's intra-op threads for the whole process (None: leave torch's default, one
            per core). On a shared, oversubscribed CPU one thread is several times faster than
            threads that wait for each other.
        cache_frames: how many recent frames keep their input tensor, depth and flow features
            (a triplet needs 3; the frames a read-ahead thread has prepared, up to 5, come on top;
            the depth of a frame is never computed twice while cached).
        engine: ``"torch"``, ``"onnx"`` or ``"auto"`` (:data:`ENGINES`, :func:`resolve_engine`); ``onnx``
            runs on the CPU in fp32 only.
        engine_key: names the weights in the ONNX cache (the checkpoint's sha256); None exports in
            memory on every construction.
        int8_ranges: the weights' int8 calibration ranges (:mod:`.onnx_int8`, read by
            :meth:`from_checkpoint` from beside the checkpoint): what ``onnx-int8`` needs and ``auto`` looks for.
    """

    name = "networks"

    def __init__(self, depth_net, pose_net, flow_net, input_size: tuple[int, int], device: str = "cpu",
                 metadata: dict | None = None, precision: str = "fp32", threads: int | None = None,
                 cache_frames: int = 8, engine: str = "torch", engine_key: str | None = None,
                 int8_ranges: dict | None = None):
        self.device = resolve_device(device)
        if threads is not None:
            if threads < 1:
                raise InputError(f"torch threads must be >= 1, got {threads}", "use e.g. 1, or leave it unset")
            torch.set_num_threads(int(threads))
        if precision not in PRECISIONS:
            raise InputError(f"unknown precision {precision!r}", f"choose one of: {', '.join(PRECISIONS)}")
        self.precision = precision
        self.input_size = (int(input_size[0]), int(input_size[1]))
        # channels_last: oneDNN's (and cuDNN's) preferred layout for convolutions.
        self.depth_net, self.pose_net, self.flow_net = (
            None if net is None else net.to(self.device, memory_format=torch.channels_last).eval()
            for net in (depth_net, pose_net, flow_net))
        self.metadata = dict(metadata or {})
        if engine not in ENGINES:
            raise InputError(f"unknown engine {engine!r}", f"choose one of: {', '.join(ENGINES)}")
        engine = resolve_engine(engine, self.device, precision, cacheable=engine_key is not None,
                                int8_ready=int8_ranges is not None)
        self.engine = engine
        self._onnx = None
        if engine in ONNX_ENGINES:
            if self.device.type != "cpu" or precision != "fp32":
                raise InputError(f"engine {engine} runs on the CPU in fp32 (asked: {self.device}, {precision})",
                                 "use engine: torch for a GPU or bf16")
            if engine == "onnx-int8" and int8_ranges is None:
                raise InputError("engine onnx-int8 needs int8 calibration ranges for these weights",
                                 "make them with python -m vo_app.cli.calibrate_int8 --weights W <frames>, or use engine: onnx")
            int8 = int8_ranges if engine == "onnx-int8" else None
            self._onnx = OnnxNetworks(self.depth_net, self.pose_net, self.input_size, engine_key, int8_ranges=int8,
                                      flow_net=self.flow_net if int8 is not None else None)
        self.cache_frames = int(cache_frames)
        self._cache: OrderedDict[int, dict] = OrderedDict()
        self._cache_lock = threading.Lock()
        self._checked_size: tuple[int, int] | None = None

    @classmethod
    def from_checkpoint(cls, path: str | Path | None = None, device: str = "cpu",
                        precision: str = "fp32", threads: int | None = None, engine: str = "auto",
                        default: str | Path | None = None) -> "NetworkRunner":
        """Load a ``vo-train`` checkpoint (``path``; else ``default``, else :data:`DEFAULT_WEIGHTS`);
        errors are one-line InputErrors."""
        default = Path(default) if default is not None else DEFAULT_WEIGHTS
        path = Path(path) if path is not None else default
        if not path.is_file():
            if path == default:
                raise InputError(f"no shipped weights at {path}",
                                 "train them with vo-train or pass --weights CHECKPOINT.pt")
            raise InputError(f"checkpoint not found: {path}", "check the --weights path")
        dev = resolve_device(device)
        depth_net, pose_net, flow_net, metadata = load_networks(path, dev)
        size = checkpoint_input_size(metadata, path)
        key, int8 = None, None
        if resolve_engine(engine, dev, precision, cacheable=True) in ONNX_ENGINES:
            key = file_sha256(path)
            int8 = shipped_int8_ranges(path, key, size, required=engine == "onnx-int8")
        return cls(depth_net, pose_net, flow_net, size, dev,
                   metadata={"path": str(path), **metadata}, precision=precision, threads=threads,
                   engine=engine, engine_key=key, int8_ranges=int8)

    # --- per-frame state -------------------------------------------------------------------------
    def reset(self) -> None:
        with self._cache_lock:
            self._cache.clear()

    def _entry(self, frame: Frame) -> dict:
        # Locked: a front end may call the networks from its read-ahead and depth threads too.
        with self._cache_lock:
            entry = self._cache.get(frame.index)
            if entry is None or entry["frame"] is not frame:
                self._check_size(frame)
                image = image_to_tensor(frame.image, self.input_size, self.device)
                entry = {"frame": frame, "image": image.contiguous(memory_format=torch.channels_last)}
                self._cache[frame.index] = entry
                while len(self._cache) > self.cache_frames:
                    self._cache.popitem(last=False)
            return entry

    def prepare(self, frame: Frame) -> None:
        entry = self._entry(frame)
        if self._onnx is not None:
            self._numpy(entry)

    @staticmethod
    def _numpy(entry: dict) -> np.ndarray:
        """The entry's input as the contiguous NCHW float32 array ONNX Runtime takes (made once)."""
        if "image_np" not in entry:
            entry["image_np"] = input_array(entry["image"])
        return entry["image_np"]

    def _check_size(self, frame: Frame) -> None:
        size = (frame.image.shape[1], frame.image.shape[0])
        if size == self._checked_size:
            return
        W, H = self.input_size
        if size[0] < W or size[1] < H:
            raise InputError(f"frames are {size[0]}x{size[1]}, smaller than the network input {W}x{H}",
                             "use a larger video/--resize, or --weights trained at a smaller resolution")
        self._checked_size = size

    def camera(self, frame: Frame) -> Camera:
        return frame.camera.rescaled(*self.input_size)

    def depth_range(self) -> tuple[float, float]:
        # DepthNet maps a sigmoid into [min_depth, max_depth]; near the ends it has saturated.
        cfg = getattr(self.depth_net, "config", None)
        return (cfg.min_depth, cfg.max_depth) if cfg is not None else super().depth_range()

    # --- the three networks ----------------------------------------------------------------------
    def _autocast(self):
        return torch.autocast(self.device.type, dtype=torch.bfloat16, enabled=self.precision == "bf16")

    @torch.inference_mode()
    def depth(self, frame: Frame) -> np.ndarray:
        entry = self._entry(frame)
        if "depth" not in entry and self._onnx is not None:
            entry["depth"] = self._onnx.depth(self._numpy(entry))[0][0, 0]
        if "depth" not in entry:
            with self._autocast():
                entry["depth"] = self.depth_net(entry["image"])[0][0, 0].float().cpu().numpy()
        return entry["depth"]

    @torch.inference_mode()
    def pose_pair(self, a: Frame, b: Frame) -> np.ndarray:
        if self._onnx is not None:
            return self._onnx.pose_pair(self._numpy(self._entry(a)), self._numpy(self._entry(b)))[0][0].astype(np.float64)
        with self._autocast():
            T = self.pose_net.pairwise(self._entry(a)["image"], self._entry(b)["image"])
        return T[0].double().cpu().numpy()

    @torch.inference_mode()
    def pose_triplet(self, prev: Frame, cur: Frame, nxt: Frame) -> tuple[np.ndarray, np.ndarray]:
        if self._onnx is not None:
            T_back, T_fwd = self._onnx.pose_triplet(*(self._numpy(self._entry(f)) for f in (prev, cur, nxt)))
            return T_back[0].astype(np.float64), T_fwd[0].astype(np.float64)
        with self._autocast():
            T_back, T_fwd = self.pose_net(self._entry(prev)["image"], self._entry(cur)["image"],
                                          self._entry(nxt)["image"])
        return T_back[0].double().cpu().numpy(), T_fwd[0].double().cpu().numpy()

    @torch.inference_mode()
    def flow_pair(self, a: Frame, b: Frame) -> tuple[np.ndarray, np.ndarray]:
        with self._autocast():
            return self._flow_pair(a, b)

    def _flow_pair(self, a: Frame, b: Frame) -> tuple[np.ndarray, np.ndarray]:
        # Both directions decode in one batch of 2.
        pyr_a, pyr_b = self._pyramid(a), self._pyramid(b)
        flow = self._int8_flows(pyr_a, pyr_b, both=True)
        if flow is None:
            flow = self._decode([torch.cat([pa, pb]) for pa, pb in zip(pyr_a, pyr_b)],
                                [torch.cat([pb, pa]) for pa, pb in zip(pyr_a, pyr_b)])
        return flow[0], flow[1]

    @torch.inference_mode()
    def flow(self, a: Frame, b: Frame) -> np.ndarray:
        pyr_a, pyr_b = self._pyramid(a), self._pyramid(b)
        flow = self._int8_flows(pyr_a, pyr_b, both=False)
        if flow is None:
            with self._autocast():
                flow = self._decode(pyr_a, pyr_b)
        return flow[0]

    def _int8_flows(self, pyr_a: list[torch.Tensor], pyr_b: list[torch.Tensor], both: bool) -> np.ndarray | None:
        """B×H×W×2 flows from FlowNet's int8 decoder (B = 2: a→b then b→a; 1: a→b), or None where it runs in
        torch (no int8 ranges, or decoded to a coarser level than the graph's)."""
        if self._onnx is None or self.flow_level != 2:
            return None
        decoder = self._onnx.flow_decoder if both else self._onnx.forward_flow_decoder
        if decoder is None:
            return None
        return np.ascontiguousarray(decoder(*flow_decoder_feed(pyr_a, pyr_b, both))[0].transpose(0, 2, 3, 1))

    def _pyramid(self, frame: Frame) -> list[torch.Tensor]:
        """FlowNet's feature pyramid of ``frame``, computed once and reused by the next pair."""
        entry = self._entry(frame)
        if "pyramid" not in entry:
            entry["pyramid"] = self.flow_net.features(entry["image"])
        return entry["pyramid"]

    def _decode(self, pyr_1: list[torch.Tensor], pyr_2: list[torch.Tensor]) -> np.ndarray:
        """B×H×W×2 float32 flows 1 → 2 at the working resolution."""
        W, H = self.input_size
        return self.flow_net.decode(pyr_1, pyr_2, (H, W), finest_level=self.flow_level)[0].permute(0, 2, 3, 1).float().cpu().numpy()

    def describe(self) -> dict:
        return {"provider": self.name, "device": str(self.device), "precision": self.precision, "engine": self.engine,
                "torch_threads": torch.get_num_threads(),
                "input_size": list(self.input_size),
                "checkpoint": {k: self.metadata.get(k) for k in ("path", "architecture", "stage", "iteration")
                               if self.metadata.get(k) is not None}}


def shipped_int8_ranges(weights: Path, weights_sha256: str, input_size: tuple[int, int], required: bool) -> dict | None:
    """The int8 calibration ranges shipped beside ``weights`` if they fit them at ``input_size``; where
    they are ``required`` (``engine: onnx-int8``), their absence or misfit is a one-line InputError."""
    from .onnx_int8 import ranges_fit, ranges_path, read_ranges

    path = ranges_path(weights)
    if not path.is_file() and not required:
        return None
    data = read_ranges(path)
    why = ranges_fit(data, weights_sha256, input_size)
    if why is None:
        return data
    if required:
        raise InputError(f"the int8 ranges {path} do not fit: {why}",
                         "make them again with python -m vo_app.cli.calibrate_int8, or use engine: onnx")
    return None


def checkpoint_input_size(metadata: dict, path: Path) -> tuple[int, int]:
    """``(width, height)`` the checkpoint was trained at (``metadata["architecture"]["input_size"]``,
    :func:`jointgeo.checkpoint.load_networks`)."""
    size = (metadata.get("architecture") or {}).get("input_size")
    try:
        width, height = (int(v) for v in size)
    except (TypeError, ValueError):
        width = height = 0
    if width < 8 or height < 8:
        raise InputError(f"checkpoint {path} does not say which input size its networks were trained at "
                         f"(architecture.input_size is {size!r})", "pass a checkpoint written by vo-train")
    return width, height
