"""Are ORB keypoints where the flow says? Their radial error against the synthetic world's exact flow, per octave.

``python benchmarks/bench_keypoint_bias.py [--seed 1] [--gap 2] [--frames 150 290]``

Protocol: orb-map's own keypoints (``OrbMapFrontEnd._detect``: bucketed ORB on the ×2 upsampled 416×128 frame,
sub-pixel refined) of frame t and of frame t + gap, matched by descriptor (Hamming ≤ 40, ratio 0.8). The
true position in t + gap of each keypoint of t is its exact forward flow chained over the gap (sampled at the
nearest pixel; occluded ones dropped); matches more than 2 px from it are left out as wrong. The error of the
matched keypoint in t + gap is split along the direction away from the principal point: > 0 means the detected
flow is longer than the true one, which makes a forward-moving camera triangulate the point too near (issue 18's
shrinking map, ``bench_map_scale.py --gt-points``). Medians and means in pixels of the 416×128 frame.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from baselines.hamming import knn2_hamming
from baselines.orb_map import OrbMapFrontEnd
from vo_core.sources.synthetic import SyntheticSource
from vo_core.synthetic import SyntheticConfig
from vo_core.threads import configure_threads


def chained_flow_target(frames, t: int, gap: int, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Where ``pts`` of frame ``t`` are in frame ``t + gap`` by the exact flow, and which were never occluded."""
    q = pts.astype(np.float64).copy()
    visible = np.ones(len(q), dtype=bool)
    for k in range(t, t + gap):
        flow = frames[k].extras["flow_fwd"]
        px = np.clip(np.round(q).astype(int), 0, [flow.shape[1] - 1, flow.shape[0] - 1])
        visible &= ~frames[k].extras["occlusion_fwd"][px[:, 1], px[:, 0]]
        q = q + flow[px[:, 1], px[:, 0]]
    return q, visible


def radial_errors(frames, starts, gap: int, subpixel: bool, pixel_centres: bool = False) -> np.ndarray:
    """Rows (octave in t, octave in t + gap, radial error px) of the right matches."""
    front = OrbMapFrontEnd(subpixel=subpixel, pixel_centres=pixel_centres)
    rows = []
    for t in starts:
        pa, da, oa = front._detect(frames[t].gray, front._orb)
        pb, db, ob = front._detect(frames[t + gap].gray, front._orb)
        target, visible = chained_flow_target(frames, t, gap, pa)
        dist, idx = knn2_hamming(da, db)
        ok = visible & (dist[:, 0] <= 40) & (dist[:, 0] < 0.8 * dist[:, 1])
        i = np.flatnonzero(ok)
        j = idx[i, 0]
        err = pb[j] - target[i]
        right = np.linalg.norm(err, axis=1) <= 2.0
        K = frames[t].camera.K
        away = target[i] - K[:2, 2]
        away /= np.maximum(np.linalg.norm(away, axis=1, keepdims=True), 1e-9)
        radial = np.sum(err * away, axis=1)
        rows.append(np.c_[oa[i][right], ob[j][right], radial[right]])
    return np.concatenate(rows)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--gap", type=int, default=2, help="frames between the two keypoint sets (orb-map's keyframes: 2)")
    p.add_argument("--frames", type=int, nargs=2, default=(150, 290), help="first and last start frame")
    p.add_argument("--every", type=int, default=4)
    args = p.parse_args(argv)
    configure_threads(1, 1)
    last = args.frames[1] + args.gap + 1
    frames = list(SyntheticSource(SyntheticConfig(num_frames=last, seed=args.seed), with_flow=True))
    starts = range(args.frames[0], args.frames[1], args.every)
    print(f"synthetic drive seed {args.seed} (416x128, 1 m a frame), keypoints of frames t and t+{args.gap}, "
          f"t = {args.frames[0]}..{args.frames[1]} every {args.every}; radial error of the newer keypoint "
          "against the exact flow (> 0: flow read too long, points made near)")
    for subpixel, centres in ((True, False), (False, False), (True, True)):
        r = radial_errors(frames, starts, args.gap, subpixel, centres)
        print(f"orb-map keypoints, subpixel {'on' if subpixel else 'off'}, pixel_centres {'on' if centres else 'off'}"
              f"{' (its defaults)' if subpixel and not centres else ''}: {len(r)} right matches, "
              f"median {np.median(r[:, 2]):+.3f} px, mean {r[:, 2].mean():+.3f} px")
        for level in range(int(r[:, 0].max()) + 1):
            same = (r[:, 0] == level) & (r[:, 1] == level)
            if same.sum() >= 30:
                print(f"  both at octave {level}: n {same.sum():5d}  median {np.median(r[same, 2]):+.3f}  "
                      f"mean {r[same, 2].mean():+.3f}")
        up = r[:, 1] > r[:, 0]
        print(f"  one octave up or more in t+{args.gap}: n {up.sum():5d}  median {np.median(r[up, 2]):+.3f}  "
              f"mean {r[up, 2].mean():+.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
