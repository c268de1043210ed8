"""How much the focal length limits each front end, and whether self-calibration finds it.

``python benchmarks/bench_focal.py [--clips kitti00 kitti01 kitti03] [--methods klt orb-map orb-map:focal_sigma=0]
[--focal 0.97 0.98 1.0 1.02 1.1]``

Each clip (``benchmarks/bench_real_clips.py``'s loading) is run with its K's fx and fy multiplied by each
``--focal`` factor (the principal point kept): 1 is the calibration as given; 0.9 / 1.1 stand for a
field-of-view guess 10 % off. Printed per run: **ATE** RMSE after Sim(3) Umeyama alignment (eval's
default), the ATE **with ground-truth step lengths** (each estimated relative motion rescaled to the
ground truth's length, the rest kept: what is left when the scale drift is removed), and for a
self-calibrating front end (``notes["focal_scale"]``) its final estimate as a multiple of the
*given* fx (``est/given``) and of the calibration file's (``est/file``). ``--self-calibrate`` adds, per
method, the run that ``vo-run --self-calibrate`` makes (``+selfcal``): orb-map's estimate over the first
``--self-calibrate-frames`` frames, then the method on the frames at that focal length (its ``est``
columns are that estimate). Nothing is asserted here.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from eval.config import TrajectoryMetricsConfig
from eval.suite import evaluate_run
from vo_core import trajectory as tr
from vo_core.pose import invert
from vo_app.registry import build_frontend
from vo_app.self_calibration import FocalScaledSource, estimate_focal_scale
from vo_core.threads import configure_threads

from bench_real_clips import CLIPS, SYNTHETIC_CLIPS, default_data_dir, open_clip, parse_method  # noqa: E402


def gt_length_poses(poses: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """N×4×4: the estimate's relative motions, each rescaled to the ground truth's step length."""
    out = [poses[0]]
    for k in range(len(poses) - 1):
        rel = invert(poses[k]) @ poses[k + 1]
        length = np.linalg.norm(rel[:3, 3])
        if length > 1e-12:
            rel = rel.copy()
            rel[:3, 3] *= np.linalg.norm((invert(gt[k]) @ gt[k + 1])[:3, 3]) / length
        out.append(out[-1] @ rel)
    return np.stack(out)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--clips", nargs="+", default=["kitti00", "kitti01", "kitti03"], choices=[*CLIPS, *SYNTHETIC_CLIPS])
    p.add_argument("--methods", nargs="+", default=["klt", "orb-map", "orb-map:focal_sigma=0"])
    p.add_argument("--focal", nargs="+", type=float, default=[0.97, 0.98, 1.0, 1.02])
    p.add_argument("--self-calibrate", action="store_true", help="also each method after vo-run's self-calibration")
    p.add_argument("--self-calibrate-frames", type=int, default=300)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--data", type=Path, default=default_data_dir())
    args = p.parse_args(argv)
    threads = configure_threads(args.threads)
    metrics = TrajectoryMetricsConfig()
    print(f"threads {threads}; ATE after Sim(3) Umeyama; 'GT steps': the same run with ground-truth step lengths")
    print(f"{'clip':8s} {'fx x':>6s} {'method':26s} {'ATE[m]':>8s} {'GT steps':>9s} {'est/given':>10s} {'est/file':>9s}")
    for clip_name in args.clips:
        clip = open_clip(clip_name, args.data, None)
        gt_all = clip.ground_truth()
        for factor in args.focal:
            at_factor = FocalScaledSource(clip, factor)  # fx, fy of every frame x factor
            runs = [(m, None) for m in args.methods]
            if args.self_calibrate:
                estimate = estimate_focal_scale(at_factor, args.self_calibrate_frames)
                runs += [(m, estimate) for m in args.methods]
            for method, estimate in runs:
                label, name, opts = parse_method(method)
                frames = at_factor if estimate is None else FocalScaledSource(at_factor, estimate.scale)
                result = build_frontend(name, **opts).run(frames)
                if estimate is not None:
                    label += "+selfcal"
                    result.notes = {**(result.notes or {}), "focal_scale": estimate.scale}
                est = tr.from_poses(result.poses, result.timestamps, result.posed_indices, label)
                ev = evaluate_run(clip, est, metrics, result)
                rows = [clip.indices.index(i) for i in result.posed_indices]
                gt = np.asarray(gt_all)[rows]
                est_gt_steps = tr.from_poses(gt_length_poses(np.asarray(result.poses), gt), result.timestamps,
                                             result.posed_indices, label)
                ev_steps = evaluate_run(clip, est_gt_steps, metrics, result)
                fs = (result.notes or {}).get("focal_scale")
                given = "-" if fs is None else f"{fs:.4f}"
                file = "-" if fs is None else f"{fs * factor:.4f}"
                print(f"{clip_name:8s} {factor:6.3f} {label:26s} {ev.ate_rmse_m:8.3f} {ev_steps.ate_rmse_m:9.3f} "
                      f"{given:>10s} {file:>9s}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
