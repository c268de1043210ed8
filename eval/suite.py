"""Suites: every method on every sequence through the same front-end interface, one row each.

A suite is a list of :class:`SuiteSequence` (a frame source with ground truth, or a ground-truth file
for already-computed trajectories) and a list of :class:`MethodSpec` (front-end name from
:mod:`vo_app.registry`, back end ``none``, ``gtsam`` (pose graph) or ``gtsam-ba`` (bundle
adjustment over the front end's tracks)). :func:`run_suite` runs each method on each source and
evaluates it with :func:`~eval.evaluate.evaluate_trajectory`; :func:`evaluate_traj_dir` evaluates
existing results laid out as ``DIR/<method>/<seq>.txt`` (KITTI 12- or 13-column files, the layout
``run_suite`` itself writes, so a suite can be re-scored without re-running it).

Methods whose front end (or back end) does not import in this build are rows with status
``unavailable``; a method that fails on a sequence with an :class:`InputError` is a ``failed`` row
with the message. Neither stops the suite.

Frames are paired by their position among the frames the source yields (so with ``stride`` > 1
"consecutive" means consecutive yielded frames). A front end may supply per-window pose predictions
for the snippet ATE in ``RunResult.notes["pose_windows"] = {N: (starts, W×N×4×4)}``, ``starts``
being the source frame index of each window's first frame and the poses ``T_first_cam`` of the
window's N frames.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from vo_core import trajectory as tr
from vo_core.errors import InputError

from .config import TrajectoryMetricsConfig
from .evaluate import TrajectoryEvaluation, evaluate_trajectory
from .matching import match_by_frame_index
from .trajectory_files import match_files, read_for_eval

__all__ = ["MethodSpec", "SuiteSequence", "SuiteRow", "parse_methods", "unavailable_reason", "run_method",
           "evaluate_run", "run_suite", "evaluate_traj_dir", "BACKENDS"]

BACKENDS = ("none", "gtsam", "gtsam-ba")


@dataclass(frozen=True)
class MethodSpec:
    frontend: str
    backend: str = "none"
    options: dict = field(default_factory=dict, hash=False, compare=False)

    @property
    def label(self) -> str:
        return self.frontend if self.backend == "none" else f"{self.frontend}+{self.backend}"


def parse_methods(methods: str | list[str], backends: str | list[str] = "none",
                  options: dict | None = None) -> list[MethodSpec]:
    """``"orb,klt"`` × ``"none,gtsam"`` → method specs (front-end names are checked later, per row)."""
    names = [m.strip() for m in (methods.split(",") if isinstance(methods, str) else methods) if m.strip()]
    bks = [b.strip() for b in (backends.split(",") if isinstance(backends, str) else backends) if b.strip()]
    if not names:
        raise InputError("no method given", "pass e.g. --methods orb,klt")
    bad = [b for b in bks if b not in BACKENDS]
    if bad or not bks:
        raise InputError(f"unknown back end {bad[0] if bad else '(none)'}", f"choose from: {', '.join(BACKENDS)}")
    options = options or {}
    return [MethodSpec(n, b, dict(options.get(n, {}))) for n in names for b in bks]


@dataclass
class SuiteSequence:
    """One sequence of a suite: ``open_source`` builds the frame source lazily (None for ``--traj-dir``)."""

    name: str
    open_source: Callable[[], object] | None = None
    gt_path: Path | None = None
    #: timestamps of ``gt_path`` (KITTI ``sequences/NN/times.txt``), to pair a TUM ``--extra`` by time
    gt_times: Path | None = None


@dataclass
class SuiteRow:
    sequence: str
    method: str  # label, e.g. "orb+gtsam"
    frontend: str
    backend: str
    status: str  # ok | unavailable | failed
    evaluation: TrajectoryEvaluation | None = None
    fps: float | None = None
    note: str = ""
    trajectory_file: Path | None = None
    #: frames the front end flagged tracking-lost, and frames posed by a fallback (hybrid's PnP/PoseNet)
    lost_frames: int | None = None
    fallback_frames: int | None = None


def unavailable_reason(method: MethodSpec) -> str | None:
    """Why ``method`` cannot run in this build (its front end or back end does not import), else None.

    An unknown front-end *name* is not "unavailable" but a user error (InputError from the registry).
    """
    from vo_app.registry import FRONTENDS, frontend_class

    if method.frontend not in FRONTENDS:
        frontend_class(method.frontend)  # raises the registry's "unknown front end" InputError
    try:
        cls = frontend_class(method.frontend)
    except InputError as err:
        return str(err).split(" — ")[0]  # the registry's fix ("choose another --frontend") is vo-run's
    if method.backend != "none" and not cls.online:
        return f"{method.frontend} is offline (whole-sequence SfM); an online back end does not apply"
    if method.backend == "gtsam-ba" and getattr(cls, "persistent_track_ids", None) is False:
        # Known before running (orb's keypoint ids are per frame); a front end that does not say is
        # run, and the back end's InputError names what is missing.
        return f"{method.frontend} reports no feature tracks; bundle adjustment does not apply"
    if method.backend != "none":
        try:
            from vo_app.backend import build_backend  # noqa: F401
        except ImportError as err:
            return f"back end {method.backend!r} is not available in this build ({err})"
    return None


def _position_map(indices) -> dict[int, int]:
    return {int(i): k for k, i in enumerate(indices)}


def run_method(method: MethodSpec, source, progress_bar: bool = True):
    """Run one method on one source: (estimate trajectory, fps, RunResult).

    The estimate carries source frame indices in ``meta["frame_index"]``; fps counts the frames the
    source yielded over the wall time of front end plus back end.
    """
    from tqdm import tqdm

    from vo_app.registry import build_frontend

    reason = unavailable_reason(method)
    if reason is not None:
        raise InputError(reason)
    frontend = build_frontend(method.frontend, **method.options)
    backend = None
    if method.backend != "none":
        from vo_app.backend import build_backend

        if not frontend.online:
            raise InputError(f"--backend {method.backend} needs an online front end; {method.frontend} is offline",
                             "drop the back end for this method")
        backend = build_backend(None, kind=method.backend, frontend=method.frontend)
    bar = tqdm(total=len(source), unit="frame", desc=f"{method.label}", file=sys.stderr, leave=False,
               disable=not progress_bar, dynamic_ncols=True)

    fed: list = []  # the steps the back end saw, in its order (its poses come back in this order)

    def progress(step):
        if backend is not None:
            backend.add(step)
            fed.append(step)
        bar.update(1)

    t0 = time.perf_counter()
    try:
        result = frontend.run(source, progress=progress)
        refined = backend.finish() if backend is not None else None
    finally:
        bar.close()
    seconds = time.perf_counter() - t0
    if not result.steps:
        raise InputError(f"{method.label} posed no frame")
    if refined is None:
        est = tr.from_poses(result.poses, result.timestamps, result.posed_indices, method.label)
    else:
        # Pair refined poses with the steps the back end received, not with result.steps (a front end
        # may drop steps from its result after the fact).
        posed = set(result.posed_indices)
        keep = [k for k, st in enumerate(fed) if st.index in posed]
        est = tr.from_poses(np.asarray(refined.poses)[keep], [fed[k].timestamp for k in keep],
                            [fed[k].index for k in keep], method.label)
    fps = len(result.frame_indices) / seconds if seconds > 0 else None
    return est, fps, result


def _pose_windows_on_grid(result, pos: dict[int, int]) -> dict | None:
    windows = (result.notes or {}).get("pose_windows") if result is not None else None
    if not windows:
        return None
    out = {}
    for n, (starts, poses) in windows.items():
        starts = [pos.get(int(s)) for s in starts]
        keep = [k for k, s in enumerate(starts) if s is not None]
        out[int(n)] = (np.array([starts[k] for k in keep], dtype=np.int64), np.asarray(poses)[keep])
    return out


def evaluate_run(source, est, config: TrajectoryMetricsConfig, result=None) -> TrajectoryEvaluation:
    """Evaluate an estimate (source frame indices) against the source's ground truth."""
    gt = source.ground_truth()
    if gt is None:
        raise InputError(f"{getattr(source, 'name', 'the source')} has no ground truth, so nothing can be evaluated",
                         "add ground truth (KITTI ROOT/poses/NN.txt, --gt) or drop the sequence")
    pos = _position_map(source.indices)
    gt_traj = tr.from_poses(gt, None, np.arange(len(gt)), "ground truth")
    est_grid = tr.from_poses(tr.poses_of(est), est.timestamps,
                             [pos[int(i)] for i in tr.frame_indices(est)], est.name)
    matched = match_by_frame_index(gt_traj, est_grid)
    return evaluate_trajectory(matched, config, _pose_windows_on_grid(result, pos))


def run_suite(sequences: list[SuiteSequence], methods: list[MethodSpec], config: TrajectoryMetricsConfig,
              out_dir: Path | None = None, progress_bar: bool = True) -> list[SuiteRow]:
    """Run and evaluate every method on every sequence; writes ``out_dir/<method>/<seq>.txt``."""
    from tqdm import tqdm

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
            est, row.fps, result = run_method(method, source, progress_bar)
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


def evaluate_traj_dir(traj_dir: Path, sequences: list[SuiteSequence], methods: list[str] | None,
                      config: TrajectoryMetricsConfig) -> list[SuiteRow]:
    """Evaluate ``traj_dir/<method>/<seq>.txt`` against each sequence's ``gt_path``.

    ``methods`` None takes every sub-folder; a listed method without a folder is ``unavailable``,
    a missing sequence file a ``failed`` row saying so.
    """
    traj_dir = Path(traj_dir)
    if not traj_dir.is_dir():
        raise InputError(f"--traj-dir {traj_dir} is not a folder", "pass DIR holding DIR/<method>/<seq>.txt")
    if methods is None:
        methods = sorted(p.name for p in traj_dir.iterdir() if p.is_dir())
        if not methods:
            raise InputError(f"{traj_dir} has no method folders", "lay results out as DIR/<method>/<seq>.txt")
    rows = []
    for seq in sequences:
        for m in methods:
            row = SuiteRow(seq.name, m, m.split("+")[0], m.split("+")[1] if "+" in m else "none", "failed")
            path = traj_dir / m / f"{seq.name}.txt"
            try:
                if not (traj_dir / m).is_dir():
                    row.status = "unavailable"
                    raise InputError(f"no results folder {traj_dir / m}")
                if not path.is_file():
                    raise InputError(f"no result file {path}")
                if seq.gt_path is None:
                    raise InputError(f"no ground truth for sequence {seq.name}")
                gt = read_for_eval(seq.gt_path, "kitti", role="ground truth")
                est = read_for_eval(path, "kitti")
                row.trajectory_file = path
                row.evaluation = evaluate_trajectory(match_files(gt, est), config)
                row.status = "ok"
                row.note = scored_file_note(est, row.evaluation)
            except InputError as err:
                row.note = str(err)
            rows.append(row)
    return rows


def scored_file_note(est, evaluation: TrajectoryEvaluation) -> str:
    """The note of a row scored from a trajectory file: dropped poses, then what was not computed."""
    notes = [f"{len(est.dropped_nonfinite)} NaN/inf pose(s) treated as missing"] if est.dropped_nonfinite else []
    if evaluation.not_computed:
        notes.append(evaluation.reasons_line())
    return "; ".join(notes)
