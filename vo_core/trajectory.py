"""Trajectories: evo's ``PoseTrajectory3D`` is the interchange type; KITTI and TUM file I/O.

Every trajectory holds ``T_world_cam`` poses (see :mod:`vo_core.pose`). The source frame index of
each pose is kept in ``traj.meta["frame_index"]`` (an int array), so trajectories with missing
frames (COLMAP, lost tracking) stay aligned with ground truth without interpolation.

KITTI files: one pose per line, 12 floats (row-major 3×4), or the 13-column "index + 12" variant
whose first column is the frame index (for front ends that pose only some frames).
TUM files: ``timestamp tx ty tz qx qy qz qw``.
Values are written with Python's shortest round-trip float repr, so read→write keeps them exactly.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from evo.core.trajectory import PoseTrajectory3D

from .atomic import atomic_write_text
from .calib import unreadable
from .errors import InputError
from .numeric_text import NotNumbers, numeric_lines
from .pose import invert

__all__ = [
    "from_poses", "poses_of", "frame_indices", "rebase_to_first", "read_kitti", "write_kitti",
    "read_tum", "write_tum", "read_trajectory", "subset",
]


def from_poses(poses, timestamps=None, frame_indices=None, name: str = "") -> PoseTrajectory3D:
    """Build a trajectory from N×4×4 ``T_world_cam``; timestamps default to the frame indices."""
    poses = np.asarray(poses, dtype=np.float64).reshape(-1, 4, 4)
    if len(poses) == 0:
        raise InputError("empty trajectory (no poses)", "check that the front end posed any frame")
    if not np.all(np.isfinite(poses)):
        bad = int(np.argmax(~np.all(np.isfinite(poses), axis=(1, 2))))
        raise InputError(f"trajectory has NaN/inf poses (first at pose {bad})",
                         "fix or drop the broken poses before evaluating")
    idx = np.arange(len(poses)) if frame_indices is None else np.asarray(frame_indices, dtype=np.int64)
    ts = idx.astype(np.float64) if timestamps is None else np.asarray(timestamps, dtype=np.float64)
    traj = PoseTrajectory3D(poses_se3=list(poses), timestamps=ts, meta={"frame_index": idx})
    traj.name = name
    return traj


def poses_of(traj) -> np.ndarray:
    """N×4×4 array of the trajectory's poses."""
    return np.stack(traj.poses_se3)


def frame_indices(traj) -> np.ndarray:
    idx = getattr(traj, "meta", {}).get("frame_index")
    return np.arange(traj.num_poses) if idx is None else np.asarray(idx, dtype=np.int64)


def subset(traj, keep: np.ndarray) -> PoseTrajectory3D:
    """The poses at positions ``keep`` (bool mask or int array), indices and timestamps kept."""
    keep = np.asarray(keep)
    idx = frame_indices(traj)[keep]
    return from_poses(poses_of(traj)[keep], traj.timestamps[keep], idx, traj.name)


def rebase_to_first(traj) -> PoseTrajectory3D:
    """Re-express so that the first pose is the identity (monovo's convention)."""
    P = poses_of(traj)
    return from_poses(invert(P[0])[None] @ P, traj.timestamps, frame_indices(traj), traj.name)


def _load_matrix(path: Path, what: str) -> np.ndarray:
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{what} file not found: {path}", "check the path")
    try:
        text = path.read_text()
    except PermissionError:
        raise unreadable(path, f"{what} file") from None
    rows = []
    try:
        for n, row in numeric_lines(text):
            rows.append(row)
            if not all(np.isfinite(row)):  # float() takes "nan"/"inf": name the file and line here
                raise InputError(f"{path}:{n} has NaN/inf values (pose {len(rows) - 1})",
                                 "fix or drop the broken poses in that file")
    except NotNumbers as err:
        raise InputError(f"{path}:{err.line} is not a line of numbers, so this is not a {what} file",
                         "pass a KITTI (12/13 numbers a line) or TUM (8 numbers a line) trajectory") from None
    if not rows:
        raise InputError(f"{what} file is empty: {path}", "pass a file with at least one pose")
    widths = {len(r) for r in rows}
    if len(widths) != 1:
        raise InputError(f"{path} has lines of different lengths {sorted(widths)}",
                         "every line must have the same number of values")
    return np.array(rows, dtype=np.float64)


def read_kitti(path, timestamps=None, name: str | None = None) -> PoseTrajectory3D:
    """Read a KITTI pose file (12 columns, or 13 with the frame index first).

    ``timestamps``: optional array (e.g. KITTI ``times.txt``) indexed by frame index; else the
    frame index is used as timestamp.
    """
    path = Path(path)
    M = _load_matrix(path, "KITTI trajectory")
    if M.shape[1] == 12:
        idx = np.arange(len(M))
        vals = M
    elif M.shape[1] == 13:
        idx = M[:, 0].astype(np.int64)
        if not np.allclose(M[:, 0], idx):
            raise InputError(f"{path}: first of 13 columns must be an integer frame index",
                             "write 'index r11 r12 r13 tx ... r33 tz' per line")
        vals = M[:, 1:]
    else:
        raise InputError(f"{path} has {M.shape[1]} numbers per line, not a KITTI trajectory (12 or 13)",
                         "use --format tum for 'timestamp tx ty tz qx qy qz qw' files")
    poses = np.tile(np.eye(4), (len(vals), 1, 1))
    poses[:, :3, :4] = vals.reshape(-1, 3, 4)
    ts = None
    if timestamps is not None:
        timestamps = np.asarray(timestamps, dtype=np.float64)
        if idx.max() >= len(timestamps):
            raise InputError(f"{path} has frame index {idx.max()} but only {len(timestamps)} timestamps",
                             "pass the times file of the same sequence")
        ts = timestamps[idx]
    return from_poses(poses, ts, idx, name if name is not None else path.stem)


def _fmt(row) -> str:
    return " ".join(repr(float(x)) for x in row)




def write_kitti(path, traj, with_index: bool = False) -> None:
    """Write KITTI lines; ``with_index`` writes the 13-column "index + 12" variant."""
    P = poses_of(traj)
    idx = frame_indices(traj)
    lines = []
    for k, T in enumerate(P):
        vals = T[:3, :4].reshape(-1)
        lines.append((f"{int(idx[k])} " if with_index else "") + _fmt(vals))
    atomic_write_text(path, "\n".join(lines) + "\n")


def read_tum(path, name: str | None = None) -> PoseTrajectory3D:
    """Read ``timestamp tx ty tz qx qy qz qw`` lines; quaternions are kept as stored."""
    path = Path(path)
    M = _load_matrix(path, "TUM trajectory")
    if M.shape[1] != 8:
        raise InputError(f"{path} has {M.shape[1]} numbers per line, not a TUM trajectory (8)",
                         "use --format kitti for KITTI pose files")
    quat_wxyz = np.roll(M[:, 4:8], 1, axis=1)
    if not np.all(np.isfinite(M)):
        raise InputError(f"{path} has NaN/inf values", "fix or drop the broken poses")
    traj = PoseTrajectory3D(M[:, 1:4], quat_wxyz, M[:, 0], meta={"frame_index": np.arange(len(M))})
    traj.name = name if name is not None else path.stem
    return traj


def write_tum(path, traj) -> None:
    xyz = traj.positions_xyz
    q = np.roll(traj.orientations_quat_wxyz, -1, axis=1)  # wxyz → xyzw
    lines = [_fmt([t, *p, *qq]) for t, p, qq in zip(traj.timestamps, xyz, q)]
    atomic_write_text(path, "\n".join(lines) + "\n")


def read_trajectory(path, fmt: str | None = None, timestamps=None) -> PoseTrajectory3D:
    """Read a KITTI or TUM file; ``fmt=None`` guesses from the number of columns."""
    path = Path(path)
    if fmt is None:
        M = _load_matrix(path, "trajectory")
        fmt = "tum" if M.shape[1] == 8 else "kitti"
    if fmt == "kitti":
        return read_kitti(path, timestamps)
    if fmt == "tum":
        return read_tum(path)
    raise InputError(f"unknown trajectory format {fmt!r}", "use --format kitti or --format tum")
