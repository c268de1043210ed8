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
  of ``--repeats`` passes (other processes only ever make a pass slower; the median beside it; the
  passes of all rows and of the floor interleaved round by round), and the least CPU time a pass took
  per frame (every thread of the process: the work; it moves with the shared machine too, hybrid 62 ms
  a frame in one hour and 89 in a slower one, so compare it within a run as well), then one more pass under
  :class:`stage_profiler.StageProfiler` for the milliseconds per frame of each stage (resize, features, matching, tracking, flownet, depthnet, posenet, ransac, triangulation,
  scale, and the Python bookkeeping that remains; work in a front end's other threads, such as ORB
  detection or FlowNet in the read-ahead thread, counts in full, so where it overlaps the stages add up
  to more than the frame's time and the bookkeeping shows 0); ATE (Sim(3) Umeyama, metres) and lost frames of
  that pass, so that an optimisation that costs accuracy shows up beside its speed: each later row of
  a front end prints its ATE change against that front end's first row (list the unoptimised path
  first, e.g. ``learned:engine=torch learned``).

Threads: ``--threads`` for the networks and ``--opencv-threads`` for OpenCV (0: the policy of
:func:`vo_core.threads.configure_threads`, 1 and 2 on a 2-core machine), both printed in the header;
a row may set its own with the overrides ``network_threads=N`` / ``opencv_threads=N`` (the floor
keeps the header's), so that thread policies are compared in one run. ``--device cuda`` runs the
network front ends on a GPU. ``network_size=416x128`` runs the shipped networks at that input size
(the cost of networks trained at it; their ATE there means nothing, they were trained at 208×64).
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import sys
import time
from contextlib import contextmanager
from pathlib import Path

import cv2
import numpy as np
import torch

from method_spec import parse_spec
from naive_floor import naive_orb_odometry
from stage_profiler import StageProfiler

from eval.alignment import fit_alignment
from vo_core.errors import InputError
from jointgeo.checkpoint import load_networks
from vo_app.frontends.network_runner import DEFAULT_WEIGHTS, NetworkRunner
from vo_app.frontends.onnx_engine import file_sha256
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


def ate_m(result, frames: list) -> float:
    gt = {f.index: f.T_world_cam for f in frames if f.T_world_cam is not None}
    pairs = [(gt[s.index], s.T_world_cam) for s in result.steps if s.index in gt]
    if len(pairs) < 3:
        return float("nan")
    p_gt, p_est = (np.stack(p)[:, :3, 3] for p in zip(*pairs))
    a = fit_alignment(p_gt, p_est, "7dof")
    aligned = a.scale * p_est @ a.rotation.T + a.translation
    return float(np.sqrt(np.mean(np.sum((aligned - p_gt) ** 2, axis=1))))


def cpu_seconds() -> float:
    """CPU time of this process so far, every thread's (user + system)."""
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def timed(work) -> tuple[float, float]:
    """Wall and CPU seconds of calling ``work()``."""
    wall, cpu = time.perf_counter(), cpu_seconds()
    work()
    return time.perf_counter() - wall, cpu_seconds() - cpu


def floor_pass(frames: list) -> tuple[float, float]:
    """Wall and CPU seconds of one pass of the naive floor."""
    grays = [f.gray for f in frames]
    return timed(lambda: naive_orb_odometry(grays, frames[0].camera.K))


@contextmanager
def row_threads(options: dict):
    """The row's own ``network_threads`` / ``opencv_threads`` (taken out of ``options``) while it runs."""
    threads = (options.pop("network_threads", None), options.pop("opencv_threads", None))
    before = (torch.get_num_threads(), cv2.getNumThreads())
    try:
        if threads[0]:
            torch.set_num_threads(int(threads[0]))
        if threads[1]:
            cv2.setNumThreads(int(threads[1]))
        yield options
    finally:
        torch.set_num_threads(before[0])
        cv2.setNumThreads(before[1])


def sized_runner(size: str, opts: dict) -> NetworkRunner:
    """The row's networks (``weights``, default the shipped ones) run at ``size`` (``"416x128"``)
    instead of their training resolution.

    All three are fully convolutional, so this times the networks a checkpoint trained at that size
    would be (what a larger training recipe costs); their accuracy there is the row's ATE.
    """
    try:
        width, height = (int(v) for v in str(size).lower().split("x"))
    except ValueError:
        raise InputError(f"network_size {size!r} is not WxH", "write e.g. network_size=416x128") from None
    device = torch.device(opts.pop("device", "cpu"))
    weights = Path(opts.pop("weights", DEFAULT_WEIGHTS))
    depth_net, pose_net, flow_net, metadata = load_networks(weights, device)
    return NetworkRunner(depth_net, pose_net, flow_net, (width, height), device, metadata=metadata,
                         precision=opts.pop("precision", "fp32"), engine=opts.pop("engine", "auto"),
                         engine_key=file_sha256(weights))


def build_row_frontend(name: str, opts: dict):
    """The row's front end as ``vo-run`` without a back end drives it: no extra (pose-graph) measurements,
    unless the row says ``extra_measurements=true`` (what ``--backend gtsam`` costs the front end).
    ``network_size=WxH`` runs a network front end's networks at that input size (:func:`sized_runner`)."""
    extra = bool(opts.pop("extra_measurements", False))
    size = opts.pop("network_size", None)
    if size is not None:
        opts["provider"] = sized_runner(size, opts)
    frontend = frontend_class(name)(**opts)
    frontend.set_extra_measurements(extra)
    return frontend


def frontend_pass(name: str, options: dict, frames: list) -> tuple[float, float]:
    """Wall and CPU seconds of one pass of a front end over ``frames`` (built before the clock starts)."""
    with row_threads(dict(options)) as opts:
        frontend = build_row_frontend(name, opts)
        return timed(lambda: frontend.run(frames))


def profiled_pass(name: str, options: dict, frames: list) -> dict:
    """One pass under :class:`StageProfiler`: ms/frame per stage, ATE and lost frames."""
    with row_threads(dict(options)) as opts:
        frontend = build_row_frontend(name, opts)
        with StageProfiler() as prof:
            start = time.perf_counter()
            result = frontend.run(frames)
            profiled_s = time.perf_counter() - start
    return {"stages": prof.breakdown(profiled_s, len(frames)), "ate": ate_m(result, frames),
            "lost": len(result.tracking_lost_frames)}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--frames", type=int, default=151, help="frames of KITTI 00 (≤ 151)")
    p.add_argument("--repeats", type=int, default=3, help="interleaved rounds: the floor, then each row, once per round")
    p.add_argument("--frontends", nargs="+", default=None,
                   help="registry names with optional :key=value overrides (default: every online front end)")
    p.add_argument("--threads", type=int, default=0,
                   help="torch/ONNX Runtime threads, and OpenCV's unless --opencv-threads (0: the vo_core.threads policy)")
    p.add_argument("--opencv-threads", type=int, default=0, help="OpenCV threads (0: as --threads, or the policy)")
    p.add_argument("--device", default=None, help="torch device for learned/hybrid (default: their config's)")
    p.add_argument("--data", type=Path, default=None, help="shared data folder (default ../shared/data)")
    args = p.parse_args(argv)
    data = args.data or default_data_dir()
    if not (data / CLIP).is_dir():
        print(f"bench_frontends: {data / CLIP} not found; pass --data or set MONOVO_SHARED_DATA", file=sys.stderr)
        return 2
    threads = configure_threads(args.threads, args.opencv_threads)
    specs = args.frontends or [n for n in frontend_names() if frontend_class(n).online]

    frames, decode_ms = load_frames(data, args.frames)
    w, h = frames[0].camera.width, frames[0].camera.height
    print(f"KITTI 00 frames 0-{len(frames) - 1} at {w}x{h}; {os.cpu_count()} cores, {threads} network / "
          f"{cv2.getNumThreads()} OpenCV thread(s), OpenCV {cv2.__version__}; best (median) of {args.repeats} "
          f"interleaved passes; ms/frame per stage from one profiled pass; ATE Sim(3) [m]")
    print(f"decode (PNG, not in the front ends' time): {decode_ms:.1f} ms/frame", flush=True)
    rows = {}
    for spec in specs:
        name, options = parse_spec(spec)
        if args.device is not None and name in NETWORK_FRONTENDS:
            options.setdefault("device", args.device)
        try:
            with row_threads(dict(options)) as opts:
                build_row_frontend(name, opts)  # unavailable (no weights, no package): one line, not a crash
        except InputError as err:
            print(f"  {spec:30s} unavailable: {err}")
            continue
        rows[spec] = (name, options)
    # Rounds interleave the rows, so that a load that comes and goes on a shared machine slows every
    # row alike instead of the rows that happened to run during it.
    seconds = {spec: [] for spec in ["floor", *rows]}
    for _ in range(args.repeats):
        seconds["floor"].append(floor_pass(frames))
        for spec, (name, options) in rows.items():
            seconds[spec].append(frontend_pass(name, options, frames))
    n = len(frames)

    def cpu_ms(spec: str) -> float:  # the least CPU a pass took, per frame
        return 1000 * min(cpu for _, cpu in seconds[spec]) / n

    def wall(spec: str) -> list[float]:
        return [w for w, _ in seconds[spec]]

    floor_fps = n / min(wall("floor"))
    print(f"  {'floor (naive ORB, f2f)':30s} {floor_fps:6.1f} fps ({n / statistics.median(wall('floor')):5.1f})"
          f"  1.00x floor  CPU {cpu_ms('floor'):.1f} ms/frame", flush=True)
    reference_ate = {}  # front-end name -> (its first row, that row's ATE)
    for spec, (name, options) in rows.items():
        row = profiled_pass(name, options, frames)
        fps, fps_median = n / min(wall(spec)), n / statistics.median(wall(spec))
        stages = "  ".join(f"{s} {v:.1f}" for s, v in row["stages"].items())
        ref_spec, ref_ate = reference_ate.setdefault(name, (spec, row["ate"]))
        versus = "" if ref_spec == spec else f" ({100 * (row['ate'] / ref_ate - 1):+.1f} % vs {ref_spec})"
        print(f"  {spec:30s} {fps:6.1f} fps ({fps_median:5.1f})  {fps / floor_fps:4.2f}x floor"
              f"  CPU {cpu_ms(spec):.1f} ms/frame  ATE {row['ate']:.3f}{versus}  lost {row['lost']}")
        print(f"  {'':30s} ms/frame: {stages}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
