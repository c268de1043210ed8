"""PWC-Net's cost volume in its two exact forms (``jointgeo.nets.correlation``), side by side in one process.

``python benchmarks/bench_cost_volume.py [--threads 1] [--reps 10] [--weights A.pt B.pt]``

Protocol: random features at the pyramid levels of the shipped networks' input sizes (levels 2-6 of
208×64 and 416×128, PWC-Net's channels), search range 4. Per level: torch eager forward (no gradient),
torch forward + backward (a training step's share) and ONNX Runtime (the op alone, exported with the
TorchScript exporter as FlowNet's decoder is). Then the whole FlowNet decoder of each checkpoint
(``onnx_engine._FlowDecoder``; batch 1: the forward flow hybrid asks for, batch 2: both directions) in
torch eager, in ONNX Runtime fp32 and with int8 convolutions (as ``engine: onnx-int8`` makes them, ranges
from the timed input: they set the values, not the speed), exported once with each form. Each figure is
the best of 5 rounds of ``--reps`` calls, the two forms' rounds interleaved (a shared machine only slows
a round, and a change of its load falls on both); ``ratio`` = per-displacement / blocked time (> 1: the
blocked form is faster); ``Δ`` the largest output difference between the forms.
"""

from __future__ import annotations

import argparse
import io
import sys
import time
import warnings
from pathlib import Path
from unittest import mock

import numpy as np
import torch

from jointgeo.nets import pwc_net
from jointgeo.nets.correlation import cost_volume_blocked, cost_volume_per_displacement
from vo_app.frontends.network_runner import DEFAULT_WEIGHTS, ROADS_WEIGHTS
from vo_app.frontends.onnx_engine import _FlowDecoder, export_bytes, flow_decoder_feed, flow_decoder_inputs
from vo_app.frontends.onnx_int8 import calibrate_graph, quantized_flow_decoder_bytes

FORMS = {"per-displacement": cost_volume_per_displacement, "blocked": cost_volume_blocked}


def paired_best_ms(fns: dict, reps: int, rounds: int = 5) -> dict:
    """Best ms per call of each function, their rounds interleaved so that a change of the machine's
    load falls on both forms alike."""
    for fn in fns.values():
        fn()
    best = dict.fromkeys(fns, float("inf"))
    for _ in range(rounds):
        for name, fn in fns.items():
            start = time.perf_counter()
            for _ in range(reps):
                fn()
            best[name] = min(best[name], (time.perf_counter() - start) / reps)
    return {name: 1e3 * t for name, t in best.items()}


def session(graph: bytes, threads: int):
    import onnxruntime as ort

    options = ort.SessionOptions()
    options.intra_op_num_threads, options.inter_op_num_threads, options.log_severity_level = threads, 1, 3
    s = ort.InferenceSession(graph, options, providers=["CPUExecutionProvider"])
    names = [i.name for i in s.get_inputs()]
    return lambda *arrays: s.run(None, dict(zip(names, arrays)))[0]


class _Volume(torch.nn.Module):
    def __init__(self, form):
        super().__init__()
        self.form = form

    def forward(self, f1, f2):
        return self.form(f1, f2)


class _FormDecoder(_FlowDecoder):
    """The runner's decoder graph with the cost volume pinned to one form while it runs (and is traced)."""

    def __init__(self, net, output_size, form):
        super().__init__(net, output_size)
        self.form = form

    def forward(self, *levels):
        with mock.patch.object(pwc_net, "cost_volume", self.form):
            return super().forward(*levels)


def export(module: torch.nn.Module, inputs: tuple) -> bytes:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return export_bytes(module, inputs, dynamo=False)


def level_rows(width: int, height: int, reps: int, threads: int) -> None:
    generator = torch.Generator().manual_seed(0)
    for level, channels in zip(range(2, 7), pwc_net.PYRAMID_CHANNELS[1:]):
        h, w = -(-height // 2 ** level), -(-width // 2 ** level)
        f1, f2 = (torch.randn(1, channels, h, w, generator=generator) for _ in range(2))
        grads = {name: (f1.clone().requires_grad_(), f2.clone().requires_grad_()) for name in FORMS}
        runs = {name: session(export(_Volume(form), (f1, f2)), threads) for name, form in FORMS.items()}
        arrays = (f1.numpy(), f2.numpy())
        with torch.inference_mode():
            outs = {name: form(f1, f2) for name, form in FORMS.items()}
            eager = paired_best_ms({name: (lambda form=form: form(f1, f2)) for name, form in FORMS.items()}, reps)
        train = paired_best_ms({name: (lambda form=form, ab=grads[name]: form(*ab).square().sum().backward())
                                for name, form in FORMS.items()}, max(1, reps // 3))
        ort_ms = paired_best_ms({name: (lambda run=run: run(*arrays)) for name, run in runs.items()}, reps)
        cells = {name: (eager[name], train[name], ort_ms[name]) for name in FORMS}
        delta = float((outs["blocked"] - outs["per-displacement"]).abs().max())
        p, q = cells["per-displacement"], cells["blocked"]
        print(f"  level {level} 1×{channels}×{h}×{w}: " + "   ".join(
            f"{what} {x:6.2f} / {y:6.2f} ms (ratio {x / y:4.2f})"
            for what, x, y in zip(("torch eager", "torch fwd+bwd", "ONNX Runtime"), p, q)) + f"   Δ {delta:.0e}",
            flush=True)


def int8_graph(fp32: bytes, feed: list[np.ndarray]) -> bytes:
    return quantized_flow_decoder_bytes(fp32, {"graphs": {"flow_decoder": calibrate_graph(fp32, [feed])}})


def decoder_rows(weights, reps: int, threads: int) -> None:
    from jointgeo.checkpoint import load_networks

    _, _, flow_net, meta = load_networks(weights, "cpu")
    W, H = meta["architecture"]["input_size"]
    generator = torch.Generator().manual_seed(0)
    with torch.inference_mode():
        pyramids = [flow_net.features(torch.rand(1, 3, H, W, generator=generator)) for _ in range(2)]
    for both in (False, True):
        arrays = flow_decoder_feed(*pyramids, both=both)
        tensors = [torch.from_numpy(a) for a in arrays]
        decoders, fp32, int8 = {}, {}, {}
        for name, form in FORMS.items():
            decoders[name] = _FormDecoder(flow_net, (H, W), form)
            graph = export(decoders[name], tuple(flow_decoder_inputs(flow_net, (W, H), both=both)))
            fp32[name], int8[name] = session(graph, threads), session(int8_graph(graph, arrays), threads)
        with torch.inference_mode():
            eager = paired_best_ms({name: (lambda d=d: d(*tensors)) for name, d in decoders.items()}, reps)
        outs = {name: run(*arrays) for name, run in fp32.items()}
        fp32_ms = paired_best_ms({name: (lambda run=run: run(*arrays)) for name, run in fp32.items()}, reps)
        int8_ms = paired_best_ms({name: (lambda run=run: run(*arrays)) for name, run in int8.items()}, reps)
        p, q = ((eager[name], fp32_ms[name], int8_ms[name]) for name in FORMS)
        delta = float(np.abs(outs["blocked"] - outs["per-displacement"]).max())
        print(f"  {Path(weights).name} {W}x{H} decoder batch {2 if both else 1}: " + "   ".join(
            f"{what} {x:6.1f} / {y:6.1f} ms (ratio {x / y:4.2f})"
            for what, x, y in zip(("torch eager", "ONNX Runtime", "int8"), p, q)) + f"   Δ fp32 flow {delta:.0e} px",
            flush=True)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--reps", type=int, default=10)
    parser.add_argument("--weights", nargs="+", default=[str(DEFAULT_WEIGHTS), str(ROADS_WEIGHTS)])
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    print(f"per-displacement / blocked, {args.threads} thread(s), best of 5 interleaved rounds of {args.reps} calls")
    for size in ((208, 64), (416, 128)):
        print(f"levels of {size[0]}x{size[1]}:")
        level_rows(*size, args.reps, args.threads)
    print("FlowNet's decoder:")
    for weights in args.weights:
        decoder_rows(weights, args.reps, args.threads)
    return 0


if __name__ == "__main__":
    sys.exit(main())
