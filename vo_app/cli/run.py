"""``vo-run``: run a front end (and optionally a GTSAM back end) on a frame source.

Thin: parse, build the source and the front end from the registry, drive the frames through
:func:`vo_app.pipeline.run` with a progress bar, write the outputs (:mod:`vo_app.run_outputs`).
Nothing imports this module.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

from vo_core.errors import EXIT_USER_ERROR, InputError, error_line


#: The defaults of the front-end flags that have one: such a flag counts as set (and is refused by a front
#: end that does not take it) only when it differs from its default.
_DEFAULTS = {"--device": "cpu", "--clean": False}


def build_parser() -> argparse.ArgumentParser:
    from vo_app.pipeline import BACKEND_CHOICES
    from vo_app.registry import frontend_names
    from vo_core.sources.factory import add_source_arguments

    p = argparse.ArgumentParser(
        prog="vo-run",
        description="Monocular visual odometry on a video, an image folder, a KITTI/EuRoC/TUM "
                    "sequence or (no input given) the embedded synthetic drive.")
    add_source_arguments(p, with_gt=True)
    # klt: no networks, and ahead of orb on every clip measured (README), at twice its frame rate.
    p.add_argument("--frontend", default="klt", help=f"front end: {', '.join(frontend_names())} (default klt)")
    p.add_argument("--config", type=Path, help="YAML overriding the front end's defaults")
    p.add_argument("--backend", default="none", choices=BACKEND_CHOICES,
                   help="back end: gtsam (pose graph over the front end's relative poses) or gtsam-ba "
                        "(sliding-window bundle adjustment over its feature tracks: klt, hybrid)")
    p.add_argument("--backend-config", type=Path,
                   help="YAML for the back end (default configs/backend/gtsam.yaml or gtsam_ba.yaml)")
    p.add_argument("--weights", type=Path, help="checkpoint for learned/hybrid (default: the shipped one)")
    p.add_argument("--device", default=_DEFAULTS["--device"], help="torch device for learned/hybrid (cpu, cuda, cuda:1)")
    p.add_argument("--gt-scale", action="store_true",
                   help="DIAGNOSIS ONLY: take translation scale from ground truth (labelled in every output)")
    p.add_argument("--self-calibrate", action="store_true",
                   help="estimate the focal length first (orb-map's bundle adjustment over the first frames) "
                        "and run the front end with it: for a --fov guess, or a calibration that is off")
    p.add_argument("--self-calibrate-frames", type=int, default=300, metavar="N",
                   help="frames the self-calibration reads (default 300)")
    p.add_argument("--camera-height", type=float, metavar="METRES",
                   help="hybrid: the camera's height above the road; the trajectory comes out in metres")
    p.add_argument("--out", type=Path, help="output folder (default runs/<source>_<frontend>, "
                                             "timestamped when that one holds a run)")
    p.add_argument("--overwrite", action="store_true", help="replace the run already in --out")
    p.add_argument("--clean", action="store_true", default=_DEFAULTS["--clean"], help="remove the COLMAP work folder afterwards")
    p.add_argument("--threads", type=int, metavar="N",
                   help="torch and OpenCV threads (default 0: half the cores, at most 4; 1 on a 2-core machine)")
    p.add_argument("--verbose", action="store_true", help="show the libraries' own logging")
    return p


#: What each front-end option is called on the command line (vo-run's flags), and how to read it off args.
_OPTION_FLAGS = {
    "gt_scale": ("--gt-scale", lambda args, out: True if args.gt_scale else None),
    "device": ("--device", lambda args, out: args.device),
    "weights": ("--weights", lambda args, out: args.weights),
    "camera_height_m": ("--camera-height", lambda args, out: args.camera_height),
    "work_dir": (None, lambda args, out: out / "colmap_work"),
    "clean": ("--clean", lambda args, out: args.clean),
    "verbose": (None, lambda args, out: args.verbose),  # logging, not a method option: never refused
}


def frontend_options(args, name: str, out_dir: Path) -> dict:
    """The keyword options the chosen front end takes from the command line: those it declares in
    ``cli_options``. A flag it does not take is an error when the user set it (not silently ignored)."""
    from vo_app.registry import frontend_class, frontends_taking

    takes = frontend_class(name).cli_options
    opts: dict = {}
    if args.config is not None:
        opts["config"] = args.config
    for option, (flag, read) in _OPTION_FLAGS.items():
        value = read(args, out_dir)
        if option in takes:
            if value is not None:
                opts[option] = value
        elif flag is not None and value is not None and value != _DEFAULTS.get(flag):
            raise InputError(f"{flag} is not an option of {name}",
                             f"use it with {' or '.join(frontends_taking(option)) or 'another front end'}, or drop {flag}")
    if "camera_height_m" in opts:
        if not opts["camera_height_m"] > 0:
            raise InputError(f"--camera-height must be > 0 metres, got {opts['camera_height_m']}",
                             "give the camera's height above the road, e.g. 1.65 for KITTI")
        opts["camera_height_m"] = float(opts["camera_height_m"])
    return opts


#: Flags (argparse dest names) naming files or folders vo-run reads.
_READ_FLAGS = ("video", "images", "kitti", "kitti_raw", "euroc", "tum", "calib", "times", "gt", "weights",
               "config", "backend_config", "source_config")


def check_readable(args) -> None:
    """Every file or folder named on the command line that exists must be readable (folders also
    listable) by this user: one InputError line before anything is read, not a PermissionError later.
    Missing paths are left to their readers, which name the fix."""
    from vo_core.calib import unreadable

    for dest in _READ_FLAGS:
        value = getattr(args, dest, None)
        if value is None:
            continue
        path = Path(value)
        if path.exists() and not os.access(path, os.R_OK | (os.X_OK if path.is_dir() else 0)):
            raise unreadable(path, f"--{dest.replace('_', '-')}")


def main(argv: list[str] | None = None) -> int:
    os.environ.setdefault("MPLBACKEND", "Agg")
    args = build_parser().parse_args(argv)
    try:
        return run(args)
    except (InputError, PermissionError) as err:
        print(error_line("vo-run", err), file=sys.stderr)
        return EXIT_USER_ERROR
    except KeyboardInterrupt:
        print("vo-run: interrupted; no new outputs written (--out is as it was)", file=sys.stderr)
        return 130


def evaluate(gt_traj, trajs: dict, final_name: str, gt_name, summary: dict, warnings: list) -> tuple[dict, str]:
    """Metrics of ``trajs`` into ``summary``; what cannot be computed goes to ``warnings``, saying
    whose fault it is. Returns the evaluations (label → result) and, when the plot cannot draw the
    ground truth, why."""
    from vo_app import run_outputs as ro
    from vo_core import trajectory as tr

    still = ro.still_ground_truth(tr.poses_of(gt_traj), gt_name)
    if still is not None:  # not the estimate's fault: say so instead of a degenerate alignment
        warnings.append(still)
        summary["metrics_not_computed"] = still
        return {}, "ground truth not drawn: it does not move"
    evaluations = ro.evaluate_against(gt_traj, trajs)
    summary["metrics"] = {label: ev.to_json() for label, ev in evaluations.items()}
    final_ev = evaluations[final_name]
    summary["ate_rmse_m"] = final_ev.ate_rmse_m
    summary["align"] = final_ev.align
    summary["gt_path_length_m"] = final_ev.gt_path_length_m
    if final_ev.ate_rmse_m is None:
        warnings.append(f"no ATE for {final_name}: {final_ev.not_computed.get('ate_rmse_m', 'not computed')}")
        return evaluations, "ground truth not drawn: no alignment"
    return evaluations, "no ground truth"


def run(args) -> int:
    from tqdm import tqdm

    from vo_app import run_outputs as ro
    from vo_core import trajectory as tr
    from vo_core.calib import fov_warning
    from vo_app.pipeline import build_backend, road_prior_dropped
    from vo_app.pipeline import run as run_pipeline
    from vo_app.registry import build_frontend
    from vo_core.sources.factory import source_from_args
    from vo_core.threads import configure_threads

    check_readable(args)
    if args.out is not None:
        ro.check_out_dir(args.out)  # before the (possibly slow) source set-up and every frame
    if args.threads is not None and args.threads < 0:
        raise InputError(f"--threads must be >= 0, got {args.threads}", "pass a thread count, or 0 for the default")
    source = source_from_args(args)
    if source.camera.guessed:
        hint = "" if args.self_calibrate else "; --self-calibrate estimates the focal length from the frames"
        print(f"vo-run: warning: {fov_warning()}{hint}", file=sys.stderr)
    name = args.frontend
    out_dir = args.out or Path("runs") / f"{source.name}_{name}"
    if ro.holds_a_run(out_dir) and not args.overwrite:
        if args.out is not None:
            raise InputError(f"{out_dir} already holds a run (summary.json)",
                             "pass --overwrite to replace it, or another --out")
        # The default folder is taken: a new one beside it, never a silent overwrite.
        taken, out_dir = out_dir, out_dir.with_name(f"{out_dir.name}_{time.strftime('%Y%m%d-%H%M%S')}")
        print(f"vo-run: {taken} holds a run; writing to {out_dir}", file=sys.stderr)
    ro.check_out_dir(out_dir)
    threads = configure_threads(args.threads)  # once, before the front end builds its networks
    focal = None
    if args.self_calibrate:
        from vo_app.self_calibration import FocalScaledSource, estimate_focal_scale

        todo = min(args.self_calibrate_frames, len(source))
        calib_bar = tqdm(total=todo, unit="frame", desc="self-calibration", file=sys.stderr, dynamic_ncols=True)
        try:
            focal = estimate_focal_scale(source, args.self_calibrate_frames, progress=lambda step: calib_bar.update(1))
        finally:
            calib_bar.close()
        print(f"vo-run: focal length {focal.fx_given:.1f} -> {focal.fx_given * focal.scale:.1f} px "
              f"(x{focal.scale:.4f}, {focal.frames} frames)", file=sys.stderr)
        source = FocalScaledSource(source, focal.scale)
    frontend = build_frontend(name, **frontend_options(args, name, out_dir))

    gt_poses = source.ground_truth()
    if args.gt is not None and gt_poses is None:
        # Sources that do not read --gt themselves (KITTI, synthetic, TUM): one pose per frame of
        # the full sequence, selected like the frames.
        gt_all = tr.poses_of(tr.read_trajectory(args.gt))
        if len(gt_all) != source.num_total:
            raise InputError(f"--gt has {len(gt_all)} poses but the input has {source.num_total} frames",
                             "pass the ground truth of the same sequence")
        gt_poses = tr.poses_of(tr.rebase_to_first(tr.from_poses(gt_all[source.indices])))

    backend = build_backend(args.backend, frontend, args.backend_config, source)
    if road_prior_dropped(args.backend, args.backend_config, source):
        print(f"vo-run: {source.name}: the camera is not on a road vehicle, so gtsam-ba runs without its road "
              "prior (ground_sigma_rel 0; --backend-config sets it)", file=sys.stderr)

    n = len(source)
    if n < 2:
        raise InputError(f"the source yields {n} frame(s); odometry needs at least 2",
                         "check --max-frames/--stride or the input")
    counted = " (the container's count; checked while decoding)" if getattr(source, "container_frames", None) else ""
    print(f"vo-run: {source.name}, {n} frames{counted}, {source.camera.width}x{source.camera.height}, "
          f"front end {frontend.name}" + (f" + {args.backend}" if backend else ""), file=sys.stderr)
    bar = tqdm(total=n, unit="frame", desc=frontend.name, file=sys.stderr, dynamic_ncols=True)
    lost = 0

    def progress(step):
        nonlocal lost
        lost += bool(step.tracking_lost)
        bar.update(1)
        bar.set_postfix(lost=lost, refresh=False)

    try:
        outcome = run_pipeline(source, frontend, backend, progress=progress)
    finally:
        bar.close()
    result, raw, refined = outcome.result, outcome.raw, outcome.refined

    warnings = list(source.warnings())
    summary = {
        "input": source.describe(),
        "frontend": frontend.name,
        "backend": args.backend,
        "frames": len(result.frame_indices),
        "frames_posed": len(result.steps),
        "frames_missing": len(result.missing_frames),
        "fps": outcome.fps,
        "threads": threads,
        "tracking_lost_frames": len(result.tracking_lost_frames),
        "tracking_lost_indices": result.tracking_lost_frames,
        "tracking_lost_by_reason": result.lost_by_reason,
        "camera": {"K": source.camera.K, "width": source.camera.width, "height": source.camera.height,
                   "guessed_from_fov": source.camera.guessed, "distortion": source.distortion()},
        "pose_convention": "T_world_cam (camera-to-world), first frame identity; x right, y down, z forward",
        "notes": result.notes,
    }
    if focal is not None:
        summary["self_calibration"] = focal.to_json()
    flags = ro.motion_flags(result.poses)
    fallback = int((result.notes or {}).get("fallback_frames", 0))
    summary["motion"] = {**flags, "fallback_fraction": fallback / max(len(result.steps), 1)}
    if flags["jumps"]:
        warnings.append(f"{len(flags['jumps'])} step(s) longer than 5x the median step (frames "
                        f"{', '.join(str(result.posed_indices[k]) for k in flags['jumps'][:5])}"
                        f"{', ...' if len(flags['jumps']) > 5 else ''}): a scale jump or a re-anchor")
    notes = result.notes or {}
    if notes.get("focal_at_bound"):
        warnings.append(f"the self-calibrated focal length ended at its bound (fx x{notes['focal_scale']:.3f} of the "
                        f"given, +-{100 * notes['focal_max_change']:.0f} % allowed): not a calibration; the given K is "
                        "farther off, or the motion did not determine it (check --fov / --calib)")
    if flags["static_frames"] > 0.2 * len(result.steps):
        warnings.append(f"{flags['static_frames']} of {len(result.steps)} frames barely move (a stopped camera, or "
                        "frames whose motion could not be measured)")
    if args.gt_scale:
        summary["scale_source"] = "ground_truth (DIAGNOSIS ONLY: not a monocular result)"
    final = outcome.final
    if refined is not None:
        raw.name = f"{frontend.name} (raw)"
        summary["backend_diagnostics"] = outcome.backend_diagnostics
    trajs = {t.name: t for t in ((raw, refined) if refined is not None else (raw,))}

    evaluations, no_plot_reason = {}, "no ground truth"
    if gt_poses is not None:
        gt_traj = tr.from_poses(gt_poses, source.timestamps(), source.indices, "ground truth")
        evaluations, no_plot_reason = evaluate(gt_traj, trajs, final.name, args.gt or source.describe().get("ground_truth"),
                                               summary, warnings)
    summary["warnings"] = warnings
    for w in warnings:
        print(f"vo-run: warning: {w}", file=sys.stderr)

    title = f"{source.name} — {frontend.name}" + (f" + {args.backend}" if refined is not None else "")
    staged = ro.StagedOutputs(out_dir)
    try:
        with staged as stage:
            # The 13-column "index + 12" form whenever line k is not frame k (missing frames, --stride,
            # a --max-frames window): vo-eval then scores it against the full sequence's poses as it is.
            with_index = not np.array_equal(result.posed_indices, np.arange(len(result.posed_indices)))
            if gt_poses is not None:  # the ground truth of exactly these frames, in the same form
                tr.write_kitti(stage / "ground_truth.kitti", gt_traj, with_index=with_index)
            if refined is not None:
                tr.write_kitti(stage / "trajectory_raw.kitti", raw, with_index=with_index)
            tr.write_kitti(stage / "trajectory.kitti", final, with_index=with_index)
            tr.write_tum(stage / "trajectory.tum", final)
            if not (evaluations and ro.plot_topdown(stage / "trajectory.png", title, evaluations)):
                ro.plot_estimate(stage / "trajectory.png", final, title, note=no_plot_reason)
            ro.write_json(stage / "summary.json", summary)
            written = [n for n in ro.OUTPUT_FILES if (stage / n).is_file()]
    except KeyboardInterrupt:
        if staged.committed:  # Ctrl-C came during the final rename, which completed first
            print(f"vo-run: interrupted, but the outputs were complete and are in {out_dir}/", file=sys.stderr)
            return 130
        raise
    ate = summary.get("ate_rmse_m")
    print(f"vo-run: {summary['frames_posed']}/{summary['frames']} frames posed, "
          f"{summary['tracking_lost_frames']} tracking-lost, {summary['fps']:.1f} frames/s, {threads} thread(s)"
          + (f", ATE {ate:.3f} m ({summary['align']}: Sim(3) Umeyama) over {summary['gt_path_length_m']:.1f} m" if ate is not None else ""),
          file=sys.stderr)
    print(f"vo-run: outputs in {out_dir}/ ({', '.join(written)})")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
