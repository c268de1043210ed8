"""``--extra NAME=PATH``: the user's own trajectories scored beside the baselines, in the same rows.

``PATH`` is a folder holding one KITTI file per sequence, named after the sequence (``09.txt``; in a
suite YAML the clip's ``name``, e.g. ``kitti00_f000-150.txt``), or a single file when the suite has
a single sequence. With ``--kitti ROOT`` a file may also be TUM (e.g. ORB-SLAM's keyframe
trajectory): it is paired by time through ``ROOT/sequences/NN/times.txt``. Each is scored exactly as ``vo-eval --gt GT --est FILE`` would score it: against
the sequence's ground-truth file when it has one (``--kitti ROOT/poses/NN.txt``, ``--gt-dir``), else
against its source's ground truth at the frames the source yields (frame indices of the file are
source frame indices, as ``vo-run`` writes them).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vo_core import trajectory as tr
from vo_core.errors import InputError

from .evaluate import evaluate_trajectory
from .matching import match_by_frame_index
from .suite import SuiteRow, SuiteSequence, scored_row
from .trajectory_files import match_files, read_for_eval

__all__ = ["parse_extras", "check_extras", "extra_file", "evaluate_extras"]


def parse_extras(specs, taken=()) -> list[tuple[str, Path]]:
    """``["mine=DIR", ...]`` → ``[(name, path)]``; a name twice or equal to a method is refused."""
    out: list[tuple[str, Path]] = []
    for spec in specs or []:
        name, sep, path = spec.partition("=")
        name = name.strip()
        if not sep or not name or not path:
            raise InputError(f"--extra {spec!r} is not NAME=PATH", "pass e.g. --extra mine=results/mine")
        if name in taken or name in (n for n, _ in out):
            raise InputError(f"--extra name {name!r} is used twice (or by a method)", "give each result its own name")
        p = Path(path)
        if not p.exists():
            raise InputError(f"--extra {name}: {p} not found; nothing was computed",
                             "pass a folder of <sequence>.txt files or one trajectory file")
        out.append((name, p))
    return out


def check_extras(extras, sequences) -> None:
    """Refuse, before any method runs, a single --extra file for several sequences and a folder that
    holds the file of none of them (a typo in the path or the sequence names)."""
    names = [s.name for s in sequences]
    for name, path in extras:
        if path.is_file() and len(names) != 1:
            extra_file(name, path, names[0], len(names))  # raises, naming the fix
        if path.is_dir() and not any((path / f"{n}{ext}").is_file() for n in names for ext in (".txt", ".kitti")):
            raise InputError(f"--extra {name}={path} holds none of {', '.join(n + '.txt' for n in names)}; nothing "
                             "was computed", "name the files after the sequences (09.txt, or the suite's clip names)")


def extra_file(name: str, path: Path, seq: str, num_sequences: int) -> Path:
    """The file of ``seq`` in ``path`` (``<seq>.txt``, or the file itself for a one-sequence suite)."""
    if path.is_dir():
        for cand in (path / f"{seq}.txt", path / f"{seq}.kitti"):
            if cand.is_file():
                return cand
        raise InputError(f"no result file {path / (seq + '.txt')} for --extra {name}")
    if num_sequences != 1:
        raise InputError(f"--extra {name}={path} is one file but the suite has {num_sequences} sequences; nothing "
                         "was computed", "pass a folder holding one <sequence>.txt per sequence")
    return path


def _against_source(seq: SuiteSequence, est, config):
    """Score ``est`` (source frame indices) against the ground truth of the frames ``seq``'s source yields."""
    source = seq.open_source()
    gt = source.ground_truth()
    if gt is None:
        raise InputError(f"sequence {seq.name} has no ground truth")
    pos = {int(i): k for k, i in enumerate(source.indices)}
    idx = tr.frame_indices(est.traj)
    if not est.names_frames and est.num_lines != len(pos):
        raise InputError(f"the file has {est.num_lines} poses and the sequence {len(pos)} frames, and its 12 columns "
                         "carry no frame indices", "write the 13-column 'index + 12 values' KITTI variant")
    unknown = [int(i) for i in idx if int(i) not in pos]
    if unknown:
        raise InputError(f"frame {unknown[0]} (and {len(unknown) - 1} more) is not among the frames the sequence "
                         "yields", "pass results of the same clip (frame indices as vo-run writes them)")
    gt_traj = tr.from_poses(gt, None, np.arange(len(gt)), "ground truth")
    est_grid = tr.from_poses(tr.poses_of(est.traj), None, [pos[int(i)] for i in idx], est.traj.name)
    return evaluate_trajectory(match_by_frame_index(gt_traj, est_grid), config)


def evaluate_extras(extras, sequences: list[SuiteSequence], config) -> list[SuiteRow]:
    """One row per extra × sequence, status ``ok`` or ``failed`` with the reason."""
    rows = []
    for seq in sequences:
        for name, path in extras:
            def score(row: SuiteRow, name=name, path=path, seq=seq):
                f = extra_file(name, path, seq.name, len(sequences))
                est = read_for_eval(f)
                row.trajectory_file = f
                if est.fmt == "tum" and seq.gt_times is None:
                    raise InputError(f"{f} is TUM (timestamps), and sequence {seq.name} has no times.txt to pair it "
                                     "with", "use --kitti ROOT with sequences/NN/times.txt, or write KITTI lines")
                if seq.gt_path is None:
                    return est, _against_source(seq, est, config)
                gt = read_for_eval(seq.gt_path, "kitti", role="ground truth",
                                   times=seq.gt_times if est.fmt == "tum" else None)
                return est, evaluate_trajectory(match_files(gt, est, config.tum_max_time_diff_s), config)

            rows.append(scored_row(SuiteRow(seq.name, name, name, "none", "failed"), score))
    return rows
