"""Frames per second of the synthetic renderer (``python benchmarks/bench_synthetic.py``).

Renders the default drive in frame order, as a source does, at 416×128 and at KITTI's full
resolution 1241×376: image + depth only (``flow=False``), and with forward/backward flow and
occlusion (each view is then cast once and reused from the cache by its neighbours). Each figure
is the best of ``--repeats`` passes over ``--frames`` frames, since other processes on a shared
machine only ever make a pass slower; the median pass is printed beside it, and so is the rate
in CPU time of this process (``time.process_time``, all its threads), which other processes
disturb much less than wall time.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from vo_core.synthetic import SyntheticConfig, SyntheticWorld

SIZES = ((416, 128), (1241, 376))


def frames_per_second(width: int, height: int, frames: int, repeats: int, flow: bool):
    """(best, median, best in CPU time) frames/s over ``repeats`` passes of ``frames`` consecutive
    renders."""
    config = SyntheticConfig(num_frames=frames + 2)
    seconds, cpu = [], []
    for _ in range(repeats):
        world = SyntheticWorld(config)
        world.render(0, width, height, flow=flow)  # warm-up: noise tiles, ray grid, first views
        start, start_cpu = time.perf_counter(), time.process_time()
        for i in range(1, frames + 1):
            world.render(i, width, height, flow=flow)
        seconds.append(time.perf_counter() - start)
        cpu.append(time.process_time() - start_cpu)
    return frames / min(seconds), frames / float(np.median(seconds)), frames / min(cpu)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=30)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)
    print(f"synthetic renderer, {args.frames} consecutive frames, {args.repeats} passes: "
          "best wall-clock fps (median pass) [best in CPU time]")
    for width, height in SIZES:
        for flow in (False, True):
            best, median, cpu = frames_per_second(width, height, args.frames, args.repeats, flow)
            what = "image+depth+flows+occlusion" if flow else "image+depth"
            print(f"  {width:4d}x{height:<4d} {what:28s} {best:7.1f} fps  ({median:.1f})  [{cpu:.1f}]")


if __name__ == "__main__":
    main()
