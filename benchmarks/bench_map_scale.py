"""Does the map hold the scale? orb-map's (and klt's) path length and speed drift on long synthetic drives.

``python benchmarks/bench_map_scale.py [--seeds 7 0 1] [--frames 300] [--methods orb-map orb-map:focal_sigma=0 klt]``

Protocol (issue 18's test, ``tests/test_orb_map.py``, over several worlds): the embedded synthetic drive
(416×128, 10 fps, 1 m a frame, exact ground truth) of each seed; the unit is the first posed motion's
(the map's first baseline), no alignment. **path**: estimated path length in that unit / GT path − 1.
**drift**: median estimate/GT step ratio over the last 100 frames / over the first 100 − 1. **bins**: that
ratio (in the first baseline's unit) per 50 frames, where the scale goes. Deterministic with one thread.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np
from method_spec import parse_spec

from vo_app.registry import build_frontend
from vo_core.sources.synthetic import SyntheticSource
from vo_core.synthetic import SyntheticConfig
from vo_core.threads import configure_threads


def scale_figures(poses: np.ndarray, posed: list[int], gt: np.ndarray) -> dict:
    """Path error, drift and per-50-frame speed ratios of one run in its first baseline's unit."""
    first = next((k for k in range(1, len(poses)) if np.linalg.norm(poses[k, :3, 3] - poses[0, :3, 3]) > 0), None)
    if first is None:
        raise ValueError("the run never moved: no first baseline to take the unit from")
    g = gt[posed]
    unit = np.linalg.norm(g[first, :3, 3] - g[0, :3, 3]) / np.linalg.norm(poses[first, :3, 3] - poses[0, :3, 3])
    step = np.linalg.norm(np.diff(poses[:, :3, 3], axis=0), axis=1) * unit
    step_gt = np.linalg.norm(np.diff(g[:, :3, 3], axis=0), axis=1)
    ratio = step / np.maximum(step_gt, 1e-9)
    return {"path": step.sum() / step_gt.sum() - 1.0,
            "drift": np.median(ratio[-100:]) / np.median(ratio[:100]) - 1.0,
            "bins": [float(np.median(ratio[i:i + 50])) for i in range(0, len(ratio), 50)]}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, nargs="+", default=[7, 0, 1])
    p.add_argument("--frames", type=int, default=300)
    p.add_argument("--methods", nargs="+", default=["orb-map", "orb-map:focal_sigma=0", "klt"])
    p.add_argument("--threads", type=int, default=1)
    args = p.parse_args(argv)
    configure_threads(args.threads, args.threads)
    print(f"synthetic drives of {args.frames} frames (416x128, 1 m a frame), seeds {args.seeds}; unit = first "
          f"baseline; {args.threads} thread(s)")
    print(f"{'seed':>4}  {'method':28s} {'path':>7} {'drift':>7}  speed ratio per 50 frames")
    for seed in args.seeds:
        frames = list(SyntheticSource(SyntheticConfig(num_frames=args.frames, seed=seed), with_flow=False))
        gt = np.stack([f.T_world_cam for f in frames])
        for spec in args.methods:
            name, options = parse_spec(spec)
            result = build_frontend(name, **options).run(frames)
            fig = scale_figures(result.poses, result.posed_indices, gt)  # synthetic frame index = row of gt
            bins = " ".join(f"{b:.3f}" for b in fig["bins"])
            print(f"{seed:>4}  {spec:28s} {100 * fig['path']:+6.1f}% {100 * fig['drift']:+6.1f}%  {bins}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
