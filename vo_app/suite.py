"""Running a suite: every method on every sequence through :func:`vo_app.pipeline.run`, one scored row each.

What a suite is (:class:`~eval.suite.MethodSpec`, :class:`~eval.suite.SuiteSequence`, the rows) and
how an estimate is scored (:func:`eval.suite.evaluate_run`) live in :mod:`eval.suite`; this module
only drives the methods, exactly as ``vo-run`` does.

Methods whose front end (or back end) does not import in this build, or does not apply to it (a back
end on the offline COLMAP, bundle adjustment on a front end without tracks) are rows with status
``unavailable``; a method that fails on a sequence with an :class:`InputError` is a ``failed`` row
with the message. Neither stops the suite. An unknown front-end or back-end name does: it is the
user's typo, reported before the first run.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from tqdm import tqdm

from eval.config import TrajectoryMetricsConfig
from eval.suite import MethodSpec, SuiteRow, SuiteSequence, evaluate_run
from vo_core import trajectory as tr
from vo_core.errors import InputError

from .pipeline import BACKEND_CHOICES, RunOutcome, backend_unavailable_reason, build_backend, run
from .registry import frontend_class, frontend_targets

__all__ = ["check_methods", "unavailable_reason", "run_method", "run_suite"]


def check_methods(methods: list[MethodSpec]) -> None:
    """InputError for the first unknown front-end or back-end name (a typo), before anything runs."""
    known = frontend_targets()
    for m in methods:
        if m.frontend not in known:
            frontend_class(m.frontend)  # raises the registry's "unknown front end" line
        if m.backend not in BACKEND_CHOICES:
            raise InputError(f"unknown back end {m.backend!r}", f"choose from: {', '.join(BACKEND_CHOICES)}")


def unavailable_reason(method: MethodSpec) -> str | None:
    """Why ``method`` cannot run in this build (its front end does not import, or the back end does not
    apply to it), else None. An unknown *name* is a user error (InputError), not "unavailable"."""
    check_methods([method])
    try:
        cls = frontend_class(method.frontend)
    except InputError as err:
        return str(err).split(" — ")[0]  # the registry's fix ("choose another front end") is not a row's
    return backend_unavailable_reason(method.backend, cls)


def run_method(method: MethodSpec, source, progress_bar: bool = True) -> RunOutcome:
    """Run one method on one source through the pipeline; the final trajectory is named ``method.label``.

    A front end that does not import, or a back end that does not apply to it, is the registry's or
    :func:`~vo_app.pipeline.build_backend`'s one-line InputError (:func:`run_suite` asks
    :func:`unavailable_reason` first, to make such a method a row instead)."""
    frontend = frontend_class(method.frontend)(**method.options)
    backend = build_backend(method.backend, frontend, source=source)
    bar = tqdm(total=len(source), unit="frame", desc=method.label, file=sys.stderr, leave=False,
               disable=not progress_bar, dynamic_ncols=True)
    try:
        outcome = run(source, frontend, backend, progress=lambda step: bar.update(1))
    finally:
        bar.close()
    outcome.final.name = method.label
    return outcome


def run_suite(sequences: list[SuiteSequence], methods: list[MethodSpec], config: TrajectoryMetricsConfig,
              out_dir: Path | None = None, progress_bar: bool = True) -> list[SuiteRow]:
    """Run and evaluate every method on every sequence; writes ``out_dir/<method>/<seq>.txt``."""
    check_methods(methods)
    rows: list[SuiteRow] = []
    jobs = [(s, m) for s in sequences for m in methods]
    bar = tqdm(jobs, desc="vo-eval suite", unit="run", file=sys.stderr, disable=not progress_bar,
               dynamic_ncols=True)
    sources: dict[str, object] = {}
    open_errors: dict[str, InputError] = {}
    for seq, method in bar:
        bar.set_postfix_str(f"{seq.name} {method.label}")
        row = SuiteRow(seq.name, method.label, method.frontend, method.backend, "failed")
        rows.append(row)
        reason = unavailable_reason(method)
        if reason is not None:
            row.status, row.note = "unavailable", reason
            continue
        if seq.name not in sources and seq.name not in open_errors:
            try:
                sources[seq.name] = seq.open_source()
            except InputError as err:
                open_errors[seq.name] = err
        if seq.name in open_errors:
            row.note = f"sequence not opened: {open_errors[seq.name]}"
            continue
        source = sources[seq.name]
        try:
            outcome = run_method(method, source, progress_bar)
            est, result = outcome.final, outcome.result
            row.fps = outcome.fps
            row.lost_frames = len(result.tracking_lost_frames)
            row.fallback_frames = int((result.notes or {}).get("fallback_frames", 0))
            if out_dir is not None:
                row.trajectory_file = Path(out_dir) / method.label / f"{seq.name}.txt"
                # 13-column "index + 12" whenever the poses are not simply frames 0..N-1 (missing frames, stride).
                plain = np.array_equal(tr.frame_indices(est), np.arange(est.num_poses))
                tr.write_kitti(row.trajectory_file, est, with_index=not plain)
            row.evaluation = evaluate_run(source, est, config, result)
            row.status = "ok"
            row.note = row.evaluation.reasons_line()
        except InputError as err:
            row.note = str(err)
    return rows
