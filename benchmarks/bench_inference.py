"""Batch-1 latency of each network under each inference engine (``python benchmarks/bench_inference.py``).

Protocol: the shipped weights (or ``--weights``) at their input size, random images, one thread
(``--threads``); for DepthNet (the finest depth), PoseNet (a triplet) and FlowNet (both directions of a
pair, as the runner decodes them): torch eager (contiguous), torch eager channels-last (what the
runner does), bf16 autocast (a speed option only on CPUs with AMX / AVX-512-BF16), ``torch.compile``
(``--compile``, slow to build), and ONNX Runtime (``vo_app.frontends.onnx_engine``'s export). Each
figure is the best of 3 rounds of ``--reps`` calls (a shared machine only ever slows a round); the
largest absolute output difference to eager is printed beside it. Dynamic int8 quantisation is not
measured: it covers only Linear layers, and these networks are convolutions.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np
import torch

from vo_app.frontends.network_runner import DEFAULT_WEIGHTS
from vo_app.frontends.onnx_engine import _Depth, _PoseTriplet, export_bytes, onnx_available


class _FlowBoth(torch.nn.Module):
    """``(a, b)`` → the finest flows ``a→b`` and ``b→a`` (``2×2×H×W``), one pyramid per image."""

    def __init__(self, net):
        super().__init__()
        self.net = net

    def forward(self, img_a, img_b):
        fwd, bwd = self.net.bidirectional(img_a, img_b)
        return torch.cat([fwd[0], bwd[0]])


def best_ms(fn, reps: int) -> float:
    fn()
    best = float("inf")
    for _ in range(3):
        start = time.perf_counter()
        for _ in range(reps):
            fn()
        best = min(best, (time.perf_counter() - start) / reps)
    return 1e3 * best


def first(out) -> torch.Tensor:
    return out[0] if isinstance(out, (tuple, list)) else out


def bench(name: str, module: torch.nn.Module, inputs: list[torch.Tensor], reps: int, compile_: bool) -> str:
    module.eval()
    cells = []
    with torch.inference_mode():
        ref = first(module(*inputs)).float()
        cells.append(("eager", best_ms(lambda: module(*inputs), reps), 0.0))
        cl_module = module.to(memory_format=torch.channels_last)
        cl_inputs = [x.contiguous(memory_format=torch.channels_last) for x in inputs]
        cells.append(("channels-last", best_ms(lambda: cl_module(*cl_inputs), reps),
                      float((first(cl_module(*cl_inputs)) - ref).abs().max())))

        def bf16():
            with torch.autocast("cpu", dtype=torch.bfloat16):
                return cl_module(*cl_inputs)
        cells.append(("bf16", best_ms(bf16, reps), float((first(bf16()).float() - ref).abs().max())))
    module = module.to(memory_format=torch.contiguous_format)
    if compile_:
        compiled = torch.compile(module)
        with torch.inference_mode():
            cells.append(("compile", best_ms(lambda: compiled(*inputs), reps),
                          float((first(compiled(*inputs)) - ref).abs().max())))
    if onnx_available():
        import onnxruntime as ort

        options = ort.SessionOptions()
        options.intra_op_num_threads, options.inter_op_num_threads = torch.get_num_threads(), 1
        session = ort.InferenceSession(export_bytes(module, tuple(inputs)), options,
                                       providers=["CPUExecutionProvider"])
        feed = {i.name: x.numpy() for i, x in zip(session.get_inputs(), inputs)}
        out = session.run(None, feed)[0]
        cells.append(("onnxruntime", best_ms(lambda: session.run(None, feed), reps),
                      float(np.abs(out - ref.numpy()).max())))
    return f"  {name:9s}" + "".join(f"  {k} {ms:6.1f} ms (Δ {d:.0e})" for k, ms, d in cells)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--weights", default=str(DEFAULT_WEIGHTS))
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--reps", type=int, default=10)
    p.add_argument("--compile", action="store_true", help="also time torch.compile (minutes to build)")
    args = p.parse_args(argv)
    torch.set_num_threads(args.threads)
    from jointgeo.checkpoint import load_networks

    depth_net, pose_net, flow_net, meta = load_networks(args.weights, "cpu")
    W, H = meta["architecture"]["input_size"]
    generator = torch.Generator().manual_seed(0)
    images = [torch.rand(1, 3, H, W, generator=generator) for _ in range(3)]  # distinct: see onnx_engine
    print(f"{args.weights} at {W}x{H}, {args.threads} thread(s), best of 3 x {args.reps} calls; "
          f"Δ = max |output − eager|")
    print(bench("DepthNet", _Depth(depth_net), images[:1], args.reps, args.compile), flush=True)
    print(bench("PoseNet", _PoseTriplet(pose_net), images, args.reps, args.compile), flush=True)
    print(bench("FlowNet", _FlowBoth(flow_net), images[:2], args.reps, args.compile), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
