"""What ``vo-run`` writes: trajectory files, the top-down plot and ``summary.json``.

Kept apart from the CLI so that ``vo-eval`` and the tests can produce the same outputs.
Files are written only after the run finished, into a hidden folder beside ``--out``
(:class:`StagedOutputs`) that replaces ``--out`` only once every file is written: an interrupted or
failed write leaves the previous run's files as they were and nothing new that looks complete.
:func:`check_out_dir` finds an unwritable ``--out`` before the first frame.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import tempfile
import threading
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from vo_core.atomic import atomic_write_text
from vo_core.errors import InputError

OUTPUT_FILES = ("trajectory.kitti", "trajectory_raw.kitti", "trajectory.tum", "trajectory.png",
                "ground_truth.kitti", "summary.json")


def holds_a_run(out_dir: Path) -> bool:
    """True when ``out_dir`` holds the outputs of an earlier run (its summary.json)."""
    return (Path(out_dir) / "summary.json").is_file()


def check_out_dir(out_dir: Path, flag: str = "--out") -> None:
    """InputError unless ``out_dir`` can receive a run's outputs: a folder (or a path that can become
    one) this user may write, inside a folder this user may write (the outputs are staged beside it)."""
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError(f"{flag} {out_dir} is an existing file, not a folder",
                         f"pass a folder path to {flag} (or move the file away)")
    if out_dir.is_dir() and not os.access(out_dir, os.W_OK | os.X_OK):
        raise InputError(f"{flag} {out_dir} is not writable by this user",
                         f"make it writable (chmod u+w {out_dir}) or pass another {flag}")
    parent = out_dir.absolute().parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise InputError(f"{flag} {out_dir} cannot be created: {parent} is a file",
                         f"pass a {flag} path under a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise InputError(f"{flag} {out_dir} cannot be written: its folder {parent} is not writable by this user",
                         f"pass a {flag} in a writable folder (or chmod u+w {parent})")


class StagedOutputs:
    """Write a run's outputs into a hidden folder beside ``out_dir``; rename it into place on success.

    ``with StagedOutputs(out) as stage: write(stage / "summary.json")``. On an exception (Ctrl-C
    included) the staging folder is removed and ``out_dir`` is untouched. On success ``out_dir`` is
    replaced by the staging folder, keeping what the old folder held besides the outputs
    (``colmap_work/``, the user's own files); Ctrl-C during that swap is held back until it is done,
    and ``committed`` tells the caller whether the new outputs are in place.
    """

    def __init__(self, out_dir: Path):
        self.out_dir = Path(out_dir)
        self.committed = False
        self.stage: Path | None = None

    def __enter__(self) -> Path:
        self.out_dir.absolute().parent.mkdir(parents=True, exist_ok=True)
        self.stage = Path(tempfile.mkdtemp(prefix=f".{self.out_dir.name}.partial-", dir=self.out_dir.absolute().parent))
        return self.stage

    def __exit__(self, exc_type, exc, tb) -> bool:
        if exc_type is not None:
            shutil.rmtree(self.stage, ignore_errors=True)
            return False
        try:
            with _sigint_held():
                os.chmod(self.stage, self._mode())  # mkdtemp's 0700 would hide the outputs from others
                self._swap()
        finally:
            if not self.committed:
                shutil.rmtree(self.stage, ignore_errors=True)
        return False

    def _mode(self) -> int:
        if self.out_dir.is_dir():
            return self.out_dir.stat().st_mode & 0o7777
        umask = os.umask(0)
        os.umask(umask)
        return 0o777 & ~umask

    def _swap(self) -> None:
        out, stage = self.out_dir, self.stage
        if not out.exists():
            os.rename(stage, out)
            self.committed = True
            return
        old = out.with_name(f".{out.name}.old-{os.getpid()}")
        try:
            os.rename(out, old)
        except OSError:  # e.g. --out is a mount point: replace file by file, summary last
            self._replace_files()
            return
        try:
            os.rename(stage, out)
        except OSError:
            os.rename(old, out)
            raise
        self.committed = True
        for entry in old.iterdir():  # keep what was not an output (colmap_work/, the user's files)
            if entry.name not in OUTPUT_FILES and not (out / entry.name).exists():
                os.rename(entry, out / entry.name)
        shutil.rmtree(old, ignore_errors=True)

    def _replace_files(self) -> None:
        out, stage = self.out_dir, self.stage
        (out / "summary.json").unlink(missing_ok=True)  # first: a half-replaced folder never looks complete
        names = sorted((p.name for p in stage.iterdir()), key=lambda n: n == "summary.json")
        for name in names:
            tmp = out / f".{name}.incoming"
            shutil.move(stage / name, tmp)
            os.replace(tmp, out / name)
        for name in set(OUTPUT_FILES) - set(names):
            (out / name).unlink(missing_ok=True)
        self.committed = True


@contextmanager
def _sigint_held():
    """Hold SIGINT (Ctrl-C) back for the block and raise KeyboardInterrupt after it, so a rename
    sequence is never cut in half; only the main thread can install a handler."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pending = []
    previous = signal.signal(signal.SIGINT, lambda *_: pending.append(True))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if pending:
        raise KeyboardInterrupt


#: Ground truth whose positions all lie within this of the first (m) does not move: a still platform's
#: mocap noise is sub-millimetre, and no Sim(3) alignment (hence no ATE) can be fitted to it.
STILL_GT_M = 1e-3


def motion_flags(poses: np.ndarray, jump_factor: float = 5.0, static_fraction: float = 0.05) -> dict:
    """What a user must know about an estimate's motion (N×4×4 ``T_world_cam`` in frame order).

    ``jumps``: indices (into ``poses``) of steps longer than ``jump_factor`` × the median step (a
    scale blow-up, a re-anchor); ``static_frames``: steps shorter than ``static_fraction`` × the
    median (a stopped car, or frames whose motion was held); ``median_step``: in trajectory units.
    """
    steps = np.linalg.norm(np.diff(np.asarray(poses)[:, :3, 3], axis=0), axis=1)
    if steps.size == 0 or not np.isfinite(steps).all():
        return {"median_step": None, "jumps": [], "static_frames": 0}
    med = float(np.median(steps))
    if med <= 0:
        return {"median_step": med, "jumps": [], "static_frames": int(steps.size)}
    return {"median_step": med, "jumps": [int(k) + 1 for k in np.flatnonzero(steps > jump_factor * med)],
            "static_frames": int((steps < static_fraction * med).sum())}


def still_ground_truth(gt_poses, where=None) -> str | None:
    """A one-line warning when the ground truth does not move (None when it does)."""
    p = np.asarray(gt_poses)[:, :3, 3]
    spread = float(np.max(np.linalg.norm(p - p[:1], axis=1)))
    if spread >= STILL_GT_M:
        return None
    name = f" ({where})" if where else ""
    return (f"the ground truth{name} does not move (all {len(p)} positions within {spread * 1000:.2g} mm of the "
            f"first), so no Sim(3) alignment, ATE or drift can be computed against it; metrics skipped")


def evaluate_against(gt_traj, trajs: dict, align: str = "7dof") -> dict:
    """``vo-eval``'s metrics of each trajectory against ``gt_traj`` (matched by frame index).

    Returns label → :class:`eval.evaluate.TrajectoryEvaluation`; the metric code has one home, in
    :mod:`eval`, so ``vo-run``'s summary and ``vo-eval`` can never disagree.
    """
    from eval.config import TrajectoryMetricsConfig
    from eval.evaluate import evaluate_trajectory
    from eval.matching import match_by_frame_index

    cfg = TrajectoryMetricsConfig(align=align)
    return {label: evaluate_trajectory(match_by_frame_index(gt_traj, t), cfg) for label, t in trajs.items()}


def plot_topdown(path: Path, title: str, evaluations: dict, align: str = "7dof") -> bool:
    """Top-down plot of every evaluated trajectory over ground truth (``eval.report``'s plot)."""
    from eval.report import plot_trajectories
    from eval.suite import SuiteRow

    rows = [SuiteRow(sequence=title, method=label, frontend=label, backend="none", status="ok", evaluation=ev)
            for label, ev in evaluations.items()]
    return plot_trajectories(path, title, rows, align)


def plot_estimate(path: Path, traj, title: str, note: str = "no ground truth") -> None:
    """Top-down plot of an estimate without ground truth drawn (x right, z forward); ``note`` says why."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    p = traj.positions_xyz
    fig, ax = plt.subplots(figsize=(6.4, 6.0), dpi=110)
    ax.plot(p[:, 0], p[:, 2], "-", lw=1.3, label=f"{traj.name} (up to an unknown monocular scale)")
    ax.plot(p[:1, 0], p[:1, 2], "o", ms=4)
    ax.set_xlabel("x (right)")
    ax.set_ylabel("z (forward)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    ax.set_title(f"{title}: top-down (x-z), {note}", fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def write_json(path: Path, data: dict) -> None:
    atomic_write_text(path, json.dumps(data, indent=2, default=_jsonable) + "\n")


def _jsonable(x):
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.floating,)):
        return float(x)
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, Path):
        return str(x)
    raise TypeError(type(x))
