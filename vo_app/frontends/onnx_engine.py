"""ONNX Runtime inference: DepthNet and PoseNet (``engine: onnx``), FlowNet's decoder too (``onnx-int8``).

Why: measured on this 2-core CPU, one thread, the shipped networks at 208×64
(``benchmarks/bench_inference.py``, machine nearly idle): DepthNet 26.3 ms in ONNX Runtime vs 36.5 ms
in PyTorch eager with channels-last (44.9 ms contiguous), PoseNet's triplet 2.4 vs 5.8 ms, outputs equal
to 4e-7. FlowNet runs in torch in fp32: in ONNX Runtime the whole bidirectional network measured 56.7
ms vs 62.0 ms in torch (an earlier run on the loaded machine had it slower, 103 vs 64 ms), and on an AMD
EPYC (AVX-512) the decoder alone ran 25.0 ms against torch's 25.6 (the pyramid 0.7 vs 1.6 ms): its cost
is the estimators' convolutions, which both engines run at the same speed in fp32. In int8 (``engine:
onnx-int8``, :mod:`.onnx_int8`) ONNX Runtime runs the decoder 2.3× faster than torch, so there it is
exported: as its own graph (both directions in one batch of 2), since the runner computes each
frame's feature pyramid once, in torch, and reuses it for the next pair.

The graphs are exported once per checkpoint and input size with ``torch.onnx.export`` (the dynamo
exporter: PoseNet's adaptive pooling to a grid that does not divide the feature map is beyond the
TorchScript one, which :func:`fp32_graph` uses for FlowNet's decoder only) and cached under ``$MONOVO_CACHE_DIR`` (default ``~/.cache/monovo``)
``/onnx/<checkpoint sha256>-<W>x<H>-<net>.onnx``; a later run loads them in well under a second.
"""

from __future__ import annotations

import hashlib
import io
import logging
import os
import sys
import threading
import warnings
from pathlib import Path
from typing import Callable

import numpy as np
import torch

from vo_core.atomic import atomic_write_bytes
from vo_core.errors import InputError

__all__ = ["OnnxNetworks", "onnx_available", "cache_dir", "depth_graph", "flow_decoder_graph", "flow_decoder_feed",
           "flow_decoder_inputs", "input_array"]

OPSET = 18


def onnx_available() -> bool:
    try:
        import onnxruntime  # noqa: F401
    except ImportError:
        return False
    return True


def cache_dir() -> Path:
    return Path(os.environ.get("MONOVO_CACHE_DIR") or Path.home() / ".cache" / "monovo") / "onnx"


def file_sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


class _Depth(torch.nn.Module):
    """``image 1×3×H×W`` → the finest depth ``1×1×H×W`` (what the front ends use)."""

    def __init__(self, net):
        super().__init__()
        self.net = net

    def forward(self, image):
        return self.net(image)[0]


class _FlowDecoder(torch.nn.Module):
    """FlowNet's decoder of a batch of B (2: both directions of a pair, 1: the forward one), each graph
    traced at one B: the two pyramids' levels 2-6 (5 tensors each, ``B×C_l×h_l×w_l``; level 1 is not
    read) → the refined flow ``B×2×H×W`` at ``output_size``."""

    def __init__(self, net, output_size: tuple[int, int]):
        super().__init__()
        self.net, self.output_size = net, tuple(output_size)

    def forward(self, *levels):
        first, second = list(levels[:5]), list(levels[5:])
        # decode() indexes pyramid level l at l - 1; level 1's slot is never read
        return self.net.decode(first[:1] + first, second[:1] + second, self.output_size, finest_level=2)[0]


def input_array(tensor: torch.Tensor) -> np.ndarray:
    """A tensor as the contiguous NCHW float32 array ONNX Runtime takes (channels-last ones included)."""
    return np.ascontiguousarray(tensor.float().cpu().numpy())


def flow_decoder_feed(pyramid_a: list[torch.Tensor], pyramid_b: list[torch.Tensor], both: bool = True) -> list[np.ndarray]:
    """:class:`_FlowDecoder`'s inputs for the pair (a, b), from the two frames' pyramids (``FlowNet.features``,
    one image each): ``both`` directions, levels 2-6 of ``[a, b]`` then of ``[b, a]``; else the forward one,
    levels 2-6 of ``a`` then of ``b``."""
    levels = list(zip(pyramid_a[1:], pyramid_b[1:]))
    if not both:
        return [input_array(pa) for pa, _ in levels] + [input_array(pb) for _, pb in levels]
    return ([input_array(torch.cat([pa, pb])) for pa, pb in levels]
            + [input_array(torch.cat([pb, pa])) for pa, pb in levels])


def flow_decoder_inputs(flow_net, input_size: tuple[int, int], both: bool = True) -> list[torch.Tensor]:
    """Example inputs of :class:`_FlowDecoder` (the pyramids of two random images), for both directions
    (batch 2) or the forward one (batch 1)."""
    W, H = input_size
    with torch.no_grad():  # not inference_mode: the TorchScript exporter traces through autograd
        pyramid = flow_net.features(torch.rand(2, 3, H, W, generator=torch.Generator().manual_seed(0)))
    return [torch.from_numpy(a) for a in flow_decoder_feed([p[:1] for p in pyramid], [p[1:] for p in pyramid], both)]


class _PosePair(torch.nn.Module):
    """``(a, b)`` → ``T_a_b`` ``1×4×4`` (:meth:`PoseNet.pairwise`)."""

    def __init__(self, net):
        super().__init__()
        self.net = net

    def forward(self, img_a, img_b):
        return self.net.pairwise(img_a, img_b)


class _PoseTriplet(torch.nn.Module):
    """``(prev, cur, next)`` → ``(T_cur_prev, T_cur_next)``, each ``1×4×4`` (PoseNet's forward)."""

    def __init__(self, net):
        super().__init__()
        self.net = net

    def forward(self, prev, cur, nxt):
        return self.net(prev, cur, nxt)


def export_bytes(module: torch.nn.Module, inputs: tuple, dynamo: bool = True) -> bytes:
    """The ONNX graph of ``module`` traced at ``inputs`` (``dynamo=False``: the TorchScript exporter)."""
    # The exporter is chatty (progress lines, deprecation notes) and none of it is for our user.
    logging.disable(logging.WARNING)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            if not dynamo:
                buffer = io.BytesIO()
                torch.onnx.export(module.eval(), inputs, buffer, dynamo=False, opset_version=OPSET)
                return buffer.getvalue()
            program = torch.onnx.export(module.eval(), inputs, dynamo=True, opset_version=OPSET, verbose=False)
            return program.model_proto.SerializeToString()
    finally:
        logging.disable(logging.NOTSET)


def _export_to(module: torch.nn.Module, inputs: tuple, path: Path, dynamo: bool = True) -> None:
    # a concurrent run never reads a half-written graph
    atomic_write_bytes(path, export_bytes(module, inputs, dynamo))


class OnnxNetworks:
    """DepthNet and PoseNet as ONNX Runtime sessions at one input size.

    ``depth(image)``, ``pose_pair(a, b)``, ``pose_triplet(prev, cur, next)`` take NCHW float32 arrays
    (``NetworkRunner._numpy``) and return the list of the graph's outputs (``[1×1×H×W]``, ``[1×4×4]``,
    ``[1×4×4, 1×4×4]``), the torch networks' results.

    Args:
        depth_net, pose_net: the torch networks (eval mode), exported on first use.
        input_size: ``(width, height)``.
        key: identifies the weights in the cache (the checkpoint's sha256); None: no cache, export
            in memory (networks built in memory, tests).
        threads: ONNX Runtime intra-op threads (torch's current setting by default, so one
            ``--threads`` governs both engines).
        int8_ranges: a ranges file's content (:mod:`.onnx_int8`): DepthNet runs with int8
            convolutions made from them (``engine: onnx-int8``), and so does FlowNet's decoder
            (``flow_decoder(*levels)``, :class:`_FlowDecoder`'s inputs as arrays) where ``flow_net`` is
            given; None: fp32, FlowNet left to torch.
    """

    def __init__(self, depth_net, pose_net, input_size: tuple[int, int], key: str | None = None,
                 threads: int | None = None, int8_ranges: dict | None = None, flow_net=None):
        if not onnx_available():
            raise InputError("engine onnx needs the onnxruntime package, which is not installed",
                             "pip install onnxruntime, or use engine: torch")
        import onnxruntime as ort

        self._ort = ort
        self.input_size = (int(input_size[0]), int(input_size[1]))
        self.threads = int(threads or torch.get_num_threads())
        images = example_images(self.input_size, 3)
        self.int8_ranges = int8_ranges
        self.depth = None if depth_net is None else self._session(_Depth(depth_net), images[:1], key, "depth",
                                                                  int8=int8_ranges)
        self.pose_pair = None if pose_net is None else self._session(_PosePair(pose_net), images[:2], key, "pose2")
        self.pose_triplet = None if pose_net is None else self._session(_PoseTriplet(pose_net), images, key,
                                                                         "pose3")
        # FlowNet's decoder is made on first use: learned never asks for flow.
        self._key = key
        self._flow_net = flow_net if int8_ranges is not None and "flow_decoder" in int8_ranges["graphs"] else None
        self._flow_decoders: dict[str, Callable] = {}
        self._flow_lock = threading.Lock()

    @property
    def flow_decoder(self):
        """FlowNet's int8 decoder of both directions (``(*levels) → [2×2×H×W]``), or None where it runs in torch."""
        return self._decoder("flowdec")

    @property
    def forward_flow_decoder(self):
        """FlowNet's int8 decoder of the forward direction alone (``(*levels) → [1×2×H×W]``,
        ``flow_decoder_feed(..., both=False)``), or None where it runs in torch."""
        return self._decoder("flowdec1")

    def _decoder(self, net: str):
        if self._flow_net is None:
            return None
        with self._flow_lock:  # the read-ahead thread and the step may both ask first
            if net not in self._flow_decoders:
                W, H = self.input_size
                inputs = flow_decoder_inputs(self._flow_net, (W, H), both=net == "flowdec")
                self._flow_decoders[net] = self._session(_FlowDecoder(self._flow_net, (H, W)), inputs, self._key, net,
                                                         int8=self.int8_ranges)
        return self._flow_decoders[net]

    def _session(self, module, inputs: list, key, net: str, int8: dict | None = None):
        path, source = fp32_graph(module, inputs, key, net, self.input_size)
        if int8 is not None:
            path, source = self._int8_graph(path, source, key, net, int8)
        options = self._ort.SessionOptions()
        options.intra_op_num_threads = self.threads
        options.inter_op_num_threads = 1
        options.log_severity_level = 3
        try:
            session = self._ort.InferenceSession(source, options, providers=["CPUExecutionProvider"])
        except Exception as err:  # a truncated cache file from a killed export of an older version
            raise InputError(f"ONNX Runtime could not load {path} ({type(err).__name__})",
                             f"delete {path.parent} and run again (it is re-exported)") from None
        names = [i.name for i in session.get_inputs()]
        return lambda *arrays: session.run(None, dict(zip(names, arrays)))

    def _int8_graph(self, path: Path, source, key, net: str, int8: dict) -> tuple[Path, str | bytes]:
        """The int8 graph made from the fp32 one and the ranges, cached beside it."""
        from .onnx_int8 import quantized_depth_bytes, quantized_flow_decoder_bytes, ranges_digest

        graph, quantize = {"depth": ("depth", quantized_depth_bytes),
                           "flowdec": ("flow_decoder", quantized_flow_decoder_bytes),
                           "flowdec1": ("flow_decoder", quantized_flow_decoder_bytes)}[net]
        fp32 = graph_bytes(source)
        if key is None:
            return path, quantize(fp32, int8)
        out = path.with_name(path.name.replace(f"-{net}-", f"-{net}-int8-{ranges_digest(int8, graph)}-"))
        if not out.is_file():
            atomic_write_bytes(out, quantize(fp32, int8))
        return out, str(out)


def example_images(input_size: tuple[int, int], n: int) -> list[torch.Tensor]:
    """``n`` distinct ``1×3×H×W`` example images to trace the graphs at (the same ones every time).

    Distinct: traced with one tensor passed twice, the exporter merged the two inputs into one, and
    PoseNet's graph then saw (a, a) for every pair (measured 4 % off)."""
    W, H = input_size
    generator = torch.Generator().manual_seed(0)
    return [torch.rand(1, 3, H, W, generator=generator) for _ in range(n)]


def graph_bytes(source: str | bytes) -> bytes:
    """The bytes of a graph :func:`fp32_graph` gave: its cache file's, or the in-memory export itself."""
    return source if isinstance(source, bytes) else Path(source).read_bytes()


def depth_graph(depth_net, input_size: tuple[int, int], key: str | None) -> bytes:
    """DepthNet's fp32 graph at ``input_size`` as the engine runs it (from the cache where ``key``)."""
    _, source = fp32_graph(_Depth(depth_net), example_images(input_size, 1), key, "depth", input_size)
    return graph_bytes(source)


def flow_decoder_graph(flow_net, input_size: tuple[int, int], key: str | None) -> bytes:
    """FlowNet's fp32 decoder graph at ``input_size`` (:class:`_FlowDecoder`), from the cache where ``key``."""
    W, H = input_size
    _, source = fp32_graph(_FlowDecoder(flow_net, (H, W)), flow_decoder_inputs(flow_net, input_size), key, "flowdec",
                           input_size)
    return graph_bytes(source)


def fp32_graph(module, inputs: list, key, net: str, input_size: tuple[int, int]) -> tuple[Path, str | bytes]:
    """The fp32 graph: its cache file's path and name, or (no key) ``<memory>`` and its bytes.

    FlowNet's decoder goes through the TorchScript exporter: the dynamo one took 62 s over its 405
    cost-volume products, TorchScript 5 s, the same outputs (to 2e-6); the others need dynamo (PoseNet's
    adaptive pooling), and DepthNet's int8 recipe reads the module scopes only dynamo records."""
    W, H = input_size
    dynamo = not net.startswith("flowdec")
    if key is None:
        return Path("<memory>"), export_bytes(module, tuple(inputs), dynamo)
    path = cache_dir() / f"{key[:16]}-{W}x{H}-{net}-opset{OPSET}-torch{torch.__version__}-v4.onnx"
    if not path.is_file():
        # Library code, but a silent 10-20 s pause on a first run would look like a hang.
        print(f"monovo: exporting {net} to ONNX once for these weights (cached in {path.parent})",
              file=sys.stderr, flush=True)
        _export_to(module, tuple(inputs), path, dynamo)
    return path, str(path)
