"""``vo-eval``: score trajectories with the protocol printed beside every number.

Modes::

    vo-eval --gt GT --est EST [--format kitti|tum] [--align MODE] [--json OUT] [--plot OUT.png [--plot-mode xz]]
    vo-eval --gt KITTI_GT --gt-times times.txt --est KEYFRAMES.tum      # TUM estimate paired with KITTI by time
    vo-eval --seq 09 10 --kitti ROOT [--methods orb,klt,...] [--backend none,gtsam,gtsam-ba] [--out DIR]
    vo-eval --seq 09 10 (--kitti ROOT | --gt-dir DIR) --traj-dir RESULTS [--methods a,b] --out DIR
    vo-eval --suite configs/eval/clips.yaml --out DIR [--data-root DIR]
    vo-eval --results DIR/results.csv --table md|latex|csv [--table-columns LIST]   # re-tabulate, nothing run

Every suite mode takes ``--extra NAME=PATH`` (repeatable: your own results scored beside the methods,
a folder of ``<sequence>.txt`` KITTI files or one file for a one-sequence suite) and ``--table
md|latex|csv`` (the paper table: one block of rows per sequence and a ``mean`` block, one column per
metric of ``--table-columns`` (default ``t_err,r_err,ate,rpe_rot,snippet_5,fps``), the best value
per column and sequence in bold, the protocol once as a footnote; written as ``DIR/table.md|tex|csv``
and printed). A paper table of KITTI 09/10, baselines run and your results beside them::

    vo-eval --seq 09 10 --kitti ROOT --methods orb,klt --extra mine=DIR_WITH_09_10 --out runs/paper --table latex

``--seq NN --kitti ROOT`` alone runs ``orb,klt`` into ``runs/eval_kitti_NN``.
``--traj-dir RESULTS`` holds ``RESULTS/<method>/<seq>.txt`` (KITTI 12 columns, or 13 with the frame
index first); a suite run writes that same layout into ``--out``. Suite outputs: ``results.md``,
``results.csv``, ``<seq>_trajectories.png``, ``<seq>_errors.png`` (one colour per method in all).
``--json``, ``--plot`` and ``--out`` are checked for writability before any work; ``--threads N``
(default :func:`vo_core.threads.default_threads`) is recorded in the JSON and in ``results.csv``.

Exit codes: 0 when at least one number was computed (metrics that could not be are ``n/a`` with a
one-line reason on stderr), 2 when nothing could be computed (one ``error:`` line, no traceback).
Thin: parsing and printing only; the work is in :mod:`eval.evaluate`, :mod:`eval.suite`,
:mod:`eval.extra`, :mod:`eval.report`, :mod:`eval.paper_table`, and the runs in :mod:`vo_app.suite`
(through :func:`vo_app.pipeline.run`, as ``vo-run``).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from vo_core.errors import EXIT_USER_ERROR, InputError, error_line

PROG = "vo-eval"


def build_parser() -> argparse.ArgumentParser:
    from eval.alignment import ALIGN_MODES
    from vo_app.pipeline import BACKEND_CHOICES
    from vo_app.registry import frontend_names
    from eval.paper_table import DEFAULT_COLUMNS, TABLE_FORMATS
    from eval.single_plot import PLOT_MODES

    p = argparse.ArgumentParser(prog=PROG, description=(
        "Evaluate VO trajectories: KITTI devkit t_err/r_err, ATE, RPE and SfMLearner snippet ATE, each "
        "printed with its protocol. One trajectory (--gt/--est), a KITTI suite (--seq/--kitti), existing "
        "results (--traj-dir) or a YAML suite over any source (--suite)."))
    one = p.add_argument_group("one trajectory")
    one.add_argument("--gt", type=Path, help="ground-truth trajectory (KITTI or TUM)")
    one.add_argument("--est", type=Path, help="estimated trajectory (KITTI 12/13 columns or TUM)")
    one.add_argument("--format", choices=["kitti", "tum"], help="file format of both (default: from the columns)")
    one.add_argument("--gt-times", type=Path, metavar="TIMES",
                     help="timestamps of a KITTI --gt (sequences/NN/times.txt): pairs it with a TUM --est "
                          "(e.g. ORB-SLAM keyframes) by time")
    one.add_argument("--json", type=Path, help="write the metrics, the alignment (scale, rotation, translation) "
                                                "and the thread count as JSON here")
    one.add_argument("--plot", type=Path, metavar="OUT.png", help="draw the aligned estimate over ground truth")
    one.add_argument("--plot-mode", choices=PLOT_MODES, default="xz",
                     help="projection of --plot: xz (top-down for camera-convention poses such as KITTI; "
                          "default), xy (top-down for TUM/EuRoC), yz or 3d")
    s = p.add_argument_group("suite")
    s.add_argument("--seq", nargs="+", metavar="NN", help="KITTI odometry sequences, e.g. 09 10")
    s.add_argument("--kitti", type=Path, metavar="ROOT", help="KITTI odometry root (sequences/NN, poses/NN.txt)")
    s.add_argument("--gt-dir", type=Path, help="folder of ground-truth NN.txt (with --traj-dir, instead of --kitti)")
    s.add_argument("--traj-dir", type=Path, help="existing results as DIR/<method>/<seq>.txt (nothing is run)")
    s.add_argument("--methods", help=f"comma-separated front ends ({','.join(frontend_names())})")
    s.add_argument("--backend", default="none",
                   help=f"comma-separated back ends: {','.join(BACKEND_CHOICES)} (default none)")
    s.add_argument("--suite", type=Path, help="suite YAML (configs/eval/*.yaml) over any source with ground truth")
    s.add_argument("--data-root", type=Path, help="override the suite YAML's data_root")
    s.add_argument("--device", default="cpu", help="torch device for learned/hybrid (default cpu)")
    s.add_argument("--out", type=Path, help="output folder of a suite (default runs/eval_<suite or sequences>)")
    s.add_argument("--extra", action="append", metavar="NAME=PATH", default=[],
                   help="your own results beside the methods (repeatable): a folder of <sequence>.txt KITTI files "
                        "(09.txt, or a suite's clip names), or one file for a one-sequence suite")
    t = p.add_argument_group("paper table")
    t.add_argument("--table", choices=TABLE_FORMATS, help="also write and print the paper table (sequences x "
                   "methods, mean block, best per column marked, protocol in one footnote) as OUT/table.md|tex|csv")
    t.add_argument("--table-columns", default=DEFAULT_COLUMNS, metavar="LIST",
                   help=f"metric columns of --table, in order (default {DEFAULT_COLUMNS}; also rpe_trans, "
                        "snippet_N for each evaluated snippet size)")
    t.add_argument("--results", type=Path, metavar="results.csv",
                   help="re-tabulate an earlier suite's results.csv with --table (nothing is run)")
    p.add_argument("--align", choices=ALIGN_MODES, help="alignment before t_err/r_err, ATE, RPE (default from "
                   "configs/eval/metrics.yaml: 7dof)")
    p.add_argument("--metrics-config", type=Path, help="metrics YAML (default configs/eval/metrics.yaml)")
    p.add_argument("--threads", type=int, metavar="N", help="torch and OpenCV threads (default: "
                   "vo_core.threads' choice, half the cores, at most 4); recorded in the JSON and results")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    return p


def main(argv: list[str] | None = None) -> int:
    os.environ.setdefault("MPLBACKEND", "Agg")
    args = build_parser().parse_args(argv)
    try:
        if args.threads is not None and args.threads < 0:
            raise InputError(f"--threads {args.threads} is negative", "pass --threads N with N >= 1 (0: the default)")
        from vo_core.threads import configure_threads

        args.threads = configure_threads(args.threads)  # once per command; the count is recorded
        if args.results is not None:
            return run_retabulate(args)
        if args.gt is not None or args.est is not None:
            return run_single(args)
        if args.suite is not None or args.seq is not None:
            return run_suites(args)
        raise InputError("nothing to evaluate", "pass --gt/--est, --seq with --kitti or --traj-dir, or --suite")
    except (InputError, PermissionError) as err:
        print(error_line(PROG, err), file=sys.stderr)
        return EXIT_USER_ERROR
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130


def run_single(args) -> int:
    from eval.config import load_metrics_config
    from eval.evaluate import evaluate_trajectory
    from eval.files import check_output_file, write_text_atomic
    from eval.report import metrics_table
    from eval.trajectory_files import match_files, read_for_eval

    if args.gt is None or args.est is None:
        raise InputError("one-trajectory mode needs both --gt and --est; nothing was computed", "pass both files")
    for flag in ("json", "plot"):
        if getattr(args, flag) is not None:
            check_output_file(getattr(args, flag), f"--{flag}")
    cfg = load_metrics_config(args.metrics_config).with_align(args.align).trajectory
    gt = read_for_eval(args.gt, None if args.gt_times else args.format, role="ground truth", times=args.gt_times)
    est = read_for_eval(args.est, args.format, role="estimate")
    if args.gt_times is not None and est.fmt != "tum":
        raise InputError("--gt-times pairs a TUM estimate by time, but the estimate is KITTI (paired by frame)",
                         "drop --gt-times")
    ev = evaluate_trajectory(match_files(gt, est, cfg.tum_max_time_diff_s), cfg)
    warnings = []
    if est.dropped_nonfinite:
        d = est.dropped_nonfinite
        warnings.append(f"{len(d)} NaN/inf estimate pose(s) (first at frame {d[0]}) evaluated as missing frames")
    if ev.not_computed:
        warnings.append(ev.reasons_line())
    print(f"{PROG}: {args.est} against {args.gt}")
    print(metrics_table(ev))
    record = ev.to_json()
    if est.dropped_nonfinite:
        record["protocol"] = record["protocol"][:-1] + f"; {warnings[0]}."
    record["alignment"] = ev.alignment_record()
    record["threads"] = args.threads
    if args.plot is not None:
        if ev.est_aligned is None:
            warnings.append(f"no plot written: {ev.not_computed.get('ate_rmse_m', 'alignment failed')}")
        else:
            from eval.single_plot import plot_aligned

            plot_aligned(args.plot, ev, args.plot_mode, f"{Path(*args.est.parts[-2:])} against {Path(*args.gt.parts[-2:])}")
            print(f"{PROG}: plot written to {args.plot}")
    if args.json is not None:
        write_text_atomic(args.json, json.dumps(record, indent=2) + "\n", "--json")
        print(f"{PROG}: metrics written to {args.json}")
    for w in warnings:
        print(f"{PROG}: warning: {w}", file=sys.stderr)
    if not ev.anything_computed:
        print(f"{PROG}: error: no metric could be computed", file=sys.stderr)
        return EXIT_USER_ERROR
    return 0


def _kitti_sequences(args) -> list:
    from functools import partial

    from eval.suite import SuiteSequence

    seqs = []
    for s in args.seq:
        try:
            name = f"{int(s):02d}"
        except ValueError:
            raise InputError(f"--seq {s!r} is not a sequence number", "pass e.g. --seq 09 10") from None
        gt_path = None
        if args.gt_dir is not None:
            gt_path = args.gt_dir / f"{name}.txt"
        elif args.kitti is not None:
            gt_path = args.kitti / "poses" / f"{name}.txt"
        opener, times = None, None
        if args.kitti is not None:
            opener = partial(_open_kitti, args.kitti, name)
            times = args.kitti / "sequences" / name / "times.txt"
        seqs.append(SuiteSequence(name, opener, gt_path, times if times is not None and times.is_file() else None))
    return seqs


def _open_kitti(root: Path, seq: str):
    from vo_core.sources.kitti import KittiOdometrySource

    return KittiOdometrySource(root, seq, cam=0)


#: Methods of ``vo-eval --seq NN --kitti ROOT`` without --methods: the two classical online front ends
#: (no weights needed, a few minutes for a 1000-frame sequence on one core).
DEFAULT_METHODS = "orb,klt"


def run_suites(args) -> int:
    from eval.config import load_metrics_config
    from eval.extra import check_extras, evaluate_extras, parse_extras
    from eval.files import check_output_dir
    from eval.suite import evaluate_traj_dir, parse_methods
    from vo_app.registry import frontends_taking
    from vo_app.suite import run_suite

    if args.out is None:
        stem = args.suite.stem if args.suite is not None else (
            args.traj_dir.name if args.traj_dir is not None else "kitti_" + "_".join(args.seq))
        args.out = Path("runs") / f"eval_{stem}"
        print(f"{PROG}: no --out given: writing to {args.out}/", file=sys.stderr)
    check_output_dir(args.out, "--out")  # before any method runs
    if args.suite is not None:
        from eval.suite_config import load_suite_config

        sc = load_suite_config(args.suite, args.data_root)
        metrics = sc.metrics if args.metrics_config is None else load_metrics_config(args.metrics_config)
        cfg = metrics.with_align(args.align).trajectory
        columns = _table_columns(args, cfg) if args.table else None
        methods = sc.methods if args.methods is None else parse_methods(args.methods, args.backend)
        extras = parse_extras(args.extra, {m.label for m in methods})
        sequences = sc.sequences
        check_extras(extras, sequences)
        rows = run_suite(sequences, methods, cfg, args.out, progress_bar=not args.no_progress)
        title = f"vo-eval suite {sc.name}"
    else:
        cfg = load_metrics_config(args.metrics_config).with_align(args.align).trajectory
        columns = _table_columns(args, cfg) if args.table else None
        sequences = _kitti_sequences(args)
        if args.traj_dir is not None:
            if args.kitti is None and args.gt_dir is None:
                raise InputError("--traj-dir needs the ground truth: --kitti ROOT or --gt-dir DIR", "add one")
            methods = None if args.methods is None else [m.strip() for m in args.methods.split(",") if m.strip()]
            extras = parse_extras(args.extra, set(methods or ()))
            check_extras(extras, sequences)
            rows = evaluate_traj_dir(args.traj_dir, sequences, methods, cfg)
            title = f"vo-eval results of {args.traj_dir}"
        else:
            if args.kitti is None and args.gt_dir is None:
                raise InputError("--seq needs --kitti ROOT (to run methods) or --traj-dir DIR (existing results)",
                                 "add --kitti ROOT")
            if args.kitti is None and args.methods is not None:
                raise InputError("--methods runs front ends on images, which --gt-dir does not have",
                                 "pass --kitti ROOT, or score files with --traj-dir / --extra")
            if args.methods is None and not args.extra and args.kitti is not None:
                args.methods = DEFAULT_METHODS
                print(f"{PROG}: no --methods given: running {DEFAULT_METHODS}", file=sys.stderr)
            options = {n: {"device": args.device} for n in frontends_taking("device")}
            if args.methods is None and not args.extra:
                raise InputError("nothing to evaluate against --gt-dir", "pass --extra NAME=DIR or --traj-dir DIR")
            methods = parse_methods(args.methods, args.backend, options) if args.methods else []
            extras = parse_extras(args.extra, {m.label for m in methods})
            check_extras(extras, sequences)
            rows = run_suite(sequences, methods, cfg, args.out, progress_bar=not args.no_progress) if methods else []
            title = f"vo-eval KITTI suite ({', '.join(args.seq)})"
    if extras:
        rows = _in_fixed_order(rows + evaluate_extras(extras, sequences, cfg), [s.name for s in sequences])
    return write_suite_outputs(args.out, rows, cfg, title, args.threads, args.table, columns)


def _table_columns(args, cfg=None):
    from eval.paper_table import parse_columns

    return parse_columns(args.table_columns, cfg.snippet_sizes if cfg is not None else (5, 3))


def _in_fixed_order(rows, sequence_order):
    """Sequence-major, methods in the order they were given (baselines, then each --extra)."""
    methods = list(dict.fromkeys(r.method for r in rows))
    return sorted(rows, key=lambda r: (sequence_order.index(r.sequence), methods.index(r.method)))


def write_suite_outputs(out: Path, rows, cfg, title: str, threads: int | None = None, table: str | None = None,
                        columns=None) -> int:
    from eval.files import write_text_atomic
    from eval.report import method_colors, plot_errors, plot_trajectories, results_markdown, write_results_csv

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    md = results_markdown(rows, cfg.align, cfg.snippet_sizes, cfg.segment_lengths_m, cfg.segment_step_frames, title,
                          threads)
    write_text_atomic(out / "results.md", md, "--out")
    write_results_csv(out / "results.csv", rows, cfg.snippet_sizes, threads)
    written = ["results.md", "results.csv"]
    colors = method_colors(r.method for r in rows)  # one colour per method in every figure
    for seq in dict.fromkeys(r.sequence for r in rows):
        seq_rows = [r for r in rows if r.sequence == seq]
        if plot_trajectories(out / f"{seq}_trajectories.png", seq, seq_rows, cfg.align, colors):
            written.append(f"{seq}_trajectories.png")
        plot_errors(out / f"{seq}_errors.png", seq, seq_rows, cfg.align, cfg.segment_lengths_m, colors)
        written.append(f"{seq}_errors.png")
    printed = md
    if table is not None and rows:
        from eval.paper_table import records_from_rows, render_table

        printed = render_table(records_from_rows(rows), table, columns, cfg.align, cfg.segment_lengths_m,
                               cfg.segment_step_frames, threads)
        name = f"table.{'tex' if table == 'latex' else table}"
        write_text_atomic(out / name, printed, "--out")
        written.append(name)
    print(printed)
    for r in rows:
        if r.status != "ok":
            print(f"{PROG}: {r.sequence} {r.method}: {r.status}: {r.note}", file=sys.stderr)
        elif r.note:
            print(f"{PROG}: warning: {r.sequence} {r.method}: {r.note}", file=sys.stderr)
    print(f"{PROG}: wrote {', '.join(written)} to {out}/")
    if not any(r.evaluation is not None and r.evaluation.anything_computed for r in rows):
        print(f"{PROG}: error: no method produced a number on any sequence", file=sys.stderr)
        return EXIT_USER_ERROR
    return 0


def run_retabulate(args) -> int:
    """``--results results.csv --table FMT``: the paper table of an earlier suite, nothing re-run."""
    from eval.config import load_metrics_config
    from eval.files import check_output_dir, write_text_atomic
    from eval.paper_table import records_from_results_csv, render_table

    if args.table is None:
        raise InputError("--results only re-tabulates", "add --table md, latex or csv")
    if args.out is not None:
        check_output_dir(args.out, "--out")
    records, align, threads = records_from_results_csv(args.results)
    cfg = load_metrics_config(args.metrics_config).with_align(align).trajectory
    text = render_table(records, args.table, _table_columns(args, cfg), align, cfg.segment_lengths_m,
                        cfg.segment_step_frames, threads)
    print(text)
    if args.out is not None:
        name = f"table.{'tex' if args.table == 'latex' else args.table}"
        write_text_atomic(Path(args.out) / name, text, "--out")
        print(f"{PROG}: wrote {name} to {args.out}/", file=sys.stderr)
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
