"""Added cost of the GTSAM back end per frame (``python benchmarks/bench_backend.py``).

Protocol: the ORB front end (``vo_app.registry.build_frontend('orb')``) runs once on KITTI 00 frames
0-150 from ``../shared/data/kitti00_f000-150_gray`` (or ``$MONOVO_SHARED_DATA``), timing each
``step``; the back end (default preset ``configs/backend/gtsam.yaml``, and the Sim(3) graph) then
replays those steps ``--repeats`` times, timing each ``add`` and the final ``finish``. Printed: mean
front-end and back-end milliseconds per frame (best repeat: on a shared machine the least
contended) and their ratio; 'unavailable' when the ORB front end is not in this build. Then the
back end alone on simulated odometry (1000 frames, measurements t→t+1, t+2, t+3) to show that the
cost does not grow with the trajectory. Nothing here is asserted; tests check correctness.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from vo_app.backend import build_backend
from vo_app.testing.simulated_odometry import simulate_steps, winding_trajectory
from vo_core.errors import InputError
from vo_app.registry import build_frontend, is_available


def _data_root() -> Path:
    root = Path(os.environ.get("MONOVO_SHARED_DATA", Path(__file__).resolve().parents[2] / "shared" / "data"))
    if not (root / "README.md").is_file():
        sys.exit(f"bench_backend: shared data not found at {root}; set MONOVO_SHARED_DATA")
    return root


def backend_ms_per_frame(steps, repeats: int, **overrides) -> tuple[float, float, float]:
    """Best-of-``repeats`` mean ms per ``add`` (finish included), its p95 and finish's ms."""
    best = None
    for _ in range(repeats):
        backend = build_backend(**overrides)
        times = []
        for step in steps:
            t0 = time.perf_counter()
            backend.add(step)
            times.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        backend.finish()
        finish = time.perf_counter() - t0
        mean = (sum(times) + finish) / len(steps)
        if best is None or mean < best[0]:
            best = (mean, float(np.percentile(times, 95)), finish)
    return best[0] * 1e3, best[1] * 1e3, best[2] * 1e3


def frontend_steps(frames: int):
    """ORB steps on KITTI 00 and the front end's mean ms per frame, or None if ORB is missing."""
    if not is_available("orb"):
        return None, None
    from vo_core.sources import SourceOptions
    from vo_core.sources.images import ImageFolderSource

    source = ImageFolderSource(_data_root() / "kitti00_f000-150_gray", options=SourceOptions(max_frames=frames))
    images = list(source)  # decode first: image reading is the source's cost, not the front end's
    frontend = build_frontend("orb")
    frontend.reset()
    steps, seconds = [], 0.0
    for frame in tqdm(images, desc="orb", unit="frame", file=sys.stderr):
        t0 = time.perf_counter()
        steps.append(frontend.step(frame))
        seconds += time.perf_counter() - t0
    return steps, 1e3 * seconds / len(images)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--frames", type=int, default=151, help="KITTI 00 frames (<= 151)")
    p.add_argument("--repeats", type=int, default=3)
    args = p.parse_args(argv)
    try:
        steps, fe_ms = frontend_steps(args.frames)
    except InputError as err:
        print(f"bench_backend: ORB front end failed ({err}); ratio unavailable", file=sys.stderr)
        steps, fe_ms = None, None
    print("GTSAM back end, added cost per frame (ISAM2 fixed lag, window 20, Cauchy)")
    if steps is None:
        print("  ORB front end on KITTI 00: unavailable (not in this build); ratio: unavailable")
    else:
        n_meas = sum(len(s.measurements) for s in steps)
        for label, overrides in (("SE(3) graph", {}), ("Sim(3) graph", {"sim3": True})):
            be_ms, p95, fin = backend_ms_per_frame(steps, args.repeats, **overrides)
            print(f"  KITTI 00, {len(steps)} frames, {n_meas} ORB measurements, {label}: front end "
                  f"{fe_ms:.1f} ms/frame, back end {be_ms:.2f} ms/frame (p95 add {p95:.2f} ms, finish "
                  f"{fin:.1f} ms), ratio back/front {be_ms / fe_ms:.3f}")
    sim = simulate_steps(winding_trajectory(1000), np.array([0.004] * 3 + [0.05] * 3), skips=(1, 2, 3))
    for label, overrides in (("SE(3) graph", {}), ("Sim(3) graph", {"sim3": True})):
        be_ms, p95, fin = backend_ms_per_frame(sim, 1, **overrides)
        print(f"  simulated odometry, 1000 frames, 3 measurements/frame, {label}: back end {be_ms:.2f} ms/frame "
              f"(p95 add {p95:.2f} ms, finish {fin:.1f} ms)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
