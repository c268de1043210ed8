"""Does any online front end's memory grow with the length of the drive? (``python benchmarks/bench_memory.py``)

Protocol: the embedded synthetic drive, ``--frames`` frames (default 2000, 416×128, seed 7), rendered
once before any front end runs (so rendering is not in the figures). Each online front end then
runs over all of it, frame by frame as ``vo-run`` drives it (the ``StepResult``s are kept, as
``FrontEnd.run`` keeps them), while the process's resident set size is sampled every ``--every``
frames from ``/proc/self/statm``. Printed per front end: RSS at the first sample and at the end,
and the least-squares slope of RSS over the second half of the run in kB per 1000 frames (the
first half includes one-off allocations: the networks' buffers, OpenCV's pyramids). What a step
result itself holds (a 4×4 pose, measurements, diagnostics, a keyframe's observations) is part of
the figure: it is what a long ``vo-run`` keeps too.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

from vo_app.registry import frontend_class, frontend_names
from vo_core.sources.synthetic import SyntheticSource
from vo_core.synthetic import SyntheticConfig
from vo_core.threads import configure_threads

PAGE = os.sysconf("SC_PAGE_SIZE")


def rss_mb() -> float:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * PAGE / 2**20


def profile(name: str, frames: list, every: int) -> dict:
    frontend = frontend_class(name)()
    frontend.reset()
    samples, steps = [], []
    start = time.perf_counter()
    for i, frame in enumerate(frames):
        steps.append(frontend.step(frame))
        if i % every == 0 or i == len(frames) - 1:
            samples.append((i, rss_mb()))
    seconds = time.perf_counter() - start
    idx, mb = (np.array(v, dtype=np.float64) for v in zip(*samples))
    half = idx >= idx[-1] / 2
    slope_kb_per_1000 = float(np.polyfit(idx[half], mb[half], 1)[0]) * 1024 * 1000
    lost = sum(s.tracking_lost for s in steps)
    return {"first": mb[0], "last": mb[-1], "slope": slope_kb_per_1000, "fps": len(frames) / seconds, "lost": lost}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--frames", type=int, default=2000)
    p.add_argument("--every", type=int, default=100, help="RSS sample interval (frames)")
    p.add_argument("--frontends", nargs="+", default=None, help="registry names (default: every online one)")
    p.add_argument("--threads", type=int, default=0)
    args = p.parse_args(argv)
    threads = configure_threads(args.threads)
    names = args.frontends or [n for n in frontend_names() if frontend_class(n).online]
    print(f"rendering {args.frames} synthetic frames (416x128) ...", file=sys.stderr, flush=True)
    frames = list(SyntheticSource(SyntheticConfig(num_frames=args.frames, seed=7)))
    print(f"synthetic drive, {args.frames} frames at 416x128, {threads} thread(s); RSS from /proc/self/statm, "
          f"sampled every {args.every} frames; slope = least squares over the second half")
    print(f"  {'front end':12s} {'RSS first':>10s} {'RSS last':>10s} {'slope kB/1000 frames':>22s} {'fps':>6s} {'lost':>5s}")
    for name in names:
        row = profile(name, frames, args.every)
        print(f"  {name:12s} {row['first']:8.1f}MB {row['last']:8.1f}MB {row['slope']:22.1f} {row['fps']:6.1f} "
              f"{row['lost']:5d}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
