"""Frames per second of the ``learned`` and ``hybrid`` front ends, with where the time goes.

Protocol: the synthetic drive rendered at 416×128 beforehand (rendering is not timed); the networks
of ``--weights`` at its input size (default: random-init ``--model`` networks at ``--input-size``,
whose cost is that of trained ones —
but with random flow ``hybrid`` always falls back to PoseNet and skips its geometry, so the geometry
is timed on an oracle run with ground-truth flow and depth and counted in place of the fallback's
PoseNet); batch 1,
``torch.inference_mode``, channels_last, at the checkpoint's input resolution. Each configuration runs
the whole sequence ``--repeats`` times and the fastest repeat is reported (on a shared CPU the
minimum is the better estimate of the uncontended cost): ms/frame is the mean step time over all
frames (a throughput: with ``depth_every`` only some frames pay for DepthNet), fps = 1000 / that; the
per-part times (DepthNet, PoseNet, FlowNet, and the rest, the front end's own geometry) are means per
frame too. The machine's load average is printed: on a shared CPU the numbers move with it.

    python benchmarks/bench_learned.py                          # CPU, fp32 and bf16, 1 thread
    python benchmarks/bench_learned.py --threads 0 --precisions fp32   # torch's default threads
    python benchmarks/bench_learned.py --input-size 208x64 --precisions fp32   # smaller networks input
    python benchmarks/bench_learned.py --device cuda --weights vo_app/weights/default.pt
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from collections import defaultdict

import numpy as np
import torch
from tqdm import tqdm

import jointgeo
from vo_core.errors import InputError
from vo_app.frontends.hybrid import HybridFrontEnd
from vo_app.frontends.learned import LearnedFrontEnd
from vo_app.frontends.network_runner import GeometryProvider, NetworkRunner
from vo_app.testing.oracle import OracleProvider
from vo_core.sources.base import SourceOptions
from vo_core.sources.synthetic import SyntheticSource
from vo_core.synthetic import SyntheticConfig


class TimedProvider(GeometryProvider):
    """Delegates to a provider and records the seconds of each call (CUDA synchronised)."""

    def __init__(self, inner: GeometryProvider, device: torch.device):
        self.inner, self.device = inner, device
        self.name = inner.name
        self.times: dict[str, list[float]] = defaultdict(list)

    def _timed(self, what, fn, *args):
        t0 = time.perf_counter()
        out = fn(*args)
        if self.device.type == "cuda":
            torch.cuda.synchronize(self.device)
        self.times[what].append(time.perf_counter() - t0)
        return out

    def reset(self):
        self.inner.reset()

    def camera(self, frame):
        return self.inner.camera(frame)

    def depth(self, frame):
        return self._timed("depth", self.inner.depth, frame)

    def pose_pair(self, a, b):
        return self._timed("pose", self.inner.pose_pair, a, b)

    def pose_triplet(self, prev, cur, nxt):
        return self._timed("pose", self.inner.pose_triplet, prev, cur, nxt)

    def flow_pair(self, a, b):
        return self._timed("flow", self.inner.flow_pair, a, b)

    def describe(self):
        return self.inner.describe()


def _per_frame_ms(result, timed: TimedProvider, n_frames: int) -> dict:
    steps = [s.diagnostics["seconds"] for s in result.steps]
    out = {"step": 1000 * statistics.mean(steps)}
    for what, ts in timed.times.items():
        out[what] = 1000 * sum(ts) / n_frames  # per frame, also when not every frame calls it
    out["geometry"] = max(out["step"] - sum(v for k, v in out.items() if k != "step"), 0.0)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--weights", default=None, help="checkpoint (default: random-init --model networks)")
    ap.add_argument("--model", default="lite", help="model preset for random-init networks")
    ap.add_argument("--input-size", default="416x128",
                    help="WxH the random-init networks run at (a checkpoint brings its own)")
    ap.add_argument("--frames", type=int, default=12)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--threads", type=int, default=1, help="torch threads (0: torch's default)")
    ap.add_argument("--precisions", nargs="+", default=["fp32", "bf16"])
    args = ap.parse_args(argv)
    try:
        return _run(args)
    except InputError as err:
        print(f"bench_learned: error: {err}", file=sys.stderr)
        return 2


def _run(args) -> int:
    if args.threads:
        torch.set_num_threads(args.threads)
    frames = list(SyntheticSource(SyntheticConfig(num_frames=args.frames), SourceOptions(resize=(416, 128))))
    configs = [("learned", LearnedFrontEnd, {}), ("learned", LearnedFrontEnd, {"depth_every": 4}),
               ("learned", LearnedFrontEnd, {"mode": "pairwise"}), ("hybrid", HybridFrontEnd, {})]
    # The hybrid geometry on exact flow/depth (what a trained FlowNet makes it do on every frame), at
    # the networks' input size, where the front end's geometry runs.
    net_size = _runner(args, "fp32").input_size
    gt_frames = list(SyntheticSource(SyntheticConfig(num_frames=args.frames), SourceOptions(resize=net_size)))
    geo = [s.diagnostics["seconds"] for s in HybridFrontEnd(provider=OracleProvider()).run(gt_frames).steps]
    hybrid_geometry_ms = 1000 * statistics.mean(geo)
    print(f"# torch {torch.__version__}, device {args.device}, threads {torch.get_num_threads()}, "
          f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs, {args.frames} frames 416x128, "
          f"networks: {args.weights or 'random-init ' + args.model} at {net_size[0]}x{net_size[1]}")
    print(f"# hybrid geometry on ground-truth flow (FB check, bucketing, E, triangulation, scale): "
          f"{hybrid_geometry_ms:.1f} ms/frame")
    print(f"{'front end':34s} {'prec':5s} {'ms/frame':>9s} {'fps':>6s}  {'depth':>6s} {'pose':>6s} {'flow':>6s} {'geom':>6s}")
    bar = tqdm(total=len(configs) * len(args.precisions) * args.repeats, file=sys.stderr, desc="bench")
    runners = {}
    for precision in args.precisions:
        runners[precision] = runner = _runner(args, precision)
        for name, cls, opts in configs:
            best = None
            for _ in range(args.repeats):
                timed = TimedProvider(runner, runner.device)
                result = cls(provider=timed, **opts).run(frames)
                ms = _per_frame_ms(result, timed, len(frames))
                if name == "hybrid" and result.notes["fallback_frames"] == len(frames) - 1:
                    # Random flow: every frame fell back to PoseNet. Count what a working FlowNet
                    # costs instead: the geometry of the oracle run, and no PoseNet.
                    ms["geometry"], ms["pose"] = hybrid_geometry_ms, 0.0
                    ms["step"] = sum(v for k, v in ms.items() if k != "step")
                best = ms if best is None or ms["step"] < best["step"] else best
                bar.update(1)
            label = name + "".join(f" {k}={v}" for k, v in opts.items())
            bar.write(f"{label:34s} {precision:5s} {best['step']:9.1f} {1000 / best['step']:6.1f}  "
                      f"{best.get('depth', 0):6.1f} {best.get('pose', 0):6.1f} {best.get('flow', 0):6.1f} "
                      f"{best['geometry']:6.1f}")
    bar.close()
    if {"fp32", "bf16"} <= set(runners):
        # What bf16 costs: its outputs against fp32's on the same frames.
        a, b = frames[0], frames[1]
        d32, d16 = runners["fp32"].depth(a), runners["bf16"].depth(a)
        f32, f16 = runners["fp32"].flow_pair(a, b)[0], runners["bf16"].flow_pair(a, b)[0]
        rel = abs(d16 - d32) / d32
        epe = ((f16 - f32) ** 2).sum(-1) ** 0.5
        print(f"# bf16 vs fp32 on frame 0: depth |rel. diff| median {float(np.median(rel)):.4f}, "
              f"max {float(rel.max()):.4f}; flow 0->1 |diff| mean {float(epe.mean()):.3f} px, "
              f"max {float(epe.max()):.3f} px")
    return 0


def _runner(args, precision: str) -> NetworkRunner:
    if args.weights:
        return NetworkRunner.from_checkpoint(args.weights, args.device, precision)
    torch.manual_seed(0)
    nets = jointgeo.build_networks(args.model)
    size = tuple(int(v) for v in args.input_size.lower().split("x"))
    return NetworkRunner(nets["depth"], nets["pose"], nets["flow"], size, args.device, precision=precision)


if __name__ == "__main__":
    sys.exit(main())
