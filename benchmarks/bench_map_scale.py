"""Does the map hold the scale? orb-map's (and klt's) path length and speed drift on long synthetic drives.

``python benchmarks/bench_map_scale.py [--seeds 7 0 1] [--frames 300] [--size 832 256] [--methods orb-map orb-map:focal_sigma=0 klt]``
``python benchmarks/bench_map_scale.py --seeds 1 --gt-points``  (where the scale goes: tracking or map)
``python benchmarks/bench_map_scale.py --new-points``  (are the new points near from the poses or the keypoints)
``python benchmarks/bench_map_scale.py --replays 4``  (each run also on 3 replays, bench_real_clips' perturbation)

Protocol (issue 18's test, ``tests/test_orb_map.py``, over several worlds): the embedded synthetic drive
(416×128, 10 fps, 1 m a frame, exact ground truth) of each seed; the unit is the first posed motion's
(the map's first baseline), no alignment. **path**: estimated path length in that unit / GT path − 1.
**drift**: median estimate/GT step ratio over the last 100 frames / over the first 100 − 1. **bins**: that
ratio (in the first baseline's unit) per 50 frames, where the scale goes. Deterministic with one thread.
``--replays N``: the run also on N − 1 replays (each pixel one gray level up or down with probability 0.5 %
each, ``bench_real_clips.perturbed``), the figures printed for the first and the path of each replay with their
median: the map is chaotic at that level (seed 7's path spans -7.3 to -4.2 % over four replays).

``--gt-points``: a diagnosis of orb-map, with its local BA off (so points stay where they are put), once with
its own points and once with every new point moved, as it is made, to its ground-truth position in the map's
unit (the synthetic depth at its keypoint in the keyframe that made it; points on depth edges keep theirs).
Tracking against true points that still loses scale would be the tracking's fault; one that keeps it puts the
fault on the points the map makes.

``--new-points``: orb-map as it is, each new point's depth (as made, before the local BA) over the truth at its
keypoint, in the baseline unit of the keyframe pair that made it, once as triangulated from the tracked poses and
once from the same two keypoints with the pair's true relative pose: equal medians put a bias on the keypoints.
"""

from __future__ import annotations

import argparse
import sys

import cv2
import numpy as np
from bench_real_clips import perturbed
from method_spec import parse_spec

from baselines.orb_map import OrbMapFrontEnd
from baselines.two_view import triangulate
from vo_app.registry import build_frontend
from vo_core.sources.synthetic import SyntheticSource
from vo_core.synthetic import SyntheticConfig
from vo_core.pose import invert, relative_pose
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


def maker(spec: str):
    """A function that builds the front end of a ``name:key=value`` spec."""
    name, options = parse_spec(spec)
    return lambda: build_frontend(name, **options)


def true_depth_at(frame, uv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The synthetic frame's depth (m) at the nearest pixel of each of N×2 ``uv``, and where no depth edge
    lies within 2 px of it (depths there differ by < 5 %), so that a keypoint's depth is its surface's."""
    depth = frame.extras["depth"]
    lo, hi = cv2.erode(depth, np.ones((5, 5))), cv2.dilate(depth, np.ones((5, 5)))
    px = np.clip(np.round(uv).astype(int), 0, [depth.shape[1] - 1, depth.shape[0] - 1])
    return depth[px[:, 1], px[:, 0]], hi[px[:, 1], px[:, 0]] < 1.05 * lo[px[:, 1], px[:, 0]]


class GroundTruthPointsOrbMap(OrbMapFrontEnd):
    """orb-map whose new map points are moved to their ground-truth positions (``--gt-points``; diagnosis only:
    it reads the synthetic frames' depth and poses)."""

    def __init__(self, frames, **options):
        self._frames = frames
        super().__init__(**options)

    def reset(self) -> None:
        super().reset()
        self._anchor = None
        self._placed: set[int] = set()

    def _map_keyframe(self, kf, partners, K) -> None:
        super()._map_keyframe(kf, partners, K)
        m, frames = self._map, self._frames
        if self._anchor is None:  # the map's first keyframe pair gives its unit
            k0 = next(k for k in self._keyframes if k.counter == self._map_first_counter)
            k1 = next(k for k in self._keyframes if k.counter > k0.counter)
            metres = np.linalg.norm(frames[k1.index].T_world_cam[:3, 3] - frames[k0.index].T_world_cam[:3, 3])
            self._anchor = (self._map_unit / metres, frames[k0.index].T_world_cam, k0.T_world_cam.copy())
        units_per_m, T_world_k0_gt, T_map_k0 = self._anchor
        for k in self._keyframes:
            rows = np.flatnonzero(k.point_ids >= 0)
            r, present = m.rows(k.point_ids[rows])
            new = present & (m.first_kf[r] == k.counter) & ~np.isin(k.point_ids[rows], list(self._placed))
            if not new.any():
                continue
            uv = k.pts[rows[new]]
            z, smooth = true_depth_at(frames[k.index], uv)
            X_cam = (np.c_[uv, np.ones(len(uv))] @ np.linalg.inv(frames[k.index].camera.K).T) * z[:, None]
            T_k0_k = invert(T_world_k0_gt) @ frames[k.index].T_world_cam
            X_k0 = (X_cam @ T_k0_k[:3, :3].T + T_k0_k[:3, 3]) * units_per_m
            m.X[r[new][smooth]] = (X_k0 @ T_map_k0[:3, :3].T + T_map_k0[:3, 3])[smooth]
            self._placed.update(k.point_ids[rows[new]].tolist())


def _rows_of(point_ids: np.ndarray, ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rows of ``point_ids`` holding each of ``ids``, and which were found."""
    if not len(point_ids):
        return np.zeros(len(ids), np.int64), np.zeros(len(ids), bool)
    order = np.argsort(point_ids, kind="stable")
    k = np.clip(np.searchsorted(point_ids[order], ids), 0, len(order) - 1)
    return order[k], point_ids[order][k] == ids


class NewPointsProbe(OrbMapFrontEnd):
    """orb-map that records, for every new map point as it is made (before the local BA moves it), its depth in
    the older keyframe against the synthetic ground truth there, triangulated twice from the same two keypoints:
    as the map did (its tracked poses) and with the two keyframes' ground-truth relative pose (its baseline
    length set to the tracked one). Both in the unit of that pair's baseline, so the drift so far cancels
    (``--new-points``; diagnosis only: it reads the synthetic frames' depth and poses)."""

    def __init__(self, frames, **options):
        self._frames = frames
        self.ratios: list[np.ndarray] = []  # rows (tracked depth / GT, GT-pose depth / GT)
        super().__init__(**options)

    def _new_points(self, prev, kf, K, counter):
        n = super()._new_points(prev, kf, K, counter)
        m = self._map
        ids = m.ids[m.first_kf == kf.counter]  # the points this pair made (and nothing has culled)
        ia, found_a = _rows_of(prev.point_ids, ids)
        ib, found_b = _rows_of(kf.point_ids, ids)
        keep = found_a & found_b
        ids, ia, ib = ids[keep], ia[keep], ib[keep]
        rows, present = m.rows(ids)
        if not len(ids) or not present.all():
            return n
        gt_a, gt_b = self._frames[prev.index].T_world_cam, self._frames[kf.index].T_world_cam
        T_gt = relative_pose(gt_a, gt_b)
        T_map = relative_pose(prev.T_world_cam, kf.T_world_cam)
        unit = np.linalg.norm(T_map[:3, 3]) / np.linalg.norm(T_gt[:3, 3])  # map units per metre, this pair
        T_gt[:3, 3] *= unit
        pa, pb = prev.pts[ia], kf.pts[ib]
        X_cam = (m.X[rows] - prev.T_world_cam[:3, 3]) @ prev.T_world_cam[:3, :3]
        with_gt = triangulate(pa, pb, K, T_gt, max_reprojection_px=1e9)
        z_gt, smooth = true_depth_at(self._frames[prev.index], pa)
        z_gt = z_gt * unit
        ok = smooth & with_gt.valid & (X_cam[:, 2] > 0)
        self.ratios.append(np.c_[X_cam[ok, 2] / z_gt[ok], with_gt.X_i[ok, 2] / z_gt[ok]])
        return n


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, nargs="+", default=[7, 0, 1])
    p.add_argument("--frames", type=int, default=300)
    p.add_argument("--methods", nargs="+", default=["orb-map", "orb-map:focal_sigma=0", "klt"])
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--size", type=int, nargs=2, default=[416, 128], metavar=("W", "H"),
                   help="render the drives at this size (the same 82° field of view; KITTI is 1241×376)")
    p.add_argument("--replays", type=int, default=1, help="also run N - 1 perturbed replays (median path)")
    p.add_argument("--gt-points", action="store_true",
                   help="orb-map without local BA: its own points against ground-truth-placed ones (diagnosis)")
    p.add_argument("--new-points", action="store_true",
                   help="orb-map's new points' depth against ground truth, from its poses and from true ones (diagnosis)")
    args = p.parse_args(argv)
    configure_threads(args.threads, args.threads)
    W, H = args.size
    print(f"synthetic drives of {args.frames} frames ({W}x{H}, 1 m a frame), seeds {args.seeds}; unit = first "
          f"baseline; {args.threads} thread(s)")
    print(f"{'seed':>4}  {'method':28s} {'path':>7} {'drift':>7}  speed ratio per 50 frames")
    for seed in args.seeds:
        frames = list(SyntheticSource(SyntheticConfig(num_frames=args.frames, seed=seed, width=W, height=H),
                                      with_flow=False))
        gt = np.stack([f.T_world_cam for f in frames])
        runs = [(spec, maker(spec)) for spec in args.methods]
        if args.gt_points:
            plain = dict(local_ba=False, focal_sigma=0.0)
            runs = [("orb-map, no BA, own points", lambda: OrbMapFrontEnd(**plain)),
                    ("orb-map, no BA, true points", lambda: GroundTruthPointsOrbMap(frames, **plain))]
        if args.new_points:
            runs = [("orb-map, new points probed", lambda: NewPointsProbe(frames))]
        for spec, make in runs:
            front = make()
            result = front.run(frames)
            fig = scale_figures(result.poses, result.posed_indices, gt)  # synthetic frame index = row of gt
            bins = " ".join(f"{b:.3f}" for b in fig["bins"])
            print(f"{seed:>4}  {spec:28s} {100 * fig['path']:+6.1f}% {100 * fig['drift']:+6.1f}%  {bins}", flush=True)
            if args.replays > 1:
                paths = [fig["path"]]
                for r in range(1, args.replays):
                    replay = make().run([perturbed(f, r) for f in frames])
                    paths.append(scale_figures(replay.poses, replay.posed_indices, gt)["path"])
                print(f"      path over {args.replays} replays: " + " ".join(f"{100 * x:+.1f}" for x in paths)
                      + f"  median {100 * np.median(paths):+.1f}%", flush=True)
            if isinstance(front, NewPointsProbe):
                r = np.concatenate(front.ratios)
                print(f"      new points' depth / truth (median, in their pair's baseline unit), {len(r)} points: "
                      f"tracked poses {np.median(r[:, 0]):.4f}, true poses (same keypoints) {np.median(r[:, 1]):.4f}",
                      flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
