"""Batch-1 latency and network-bound fps of learned's and hybrid's networks on a GPU, in one prepared run.

``python benchmarks/bench_gpu.py [--device cuda] [--sizes 208x64 416x128] [--reps 50]``

On a lent device machine (the ``device`` tool), from the repository root, nothing else needed (random
images, the shipped weights, torch alone for the timing)::

    python benchmarks/bench_gpu.py --device cuda --cpu-parity

Protocol: the shipped weights (``--weights``) resized to each ``--sizes`` input (the cost of networks trained at
that size; their outputs are not judged here), random images, batch 1. Per network and precision (fp32, and
bf16 autocast): the best of 3 rounds of ``--reps`` calls, each round closed by ``torch.cuda.synchronize`` so
that queued kernels are counted; the first calls (cuDNN's algorithm search) are warm-up and not timed. Work per
frame as the front ends do it: ``learned`` = DepthNet of the frame + PoseNet of its triplet (one pose a frame),
``hybrid`` = FlowNet both directions of the new pair (one pyramid per image, both cached in the runner: one new
pyramid a frame is counted as a whole pair here, an upper bound) + DepthNet; their fps is the networks'
bound (the geometry runs on the CPU beside them). ``--cpu-parity``: the largest output difference against
the same network on the CPU in fp32 (a device that computes something else shows it here).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import torch

DEFAULT_WEIGHTS = Path(__file__).resolve().parents[1] / "vo_app" / "weights" / "default.pt"


def synchronize(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def best_ms(fn, reps: int, device: torch.device) -> float:
    for _ in range(3):  # warm-up: cuDNN picks its algorithms on the first calls of a shape
        fn()
    synchronize(device)
    best = float("inf")
    for _ in range(3):
        start = time.perf_counter()
        for _ in range(reps):
            fn()
        synchronize(device)
        best = min(best, (time.perf_counter() - start) / reps)
    return 1e3 * best


def calls(depth_net, pose_net, flow_net, images):
    """The three networks' per-frame calls on ``images`` (three B×3×H×W frames)."""
    a, b, c = images
    return {"DepthNet": lambda: depth_net(b),
            "PoseNet": lambda: pose_net(a, b, c),
            "FlowNet": lambda: flow_net.bidirectional(a, b)}


def first_tensor(out) -> torch.Tensor:
    while isinstance(out, (tuple, list, dict)):
        out = next(iter(out.values())) if isinstance(out, dict) else out[0]
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--device", default="cuda")
    p.add_argument("--weights", type=Path, default=DEFAULT_WEIGHTS)
    p.add_argument("--sizes", nargs="+", default=["208x64", "416x128"], help="network input sizes WxH")
    p.add_argument("--reps", type=int, default=50)
    p.add_argument("--threads", type=int, default=1, help="torch CPU threads (the CPU parity runs)")
    p.add_argument("--cpu-parity", action="store_true", help="also the largest difference to the CPU's fp32 outputs")
    args = p.parse_args(argv)
    from jointgeo.checkpoint import load_networks

    torch.set_num_threads(args.threads)
    device = torch.device(args.device)
    if device.type == "cuda" and not torch.cuda.is_available():
        print("bench_gpu: torch sees no CUDA device; run it on a GPU machine, or pass --device cpu", file=sys.stderr)
        return 2
    nets = [n.eval() for n in load_networks(args.weights, device)[:3]]
    cpu_nets = [n.eval() for n in load_networks(args.weights, "cpu")[:3]] if args.cpu_parity else None
    name = torch.cuda.get_device_name(device) if device.type == "cuda" else "cpu"
    print(f"{args.weights.name} on {name} (torch {torch.__version__}), batch 1, best of 3 x {args.reps} calls, "
          f"synchronised; ms per call")
    for size in args.sizes:
        W, H = (int(v) for v in size.lower().split("x"))
        generator = torch.Generator().manual_seed(0)
        images_cpu = [torch.rand(1, 3, H, W, generator=generator) for _ in range(3)]
        images = [x.to(device) for x in images_cpu]
        row = {}
        for precision in ("fp32", "bf16"):
            autocast = torch.autocast(device.type, dtype=torch.bfloat16, enabled=precision == "bf16")
            with torch.inference_mode(), autocast:
                for net_name, fn in calls(*nets, images).items():
                    row[net_name, precision] = best_ms(fn, args.reps, device)
        for precision in ("fp32", "bf16"):
            d, pz, f = (row[n, precision] for n in ("DepthNet", "PoseNet", "FlowNet"))
            learned, hybrid = d + pz, f + d
            print(f"  {W}x{H} {precision}: DepthNet {d:7.2f}  PoseNet {pz:7.2f}  FlowNet (both directions) {f:7.2f}"
                  f"  | learned {learned:7.2f} ms = {1e3 / learned:6.0f} fps, hybrid {hybrid:7.2f} ms = "
                  f"{1e3 / hybrid:6.0f} fps (networks' bound)", flush=True)
        if cpu_nets is not None:
            with torch.inference_mode():
                gpu_calls, cpu_calls = calls(*nets, images), calls(*cpu_nets, images_cpu)
                diffs = {n: float((first_tensor(gpu_calls[n]()).float().cpu() - first_tensor(cpu_calls[n]())).abs().max())
                         for n in gpu_calls}
            print(f"  {W}x{H} fp32 max |{device.type} - cpu|: " + "  ".join(f"{n} {v:.1e}" for n, v in diffs.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
