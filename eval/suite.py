"""Suites as data: what to run (:class:`MethodSpec`), on what (:class:`SuiteSequence`), and the scored rows.

A suite is a list of :class:`SuiteSequence` (a frame source with ground truth, or a ground-truth file
for already-computed trajectories) and a list of :class:`MethodSpec` (a front-end name of
:mod:`vo_app.registry`, a back end ``none``, ``gtsam`` (pose graph) or ``gtsam-ba`` (bundle
adjustment over the front end's tracks)). Running them is the application's (:func:`vo_app.suite.run_suite`
drives each method through :func:`vo_app.pipeline.run`); this module scores what comes out:
:func:`evaluate_run` one estimate against its source's ground truth, :func:`evaluate_traj_dir` existing
results laid out as ``DIR/<method>/<seq>.txt`` (KITTI 12- or 13-column files, the layout a suite run
writes, so a suite can be re-scored without re-running it).

Frames are paired by their position among the frames the source yields (so with ``stride`` > 1
"consecutive" means consecutive yielded frames). A front end may supply per-window pose predictions
for the snippet ATE in ``RunResult.notes["pose_windows"] = {N: (starts, W×N×4×4)}``, ``starts``
being the source frame index of each window's first frame and the poses ``T_first_cam`` of the
window's N frames.
"""

from __future__ import annotations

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

__all__ = ["MethodSpec", "SuiteSequence", "SuiteRow", "parse_methods", "evaluate_run", "evaluate_traj_dir",
           "scored_row", "scored_file_note"]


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
    """``"orb,klt"`` × ``"none,gtsam"`` → method specs. Names are checked by the runner
    (:func:`vo_app.suite.run_suite`), which knows the front ends and back ends of this build, before
    its first run."""
    names = [m.strip() for m in (methods.split(",") if isinstance(methods, str) else methods) if m.strip()]
    bks = [b.strip() for b in (backends.split(",") if isinstance(backends, str) else backends) if b.strip()]
    if not names:
        raise InputError("no method given", "pass e.g. --methods orb,klt")
    if not bks:
        raise InputError("no back end given", "pass e.g. --backend none,gtsam")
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


def _position_map(indices) -> dict[int, int]:
    return {int(i): k for k, i in enumerate(indices)}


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

            def score(row: SuiteRow, m=m, path=path, seq=seq):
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
                return est, evaluate_trajectory(match_files(gt, est), config)

            rows.append(scored_row(row, score))
    return rows


def scored_row(row: SuiteRow, score: Callable[[SuiteRow], tuple]) -> SuiteRow:
    """``row`` scored from a trajectory file: ``score(row)`` gives (the file read for eval, its
    evaluation) and the row is ``ok`` with :func:`scored_file_note`; an :class:`InputError` leaves
    the status as it stands (``failed``, or what ``score`` set) with the error as the note."""
    try:
        est, row.evaluation = score(row)
        row.status = "ok"
        row.note = scored_file_note(est, row.evaluation)
    except InputError as err:
        row.note = str(err)
    return row


def scored_file_note(est, evaluation: TrajectoryEvaluation) -> str:
    """The note of a row scored from a trajectory file: dropped poses, then what was not computed."""
    notes = [f"{len(est.dropped_nonfinite)} NaN/inf pose(s) treated as missing"] if est.dropped_nonfinite else []
    if evaluation.not_computed:
        notes.append(evaluation.reasons_line())
    return "; ".join(notes)
