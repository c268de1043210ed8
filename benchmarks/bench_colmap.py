"""Seconds per frame of the COLMAP baseline (``python benchmarks/bench_colmap.py``).

Protocol: KITTI 00 frames 0..N-1 from ``../shared/data/kitti00_f000-150_gray`` (or
``$MONOVO_SHARED_DATA``), decoded (and resized) before timing; ``ColmapFrontEnd.run`` with the
preset ``configs/run/colmap.yaml`` plus the command-line overrides, in a temporary work folder
(nothing cached: every run computes). Printed per configuration: total seconds, seconds per input
frame, each stage (extraction, matching, mapping), frames registered, and ATE (RMSE of positions
after Sim(3) Umeyama alignment onto GT, m) against the GT path length. One run each: COLMAP takes
tens of seconds, and on a shared machine the figures vary by tens of percent. Nothing here is
asserted; tests check correctness.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

from baselines.colmap_vo import ColmapFrontEnd
from vo_core.sources import SourceOptions
from vo_core.sources.images import ImageFolderSource
from vo_core.trajectory import from_poses


def _data_root() -> Path:
    root = Path(os.environ.get("MONOVO_SHARED_DATA", Path(__file__).resolve().parents[2] / "shared" / "data"))
    if not (root / "README.md").is_file():
        sys.exit(f"bench_colmap: shared data not found at {root}; set MONOVO_SHARED_DATA")
    return root


def ate_sim3(poses: np.ndarray, gt: np.ndarray) -> float:
    est, ref = from_poses(poses), from_poses(gt)
    est.align(ref, correct_scale=True)
    return float(np.sqrt(np.mean(np.sum((est.positions_xyz - ref.positions_xyz) ** 2, axis=1))))


def bench(frames: int, size: tuple[int, int] | None, features: int, threads: int) -> None:
    source = ImageFolderSource(_data_root() / "kitti00_f000-150_gray",
                               options=SourceOptions(max_frames=frames, resize=size))
    images = list(source)
    gt = source.ground_truth()
    colmap = ColmapFrontEnd(work_dir=None, max_num_features=features, num_threads=threads)
    t0 = time.perf_counter()
    result = colmap.run(images)
    seconds = time.perf_counter() - t0
    notes = result.notes["colmap"]
    ref = gt[[source.indices.index(i) for i in result.posed_indices]]
    length = float(np.linalg.norm(np.diff(ref[:, :3, 3], axis=0), axis=1).sum())
    stages = ", ".join(f"{k} {v:.1f} s" for k, v in notes["stage_seconds"].items())
    w, h = images[0].camera.size
    print(f"  KITTI 00, {len(images)} frames at {w}x{h}, {features} SIFT features, {threads} threads: "
          f"{seconds:.1f} s = {seconds / len(images):.3f} s/frame ({stages}); registered "
          f"{notes['registered']}/{len(images)}, ATE {ate_sim3(result.poses, ref):.3f} m over {length:.1f} m")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--frames", type=int, default=60)
    p.add_argument("--threads", type=int, default=-1, help="COLMAP threads (-1: all cores)")
    p.add_argument("--full", action="store_true", help="also full size (1241x376) with 4096 features")
    args = p.parse_args(argv)
    print("COLMAP baseline (pycolmap, CPU SIFT, sequential matching, incremental mapping)")
    bench(args.frames, (620, 188), 1024, args.threads)
    if args.full:
        bench(args.frames, None, 4096, args.threads)
    return 0


if __name__ == "__main__":
    sys.exit(main())
