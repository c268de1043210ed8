"""Bundle-adjustment back end (``--backend gtsam-ba``) against its front end on the real clips.

``python benchmarks/bench_backend_ba.py [--clips kitti00 kitti01 kitti03] [--methods klt hybrid]
[--backend-config YAML] [--set key=value ...] [--focal-scale 1.1] [--long-frames 1000]``

Protocol: each clip (``benchmarks/bench_real_clips.py``'s loading: decoded before the clock starts)
is run once per front end with the back end (default preset ``configs/backend/gtsam_ba.yaml``,
``--set`` overrides) online, as ``vo-run`` drives them: every frame's ``step`` and ``add`` are timed
back to back (``finish`` counted with the back end), so the cost ratio back end / front end
(``BA/FE``) is measured under the same load; ``ratio`` is ATE(refined) / ATE(front end). Scores (eval's defaults, as everywhere): **ATE** RMSE after Sim(3)
Umeyama alignment of the whole run; **t_err** KITTI devkit drift over 100-800 m segments (n/a on
clips shorter than 100 m); **ms/frame** mean wall time per source frame. The refined row is the
back end's final estimate (each frame composed onto its keyframe's last refinement); ``online`` is
the ATE of the poses ``add`` returned as each frame arrived.

``--focal-scale S`` hands both the clip's K with fx and fy × S (a wrong ``--fov`` guess), to measure
``--set focal_sigma=...`` (the back end refining the focal length).

Then the back end alone on ``--long-frames`` simulated frames (exact tracks + 0.5 px noise,
:func:`vo_app.testing.simulated_tracks.simulate_track_steps`): ms per frame and landmarks held, per
tenth of the run, the process's RSS (``/proc/self/statm``), and the least-squares slope of each against
the frame index (flat = ~0).
Nothing is asserted here; tests check correctness.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import yaml

from eval.config import TrajectoryMetricsConfig
from eval.suite import evaluate_run
from vo_core import trajectory as tr
from vo_app.backend import build_backend
from vo_app.testing.simulated_odometry import winding_trajectory
from vo_app.testing.simulated_tracks import simulate_track_steps
from vo_app.registry import build_frontend
from vo_app.self_calibration import FocalScaledSource
from vo_core.threads import configure_threads

from bench_real_clips import CLIPS, default_data_dir, open_clip, parse_method  # noqa: E402  (benchmarks/ is the script's folder)
from bench_memory import rss_mb  # noqa: E402


def run_online(clip, name: str, config, overrides: dict):
    """Front end ``name`` and the back end together, frame by frame as ``vo-run`` drives them, each
    timed on every frame (so both costs are measured under the same load).

    Returns ``(steps, refined N×4×4, online N×4×4, front-end ms/frame, back-end ms/frame, diagnostics)``.
    """
    _, frontend_name, options = parse_method(name)  # "klt:lk_window_px=15": a front end's options
    frontend = build_frontend(frontend_name, **options)
    frontend.reset()
    backend = build_backend(config, kind="gtsam-ba", frontend=frontend_name, **overrides)
    steps, online, fe, be = [], [], 0.0, 0.0
    for frame in clip:
        t0 = time.perf_counter()
        step = frontend.step(frame)
        t1 = time.perf_counter()
        online.append(backend.add(step))
        be += time.perf_counter() - t1
        fe += t1 - t0
        steps.append(step)
    t0 = time.perf_counter()
    result = backend.finish()
    be += time.perf_counter() - t0
    n = len(steps)
    return steps, result.poses, np.stack(online), 1e3 * fe / n, 1e3 * be / n, result.diagnostics


def score(clip, poses, steps, label, metrics):
    est = tr.from_poses(poses, [s.timestamp for s in steps], [s.index for s in steps], label)
    return evaluate_run(clip, est, metrics)


def long_run(frames: int, config, overrides: dict) -> None:
    gt = winding_trajectory(frames)
    steps = simulate_track_steps(gt, np.array([0.004] * 3 + [0.05] * 3), pixel_noise_px=0.5, seed=7,
                                 points_per_frame=10)
    backend = build_backend(config, kind="gtsam-ba", frontend="simulated", **{"keyframe_every": 1, **overrides})
    ms, held, rss = [], [], []
    for s in steps:
        t0 = time.perf_counter()
        backend.add(s)
        ms.append(1e3 * (time.perf_counter() - t0))
        held.append(len(backend._table))
        rss.append(rss_mb())  # after the step: what the window holds, not a solve's temporaries
    backend.finish()
    ms, held, rss, k = np.array(ms), np.array(held), np.array(rss), np.arange(frames)
    tenth = max(frames // 10, 1)
    print(f"\nlong simulated run, {frames} frames (every frame a keyframe, ~400 observations each):")
    print("  ms/frame per tenth :", " ".join(f"{ms[i:i + tenth].mean():6.1f}" for i in range(0, frames, tenth)))
    print("  landmarks per tenth:", " ".join(f"{held[i:i + tenth].mean():6.0f}" for i in range(0, frames, tenth)))
    # Skip the first tenth (the window fills there): flatness is about the steady state.
    ms_slope = np.polyfit(k[tenth:], ms[tenth:], 1)[0] * 1000
    lm_slope = np.polyfit(k[tenth:], held[tenth:], 1)[0] * 1000
    rss_slope = np.polyfit(k[tenth:], rss[tenth:], 1)[0] * 1000
    print("  RSS MB per tenth   :", " ".join(f"{rss[i:i + tenth].mean():6.0f}" for i in range(0, frames, tenth)))
    print(f"  slope: {ms_slope:+.2f} ms per 1000 frames (mean {ms[tenth:].mean():.1f} ms), "
          f"{lm_slope:+.1f} landmarks per 1000 frames (mean {held[tenth:].mean():.0f}), "
          f"RSS {rss_slope:+.2f} MB per 1000 frames")


def _fmt(v, spec):
    return "n/a" if v is None else format(v, spec)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--clips", nargs="+", default=list(CLIPS), choices=list(CLIPS))
    p.add_argument("--methods", nargs="+", default=["klt"], help="front ends with tracks (klt, hybrid)")
    p.add_argument("--backend-config", type=Path, default=None, help="default configs/backend/gtsam_ba.yaml")
    p.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE", help="back-end option overrides")
    p.add_argument("--focal-scale", type=float, default=1.0, help="the clip's fx, fy given x this (a wrong K)")
    p.add_argument("--long-frames", type=int, default=1000, help="simulated frames of the flatness run (0: skip)")
    p.add_argument("--threads", type=int, default=0)
    p.add_argument("--data", type=Path, default=default_data_dir())
    args = p.parse_args(argv)
    overrides = {k: yaml.safe_load(v) for k, v in (item.split("=", 1) for item in args.set)}
    threads = configure_threads(args.threads)
    metrics = TrajectoryMetricsConfig()
    print(f"threads {threads}; back-end overrides {overrides or 'none'}; K given x{args.focal_scale}; ATE after "
          "Sim(3) Umeyama, t_err KITTI devkit 100-800 m")
    print(f"{'clip':8s} {'method':18s} {'ATE[m]':>8s} {'online':>8s} {'t_err[%]':>9s} {'ms/frame':>9s} "
          f"{'BA/FE':>6s} {'ratio':>6s}")
    for clip_name in args.clips:
        clip = open_clip(clip_name, args.data, None)
        for name in args.methods:
            frames = clip if args.focal_scale == 1.0 else FocalScaledSource(clip, args.focal_scale)
            steps, poses, online, fe_ms, ba_ms, diag = run_online(frames, name, args.backend_config, overrides)
            raw = np.stack([s.T_world_cam for s in steps])
            ev = score(clip, raw, steps, name, metrics)
            print(f"{clip_name:8s} {name:18s} {_fmt(ev.ate_rmse_m, '8.3f')} {'':>8s} {_fmt(ev.t_err_pct, '9.2f')} "
                  f"{fe_ms:9.1f}", flush=True)
            ev_ba = score(clip, poses, steps, f"{name}+gtsam-ba", metrics)
            ev_on = score(clip, online, steps, f"{name}+gtsam-ba online", metrics)
            ratio = ev_ba.ate_rmse_m / ev.ate_rmse_m if ev.ate_rmse_m else float("nan")
            print(f"{clip_name:8s} {name + '+gtsam-ba':18s} {_fmt(ev_ba.ate_rmse_m, '8.3f')} "
                  f"{_fmt(ev_on.ate_rmse_m, '8.3f')} {_fmt(ev_ba.t_err_pct, '9.2f')} {ba_ms:9.1f} "
                  f"{ba_ms / fe_ms:6.2f} {ratio:6.2f}   ({diag['keyframes']} keyframes, "
                  f"{diag['landmarks_per_solve']:.0f} landmarks/solve, focal x{diag['focal_scale']:.3f})", flush=True)
    if args.long_frames > 0:
        long_run(args.long_frames, args.backend_config, overrides)
    return 0


if __name__ == "__main__":
    sys.exit(main())
