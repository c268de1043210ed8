"""Speed of every online front end on real KITTI frames, per stage, against the naive floor.

``python benchmarks/bench_frontends.py [--frames 151] [--frontends orb klt learned hybrid learned:engine=onnx]``

Protocol: KITTI 00 frames 0-150 from ``shared/data/kitti00_f000-150_gray`` (left gray camera) at
full resolution 1241×376, read through the project's image-folder source. Decoding is timed once on
its own (ms per frame) and done before the clock starts, so each front end's figure is its own work.
In the same process, on the same frames:

* **floor** — :func:`naive_floor.naive_orb_odometry`, the 30-line frame-to-frame ORB + 5-point
  RANSAC that anyone writes first; every front end's fps is also printed as a ratio to it, which is
  what a shared machine keeps stable;
* each front end (registry name with optional ``key=value`` overrides after a colon): fps as the best
  of ``--repeats`` passes (other processes only ever make a pass slower; the median beside it), then
  one more pass under :class:`stage_profiler.StageProfiler` for the milliseconds per frame of each
  stage (resize, features, matching, tracking, flownet, depthnet, posenet, ransac, triangulation,
  scale, and the Python bookkeeping that remains); ATE (Sim(3) Umeyama, metres) and lost frames of
  that pass, so that an optimisation that costs accuracy shows up beside its speed.

Threads: ``--threads`` (default :func:`vo_core.threads.configure_threads`'s rule), printed in the
header. ``--device cuda`` runs the network front ends on a GPU.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import yaml

from naive_floor import naive_orb_odometry
from stage_profiler import StageProfiler

from eval.alignment import fit_alignment
from vo_core.errors import InputError
from vo_app.registry import frontend_class, frontend_names
from vo_core.sources.base import SourceOptions
from vo_core.sources.images import ImageFolderSource
from vo_core.threads import configure_threads

CLIP = "kitti00_f000-150_gray"
NETWORK_FRONTENDS = ("learned", "hybrid")


def default_data_dir() -> Path:
    """``$MONOVO_SHARED_DATA`` or ``shared/data`` beside the checkout (as the tests)."""
    return Path(os.environ.get("MONOVO_SHARED_DATA", Path(__file__).resolve().parents[2] / "shared" / "data"))


def load_frames(data: Path, frames: int) -> tuple[list, float]:
    """The clip's first ``frames`` frames and the decode time in ms per frame."""
    source = ImageFolderSource(data / CLIP, options=SourceOptions(max_frames=frames))
    start = time.perf_counter()
    decoded = list(source)
    return decoded, 1e3 * (time.perf_counter() - start) / len(decoded)


def parse_spec(text: str) -> tuple[str, dict]:
    """``"hybrid:lk_levels=3,engine=onnx"`` → ``("hybrid", {"lk_levels": 3, "engine": "onnx"})``."""
    name, _, rest = text.partition(":")
    options = {}
    for item in filter(None, rest.split(",")):
        key, _, value = item.partition("=")
        options[key] = yaml.safe_load(value)
    return name, options


def ate_m(result, frames: list) -> float:
    gt = {f.index: f.T_world_cam for f in frames if f.T_world_cam is not None}
    pairs = [(gt[s.index], s.T_world_cam) for s in result.steps if s.index in gt]
    if len(pairs) < 3:
        return float("nan")
    p_gt, p_est = (np.stack(p)[:, :3, 3] for p in zip(*pairs))
    a = fit_alignment(p_gt, p_est, "7dof")
    aligned = a.scale * p_est @ a.rotation.T + a.translation
    return float(np.sqrt(np.mean(np.sum((aligned - p_gt) ** 2, axis=1))))


def time_floor(frames: list, repeats: int) -> float:
    grays = [f.gray for f in frames]
    K = frames[0].camera.K
    seconds = []
    for _ in range(repeats):
        start = time.perf_counter()
        naive_orb_odometry(grays, K)
        seconds.append(time.perf_counter() - start)
    return len(frames) / min(seconds)


def bench_frontend(name: str, options: dict, frames: list, repeats: int) -> dict:
    cls = frontend_class(name)
    seconds = []
    for _ in range(repeats):
        frontend = cls(**options)
        start = time.perf_counter()
        frontend.run(frames)
        seconds.append(time.perf_counter() - start)
    frontend = cls(**options)
    with StageProfiler() as prof:
        start = time.perf_counter()
        result = frontend.run(frames)
        profiled_s = time.perf_counter() - start
    return {"fps": len(frames) / min(seconds), "fps_median": len(frames) / statistics.median(seconds),
            "stages": prof.breakdown(profiled_s, len(frames)), "ate": ate_m(result, frames),
            "lost": len(result.tracking_lost_frames)}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--frames", type=int, default=151, help="frames of KITTI 00 (≤ 151)")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--frontends", nargs="+", default=None,
                   help="registry names with optional :key=value overrides (default: every online front end)")
    p.add_argument("--threads", type=int, default=0, help="torch/OpenCV threads (0: the vo_core.threads rule)")
    p.add_argument("--device", default=None, help="torch device for learned/hybrid (default: their config's)")
    p.add_argument("--data", type=Path, default=None, help="shared data folder (default ../shared/data)")
    args = p.parse_args(argv)
    data = args.data or default_data_dir()
    if not (data / CLIP).is_dir():
        print(f"bench_frontends: {data / CLIP} not found; pass --data or set MONOVO_SHARED_DATA", file=sys.stderr)
        return 2
    threads = configure_threads(args.threads)
    specs = args.frontends or [n for n in frontend_names() if frontend_class(n).online]

    frames, decode_ms = load_frames(data, args.frames)
    w, h = frames[0].camera.width, frames[0].camera.height
    floor_fps = time_floor(frames, args.repeats)
    print(f"KITTI 00 frames 0-{len(frames) - 1} at {w}x{h}; {os.cpu_count()} cores, {threads} thread(s), "
          f"OpenCV {cv2.__version__}; best (median) of {args.repeats} passes; ms/frame per stage from one "
          f"profiled pass; ATE Sim(3) [m]")
    print(f"decode (PNG, not in the front ends' time): {decode_ms:.1f} ms/frame")
    print(f"  {'floor (naive ORB, f2f)':30s} {floor_fps:6.1f} fps          1.00x floor")
    for spec in specs:
        name, options = parse_spec(spec)
        if args.device is not None and name in NETWORK_FRONTENDS:
            options.setdefault("device", args.device)
        try:
            row = bench_frontend(name, options, frames, args.repeats)
        except InputError as err:
            print(f"  {spec:30s} unavailable: {err}")
            continue
        stages = "  ".join(f"{s} {v:.1f}" for s, v in row["stages"].items())
        print(f"  {spec:30s} {row['fps']:6.1f} fps ({row['fps_median']:5.1f})  {row['fps'] / floor_fps:4.2f}x floor"
              f"  ATE {row['ate']:.3f}  lost {row['lost']}")
        print(f"  {'':30s} ms/frame: {stages}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
