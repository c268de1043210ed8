"""Does any online front end's memory grow with the length of the drive? (``python benchmarks/bench_memory.py``)

Protocol: the embedded synthetic drive, ``--frames`` frames (default 2000, 416×128, seed 7), rendered
once before the front end runs (so rendering is not in the figures). Each online front end (a registry
name, with ``:key=value,...`` options) then runs over all of it through :func:`vo_app.pipeline.run`, as
``vo-run`` drives it without a back end (the ``StepResult``s are kept, their keyframe tracks dropped once
taken), while the process's resident set size is sampled every ``--every`` frames from
``/proc/self/statm``. Printed per front end: RSS at the first sample and at the end, and the
least-squares slope of RSS over the second half of the run in kB per 1000 frames (the first half
includes one-off allocations: the networks' buffers, OpenCV's pyramids). What a step result itself
holds (a 4×4 pose, measurements, diagnostics) is part of the figure: it is what a long ``vo-run`` keeps too.

Each front end runs in a process of its own: in one process a front end that runs after another reuses
the heap the first one freed and reads flatter than it is (hybrid stepped by hand, every step kept with its
tracks: 23 MB per 1000 frames run first, 0.007 run after another). ``--keep-observations`` keeps each
keyframe's tracks in its step, as a run that is replayed through a back end later must.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

import numpy as np
from method_spec import parse_spec

from vo_app.pipeline import run as run_pipeline
from vo_app.registry import frontend_class, frontend_names
from vo_core.sources.synthetic import SyntheticSource
from vo_core.synthetic import SyntheticConfig
from vo_core.threads import configure_threads

PAGE = os.sysconf("SC_PAGE_SIZE")


def rss_mb() -> float:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * PAGE / 2**20


def profile(spec: str, frames: list, every: int, keep_observations: bool = False) -> dict:
    name, options = parse_spec(spec)  # "hybrid:overlap_depth_on=frames": a front end's options
    frontend = frontend_class(name)(**options)
    samples: list[tuple[int, float]] = []

    def on_step(step) -> None:
        if len(samples) == 0 or step.index % every == 0:
            samples.append((step.index, rss_mb()))

    start = time.perf_counter()
    outcome = run_pipeline(frames, frontend, progress=on_step, keep_observations=keep_observations)
    seconds = time.perf_counter() - start
    samples.append((frames[-1].index, rss_mb()))
    idx, mb = (np.array(v, dtype=np.float64) for v in zip(*samples))
    half = idx >= idx[-1] / 2
    slope_kb_per_1000 = float(np.polyfit(idx[half], mb[half], 1)[0]) * 1024 * 1000
    lost = sum(s.tracking_lost for s in outcome.result.steps)
    return {"first": mb[0], "last": mb[-1], "slope": slope_kb_per_1000, "fps": len(frames) / seconds, "lost": lost}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--frames", type=int, default=2000)
    p.add_argument("--every", type=int, default=100, help="RSS sample interval (frames)")
    p.add_argument("--frontends", nargs="+", default=None,
                   help="registry names, each with optional :key=value,... options (default: every online one)")
    p.add_argument("--threads", type=int, default=0)
    p.add_argument("--in-process", action="store_true", help="run the front end(s) here (one process per front end "
                   "otherwise)")
    p.add_argument("--keep-observations", action="store_true",
                   help="keep each keyframe's tracks in its step (as a run replayed through a back end later must)")
    args = p.parse_args(argv)
    threads = configure_threads(args.threads)
    specs = args.frontends or [n for n in frontend_names() if frontend_class(n).online]
    if not args.in_process:
        print(f"synthetic drive, {args.frames} frames at 416x128, {threads} thread(s); RSS from /proc/self/statm, "
              f"sampled every {args.every} frames; slope = least squares over the second half; one process each"
              f"{'; keyframe tracks kept' if args.keep_observations else ''}")
        print(f"  {'front end':28s} {'RSS first':>10s} {'RSS last':>10s} {'slope kB/1000 frames':>22s} {'fps':>6s} "
              f"{'lost':>5s}", flush=True)
        common = ["--frames", str(args.frames), "--every", str(args.every), "--threads", str(args.threads),
                  *(["--keep-observations"] if args.keep_observations else [])]
        for spec in specs:
            child = subprocess.run([sys.executable, __file__, "--in-process", "--frontends", spec, *common],
                                   capture_output=True, text=True)
            if child.returncode != 0:
                print(f"  {spec:28s} failed: {child.stderr.strip().splitlines()[-1:]}", flush=True)
                continue
            print(child.stdout.rstrip(), flush=True)
        return 0
    print(f"rendering {args.frames} synthetic frames (416x128) ...", file=sys.stderr, flush=True)
    frames = list(SyntheticSource(SyntheticConfig(num_frames=args.frames, seed=7)))
    for spec in specs:
        row = profile(spec, frames, args.every, args.keep_observations)
        print(f"  {spec:28s} {row['first']:8.1f}MB {row['last']:8.1f}MB {row['slope']:22.1f} {row['fps']:6.1f} "
              f"{row['lost']:5d}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
