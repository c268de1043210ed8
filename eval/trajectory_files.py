"""Reading the trajectories ``vo-eval`` is given, and pairing them with ground truth.

The readers are :mod:`vo_core.trajectory`'s; this module adds what evaluation needs on top: which
format a file is in, whether it names its frames (13-column KITTI, TUM timestamps) — a 12-column
estimate of a different length than its ground truth cannot be paired and is refused —, and
estimate poses that are NaN/inf, which are dropped and counted as missing frames instead of
aborting the whole evaluation (a NaN ground truth still aborts: nothing can be measured against it).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from vo_core import trajectory as tr
from vo_core.errors import InputError
from vo_core.numeric_text import NotNumbers, numeric_lines

from .files import read_text
from .matching import MatchedTrajectories, match_by_frame_index, match_by_timestamp
from .rotation_check import check_quaternions, check_rotation_blocks

__all__ = ["LoadedTrajectory", "read_for_eval", "read_times", "match_files"]


@dataclass
class LoadedTrajectory:
    traj: object  # evo PoseTrajectory3D with meta["frame_index"]
    fmt: str  # "kitti" | "tum"
    names_frames: bool  # 13-column KITTI or TUM (timestamps); False for 12-column KITTI
    num_lines: int
    #: frame indices (KITTI) or line numbers (TUM) of dropped NaN/inf poses
    dropped_nonfinite: list[int] = field(default_factory=list)
    has_times: bool = False  # TUM, or KITTI read with --gt-times


def _numeric_rows(path: Path, what: str) -> tuple[np.ndarray, np.ndarray]:
    """The numbers of every pose line and each line's number in the file (1-based, for messages)."""
    rows, numbers = [], []
    try:
        for n, row in numeric_lines(read_text(path, what)):
            rows.append(row)
            numbers.append(n)
    except NotNumbers as err:
        raise InputError(f"{path}:{err.line} is not a line of numbers, so {path.name} is not a trajectory; "
                         "nothing was computed",
                         "pass a KITTI (12 or 13 numbers a line) or TUM (8 numbers a line) file") from None
    if not rows:
        raise InputError(f"{what} file {path} has no poses; nothing was computed", "pass a non-empty trajectory")
    widths = sorted({len(r) for r in rows})
    if len(widths) != 1 or widths[0] not in (8, 12, 13):
        raise InputError(f"{path} has {'/'.join(map(str, widths))} numbers a line, not a trajectory "
                         "(KITTI 12 or 13, TUM 8); nothing was computed", "pass a KITTI or TUM trajectory file")
    return np.array(rows, dtype=np.float64), np.array(numbers, dtype=np.int64)


def read_times(path) -> np.ndarray:
    """KITTI ``times.txt``: one timestamp (s) per line."""
    path = Path(path)
    vals = []
    for n, line in enumerate(read_text(path, "times").splitlines(), 1):
        if line.strip() and not line.lstrip().startswith("#"):
            try:
                vals.append(float(line.split()[0]))
            except ValueError:
                raise InputError(f"{path}:{n} is not a timestamp", "pass KITTI's times.txt (one number a line)") from None
    return np.array(vals, dtype=np.float64)


def read_for_eval(path, fmt: str | None = None, role: str = "estimate", times=None) -> LoadedTrajectory:
    """Read a KITTI (12/13 columns) or TUM (8 columns) file; ``fmt`` None guesses from the columns.

    ``role`` ("estimate" or "ground truth") decides what a NaN/inf pose does: an estimate's are
    dropped (and listed in ``dropped_nonfinite``), a ground truth's raise :class:`InputError`.
    A rotation block or quaternion that is not a rotation is refused with its line
    (:mod:`.rotation_check`). ``times`` (KITTI only: a times file or array, one per ground-truth frame)
    gives a KITTI file timestamps, so that a TUM estimate can be paired with it by time.
    """
    path = Path(path)
    M, line_no = _numeric_rows(path, role)
    cols = M.shape[1]
    guessed = "tum" if cols == 8 else "kitti"
    fmt = fmt or guessed
    if fmt not in ("kitti", "tum"):
        raise InputError(f"unknown trajectory format {fmt!r}", "use --format kitti or --format tum")
    if fmt != guessed:
        raise InputError(f"{path} has {cols} numbers a line, which is not the {fmt.upper()} format; nothing was computed",
                         f"use --format {guessed} or pass a {fmt.upper()} file")
    finite = np.all(np.isfinite(M), axis=1)
    if fmt == "kitti":
        idx = M[:, 0].astype(np.int64) if cols == 13 else np.arange(len(M))
        if cols == 13 and not np.array_equal(M[finite, 0], idx[finite]):
            raise InputError(f"{path}: the first of 13 columns must be an integer frame index; nothing was computed",
                             "write 'index r11 r12 r13 tx ... r33 tz' per line")
    else:
        idx = np.arange(len(M))
    dropped: list[int] = []
    if not finite.all():
        if role != "estimate":
            raise InputError(f"the {role} {path.name} has {int((~finite).sum())} NaN/inf pose(s) (first on pose line "
                             f"{int(np.argmax(~finite))}); nothing was computed", "pass a valid ground truth")
        if not finite.any():
            raise InputError(f"every pose of {path.name} is NaN/inf; nothing was computed", "check the estimate")
        dropped = [int(i) for i in idx[~finite]]
    keep = M[finite]
    if fmt == "tum":
        if times is not None:
            raise InputError(f"--gt-times is for a KITTI ground truth, and {path} is TUM (it has timestamps)",
                             "drop --gt-times")
        check_quaternions(keep[:, 4:8], line_no[finite], path)
        from evo.core.trajectory import PoseTrajectory3D

        traj = PoseTrajectory3D(keep[:, 1:4], np.roll(keep[:, 4:8], 1, axis=1), keep[:, 0],
                                meta={"frame_index": idx[finite]})
        traj.name = path.stem
    else:
        vals = keep[:, 1:] if cols == 13 else keep
        poses = np.tile(np.eye(4), (len(vals), 1, 1))
        poses[:, :3, :4] = vals.reshape(-1, 3, 4)
        check_rotation_blocks(poses[:, :3, :3], line_no[finite], path)
        ts = None
        if times is not None:
            t = read_times(times) if isinstance(times, (str, Path)) else np.asarray(times, dtype=np.float64)
            if len(t) != len(M) or cols == 13:
                raise InputError(f"--gt-times has {len(t)} timestamps and {path} {len(M)} poses"
                                 f"{' with frame indices' if cols == 13 else ''}; they must be one per pose line",
                                 "pass the times.txt of the same sequence")
            ts = t[finite]
        traj = tr.from_poses(poses, ts, idx[finite], path.stem)
    return LoadedTrajectory(traj, fmt, names_frames=(cols != 12), num_lines=len(M), dropped_nonfinite=dropped,
                            has_times=(fmt == "tum" or times is not None))


def match_files(gt: LoadedTrajectory, est: LoadedTrajectory, max_time_diff: float = 0.01) -> MatchedTrajectories:
    """Pair two loaded files: by frame index (KITTI) or timestamp (TUM).

    Refuses (InputError, nothing computed) a 12-column KITTI estimate whose length differs from the
    ground truth's — without frame indices there is no honest way to tell which frames are missing —
    and a KITTI/TUM mix, unless the KITTI ground truth was read with timestamps (``--gt-times``): then
    a TUM estimate (e.g. ORB-SLAM's keyframes) is paired by time (:func:`pair_tum_with_kitti`).
    """
    if gt.fmt == "kitti" and est.fmt == "tum" and gt.has_times:
        return pair_tum_with_kitti(gt.traj, est.traj, max_time_diff)
    if gt.fmt != est.fmt:
        raise InputError(f"ground truth is {gt.fmt.upper()} and the estimate {est.fmt.upper()}, so they cannot be "
                         "paired; nothing was computed", "pass both in one format, or --gt-times times.txt to pair a KITTI ground truth with a "
                         "TUM estimate by timestamp")
    if est.fmt == "tum":
        m = match_by_timestamp(gt.traj, est.traj, max_time_diff)
        if est.dropped_nonfinite:
            m = replace(m, frames_missing=m.frames_missing + len(est.dropped_nonfinite))
        return m
    if not est.names_frames and est.num_lines != gt.traj.num_poses:
        raise InputError(f"the estimate has {est.num_lines} poses and the ground truth {gt.traj.num_poses}, and the "
                         "12-column estimate carries no frame indices, so its frames cannot be matched; nothing was "
                         "computed", "write the 13-column 'index + 12 values' KITTI variant or a TUM file with timestamps")
    return match_by_frame_index(gt.traj, est.traj)


def pair_tum_with_kitti(gt_traj, est_traj, max_time_diff: float) -> MatchedTrajectories:
    """A TUM estimate against a KITTI ground truth with timestamps: each estimate pose takes the frame
    index of the ground-truth frame nearest in time (evo's ``matching_time_indices``, within
    ``max_time_diff`` s), then pairing is by frame index, exactly as for a 13-column KITTI estimate —
    the ground truth's frames stay the grid, frames without an estimate (non-keyframes) are missing."""
    from evo.core.sync import matching_time_indices

    i_est, i_gt = (np.asarray(i, dtype=np.int64) for i in
                   matching_time_indices(est_traj.timestamps, gt_traj.timestamps, max_time_diff))
    if len(i_est) == 0:
        raise InputError(f"no estimate timestamp is within {max_time_diff} s of a --gt-times timestamp "
                         f"(estimate {est_traj.timestamps[0]:.3f}..{est_traj.timestamps[-1]:.3f} s, ground truth "
                         f"{gt_traj.timestamps[0]:.3f}..{gt_traj.timestamps[-1]:.3f} s); nothing was computed",
                         "pass the times.txt of the same sequence")
    frames = tr.frame_indices(gt_traj)[i_gt]
    est = tr.from_poses(tr.poses_of(est_traj)[i_est], est_traj.timestamps[i_est], frames, est_traj.name)
    m = match_by_frame_index(gt_traj, est)
    left = est_traj.num_poses - len(i_est)
    if left:
        m = replace(m, missing_definition=f"{m.missing_definition}; {left} estimate pose(s) with no ground-truth "
                                          f"time within {max_time_diff} s left out")
    return m
