"""Accuracy, fallbacks and speed of the online front ends on the real clips of ``shared/data``.

``python benchmarks/bench_real_clips.py [--clips kitti00 kitti01 kitti03] [--methods klt hybrid ...]``

Clips (all real KITTI, left gray camera, full resolution, read through the project's sources):
``kitti00`` frames 0-150 (110 m, image folder), ``kitti01`` frames 0-50 (52 m, highway, image folder),
``kitti03`` frames 301-800 (358 m, the H.264 video); ``kitti03_held``, that video's last 100 frames (KITTI 03
701-800, 72 m), which the networks' training recipes hold back (``jointgeo.validation``): the one real clip
besides ``kitti01`` that ``learned`` and ``hybrid`` never trained on (``kitti00`` and most of ``kitti03`` they
did); ``synth25``, the embedded synthetic drive as a
25 fps camera sees it (416×128, 0.4 m per frame, seed 2024); and ``dash25``, the synthetic drive as a 25 fps
dashcam sees it (960×540, 60° horizontal field of view, 1 m per frame: a highway at 90 km/h, seed 11, 150
frames). Frames are decoded (rendered) before the clock starts.

Methods are front-end names with optional ``key=value`` overrides after a colon, e.g.
``hybrid:refine=false``. Protocol of every number (eval's defaults): **ATE** RMSE after Sim(3)
Umeyama alignment of the whole run; **rot** mean relative rotation error of consecutive frames (°);
**t_err / r_err** KITTI devkit drift over 100-800 m segments (n/a when the clip is shorter);
**fallback** frames whose pose did not come from the front end's main geometry (hybrid: PnP or
PoseNet; classical: tracking loss); **fps** frames over the front end's wall time, with the torch/OpenCV
thread count printed in the header (ratios between rows of one run are what a shared machine keeps).

``--replays N``: each clip is also run N − 1 more times with its frames perturbed below sensor noise (replay
``r``: each pixel one gray level up or down with probability 0.5 % each, seeded by ``r`` and the frame's
index), and each row prints the median over the N runs (``ATE[m]``, ``t_err``) with the ATE's range. Why: the
front ends are chaotic at that level. hybrid's flow changed by 1e-6 px (the cost volume's two exact forms,
``benchmarks/bench_cost_volume.py``) moved its KITTI 03 ATE from 0.60 to 0.89 m and the synthetic 25 fps
drive's from 0.53 to 0.45 m, so one run cannot say whether a change cost accuracy; the median and range of a
few replays can.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from bench_frontends import sized_runner
from method_spec import parse_spec

from eval.config import TrajectoryMetricsConfig
from eval.suite import evaluate_run
from vo_core import trajectory as tr
from vo_app.registry import build_frontend
from vo_core.sources.factory import open_source
from vo_core.threads import configure_threads

CLIPS = {
    "kitti00": dict(images="kitti00_f000-150_gray", calib="kitti00_f000-150_gray/calib_P0P1.txt",
                    times="kitti00_f000-150_gray/times.txt", gt="kitti00_f000-150_gray/poses.txt"),
    "kitti01": dict(images="kitti01_f000-050_gray", calib="kitti01_f000-050_gray/calib_P0P1.txt",
                    gt="kitti01_f000-050_gray/poses.txt"),
    "kitti03": dict(video="kitti03_f301-800_video/kitti03_f301-800.mp4", calib="kitti03_f301-800_video/K.txt"),
}


#: Synthetic drives (seeds never trained on): the embedded drive at 25 fps, and as a 25 fps dashcam.
SYNTHETIC_CLIPS = {
    "synth25": dict(seed=2024, num_frames=150, fps=25.0, speed=0.4),
    "dash25": dict(seed=11, num_frames=150, width=960, height=540, fov_deg=60.0, fps=25.0, speed=1.0),
}


def default_data_dir() -> Path:
    return Path(os.environ.get("MONOVO_SHARED_DATA", Path(__file__).resolve().parents[2] / "shared" / "data"))


class _Preloaded:
    """A source's frames decoded once, iterable many times; ground truth and indices as the source."""

    def __init__(self, source, max_frames: int | None, gt_file: Path | None = None):
        self.source = source
        self._gt = None if gt_file is None else tr.poses_of(tr.read_kitti(gt_file))
        self.frames = []
        for frame in source:
            self.frames.append(frame)
            if max_frames and len(self.frames) >= max_frames:
                break
        self.indices = [f.index for f in self.frames]
        self.name = getattr(source, "name", "clip")

    def ground_truth(self):
        gt = self._gt if self._gt is not None else self.source.ground_truth()
        return None if gt is None else gt[: len(self.frames)]

    def __iter__(self):
        return iter(self.frames)

    def __len__(self):
        return len(self.frames)


def open_clip(name: str, data: Path, max_frames: int | None) -> _Preloaded:
    if name in SYNTHETIC_CLIPS:
        from vo_core.sources.synthetic import SyntheticSource
        from vo_core.synthetic import SyntheticConfig

        return _Preloaded(SyntheticSource(SyntheticConfig(**SYNTHETIC_CLIPS[name]), with_flow=False), max_frames)
    if name == "kitti03_held":
        from jointgeo.validation import kitti03_held_back_source

        return _Preloaded(kitti03_held_back_source(data), max_frames)
    spec = {k: str(data / v) for k, v in CLIPS[name].items()}
    # A video carries no ground truth: the clip's poses file (sequence world frame; eval re-bases it).
    gt_file = data / "kitti03_f301-800_video" / "poses.txt" if name == "kitti03" else None
    return _Preloaded(open_source(**spec), max_frames, gt_file)


#: Replays' perturbation: the probability of a pixel going one gray level up (and as much, down).
REPLAY_FLIP = 0.005


class _Replay:
    """``clip``'s frames with replay ``r``'s perturbation (:data:`REPLAY_FLIP`); r = 0: as recorded."""

    def __init__(self, clip: _Preloaded, r: int):
        self.clip, self.r = clip, r
        self.indices, self.name, self.source = clip.indices, clip.name, clip.source

    def ground_truth(self):
        return self.clip.ground_truth()

    def __len__(self):
        return len(self.clip)

    def __iter__(self):
        return (perturbed(frame, self.r) for frame in self.clip.frames)


def perturbed(frame, r: int):
    """``frame`` as replay ``r`` sees it (:data:`REPLAY_FLIP`, seeded by ``r`` and the frame's index); r = 0: as is."""
    if r == 0:
        return frame
    rng = np.random.default_rng([r, int(frame.index)])
    u = rng.random(frame.image.shape)
    step = (u < REPLAY_FLIP).astype(np.int16) - (u > 1.0 - REPLAY_FLIP).astype(np.int16)
    image = np.clip(frame.image.astype(np.int16) + step, 0, 255).astype(np.uint8)
    return dataclasses.replace(frame, image=image)


def run_replays(clip: _Preloaded, replays: int, method: str, name: str, opts: dict,
                metrics: TrajectoryMetricsConfig) -> dict:
    """:func:`run_one` over ``replays`` replays: medians of ATE, t_err, rot and fps, the ATE's range,
    the most fallbacks of any replay."""
    rows = [run_one(_Replay(clip, r), method, name, opts, metrics) for r in range(replays)]
    if replays == 1:
        return rows[0]

    def median(key):
        values = [row[key] for row in rows if row[key] is not None]
        return statistics.median(values) if values else None

    ates = [row["ate"] for row in rows if row["ate"] is not None]
    return {**rows[0], "ate": median("ate"), "rot": median("rot"), "t_err": median("t_err"),
            "r_err": median("r_err"), "fps": median("fps"), "fallback": max(row["fallback"] for row in rows),
            "ate_range": (min(ates), max(ates)) if ates else None, "replay_ates": [row["ate"] for row in rows]}


def parse_method(text: str) -> tuple[str, str, dict]:
    name, opts = parse_spec(text)
    return text, name, opts


def fallback_frames(result) -> int:
    notes = result.notes or {}
    if "fallback_frames" in notes:
        return int(notes["fallback_frames"])
    return len(result.tracking_lost_frames)


def run_one(clip: _Preloaded, method: str, name: str, opts: dict, metrics: TrajectoryMetricsConfig) -> dict:
    opts = dict(opts)
    if "network_size" in opts:  # the row's networks at another input size (bench_frontends.sized_runner)
        opts["provider"] = sized_runner(opts.pop("network_size"), opts)
    frontend = build_frontend(name, **opts)
    t0 = time.perf_counter()
    result = frontend.run(clip)
    seconds = time.perf_counter() - t0
    est = tr.from_poses(result.poses, result.timestamps, result.posed_indices, method)
    ev = evaluate_run(clip, est, metrics, result)
    return {"method": method, "ate": ev.ate_rmse_m, "rot": ev.rpe_rot_deg, "t_err": ev.t_err_pct,
            "r_err": ev.r_err_deg_per_100m, "fallback": fallback_frames(result), "frames": len(clip),
            "fps": len(clip) / seconds, "notes": result.notes}


def _fmt(v, spec):
    return "n/a" if v is None else format(v, spec)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--clips", nargs="+", default=list(CLIPS), choices=[*CLIPS, "kitti03_held", *SYNTHETIC_CLIPS])
    p.add_argument("--methods", nargs="+", default=["klt", "hybrid", "hybrid:refine=false", "learned"])
    p.add_argument("--max-frames", type=int, default=None)
    p.add_argument("--threads", type=int, default=0, help="torch/OpenCV threads (0: vo_core.threads default)")
    p.add_argument("--data", type=Path, default=default_data_dir())
    p.add_argument("--replays", type=int, default=1,
                   help="runs per clip and method, all but the first on frames perturbed below sensor noise; rows "
                        "give medians (module docstring)")
    p.add_argument("--verbose", action="store_true", help="print each run's counts")
    args = p.parse_args(argv)
    if args.replays < 1:
        p.error(f"--replays {args.replays}: give 1 (the clip as recorded) or more")
    threads = configure_threads(args.threads)
    metrics = TrajectoryMetricsConfig()
    print(f"threads {threads}; protocol: ATE after Sim(3) Umeyama; rot = mean consecutive relative rotation "
          f"error; t_err/r_err KITTI devkit 100-800 m"
          + (f"; medians over {args.replays} replays, ATE range in brackets" if args.replays > 1 else ""))
    print(f"{'clip':8s} {'method':28s} {'ATE[m]':>8s} {'rot[deg]':>9s} {'t_err[%]':>9s} {'r_err':>7s} "
          f"{'fallback':>9s} {'fps':>6s}")
    for clip_name in args.clips:
        clip = open_clip(clip_name, args.data, args.max_frames)
        for method in args.methods:
            label, name, opts = parse_method(method)
            row = run_replays(clip, args.replays, label, name, opts, metrics)
            spread = "" if row.get("ate_range") is None else " [{:.3f}-{:.3f}]".format(*row["ate_range"])
            print(f"{clip_name:8s} {label:28s} {_fmt(row['ate'], '8.3f')} {_fmt(row['rot'], '9.3f')} "
                  f"{_fmt(row['t_err'], '9.2f')} {_fmt(row['r_err'], '7.2f')} "
                  f"{row['fallback']:4d}/{row['frames']:<4d} {row['fps']:6.1f}{spread}", flush=True)
            if args.verbose and "replay_ates" in row:
                print("    ATE per replay:", " ".join(_fmt(a, ".3f") for a in row["replay_ates"]), flush=True)
            if args.verbose:
                notes = {k: v for k, v in row["notes"].items() if k not in ("config", "provider")}
                print("   ", notes, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
