"""EuRoC MAV (``--euroc DIR``), ASL folder layout::

    DIR/mav0/cam0/data.csv          "#timestamp [ns],filename"
    DIR/mav0/cam0/data/<ns>.png     752×480 gray, 20 Hz
    DIR/mav0/cam0/sensor.yaml       intrinsics [fu, fv, cu, cv], radtan distortion, T_BS (cam → body)
    DIR/mav0/state_groundtruth_estimate0/data.csv   body pose p_RS_R, q_RS (w x y z), 200 Hz

Frames are undistorted with OpenCV to the pinhole camera with the same K (the yielded camera has
zero distortion). Ground truth, when present (the ASL csv above, or a TUM-format body-pose file
passed as ``gt``), is associated by nearest timestamp within ``euroc_max_dt_s`` and converted from
body to camera: ``T_world_cam = T_world_body @ T_body_cam`` with ``T_body_cam = T_BS`` of the
camera's sensor.yaml. Frames without a pose within the tolerance are dropped (counted in
``describe()``), so every yielded frame has ground truth; the first one is the identity.
``Frame.index`` counts the kept frames.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..calib import Undistorter, load_camera, parse_yaml
from ..errors import InputError
from ..trajectory import poses_of, read_tum
from .association import AssociationConfig, associate
from .base import SourceOptions
from .images import ListedFramesSource, image_size

__all__ = ["EurocSource", "read_asl_groundtruth", "pose_from_quaternion", "find_mav0"]


def pose_from_quaternion(t, q_wxyz) -> np.ndarray:
    """4×4 pose from a translation (3,) and a unit quaternion ``(w, x, y, z)`` (normalised here)."""
    w, x, y, z = np.asarray(q_wxyz, dtype=np.float64) / np.linalg.norm(q_wxyz)
    R = np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = np.asarray(t, dtype=np.float64).reshape(3)
    return T


def _read_ns_csv(path: Path, min_cols: int, what: str) -> list[list[str]]:
    rows = []
    for n, line in enumerate(path.read_text().splitlines(), 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        toks = [t.strip() for t in line.split(",")]
        if len(toks) < min_cols or not toks[0].isdigit():
            raise InputError(f"{path}:{n} is not a {what} line", f"expected '<timestamp ns>,…' with {min_cols}+ columns")
        rows.append(toks)
    if not rows:
        raise InputError(f"{path} is empty", f"pass a {what} file with at least one row")
    return rows


def read_asl_groundtruth(path) -> tuple[np.ndarray, np.ndarray]:
    """ASL ``state_groundtruth_estimate0/data.csv`` → (timestamps s (N,), T_world_body N×4×4)."""
    path = Path(path)
    rows = _read_ns_csv(path, 8, "EuRoC ground-truth")
    t = np.array([int(r[0]) for r in rows], dtype=np.int64) / 1e9
    vals = np.array([[float(v) for v in r[1:8]] for r in rows])
    poses = np.stack([pose_from_quaternion(v[:3], v[3:7]) for v in vals])
    return t, poses


def find_mav0(path: Path, cam: int) -> Path:
    """The ``mav0`` folder of a EuRoC sequence given it or its parent."""
    path = Path(path)
    if not path.is_dir():
        raise InputError(f"EuRoC folder not found: {path}", "check the --euroc path")
    if (path / "mav0").is_dir():
        return path / "mav0"
    if (path / f"cam{cam}").is_dir():
        return path
    raise InputError(f"{path} is not a EuRoC sequence (no mav0/cam{cam})",
                     "pass the sequence folder holding mav0/ (ASL layout) or mav0 itself")


class EurocSource(ListedFramesSource):
    """Frames of one EuRoC camera.

    Args:
        path: the sequence folder (holding ``mav0/``) or ``mav0`` itself.
        cam: 0 (left, default) or 1.
        options: stride / max-frames / resize.
        undistort: remap frames to the undistorted pinhole camera (default). With False, frames are
            raw and the camera carries the radtan coefficients.
        gt: ground-truth file of body poses: an ASL ``data.csv`` or a TUM ``t tx ty tz qx qy qz qw``
            file; default ``mav0/state_groundtruth_estimate0/data.csv`` when it exists.
        config: association tolerance.
    """

    name = "euroc"
    vehicle_camera = False  # a MAV: no road at one height under the camera

    def __init__(self, path, cam: int = 0, options: SourceOptions | None = None, undistort: bool = True,
                 gt=None, config: AssociationConfig | None = None):
        super().__init__(options)
        self.config = config or AssociationConfig()
        self.mav0 = find_mav0(Path(path), cam)
        self.cam_index = int(cam)
        cam_dir = self.mav0 / f"cam{cam}"
        for needed in (cam_dir / "data.csv", cam_dir / "sensor.yaml"):
            if not needed.is_file():
                raise InputError(f"{needed} not found", "pass a complete EuRoC sequence in the ASL layout")
        rows = _read_ns_csv(cam_dir / "data.csv", 2, "EuRoC camera")
        files = [cam_dir / "data" / r[1] for r in rows]
        missing = [p for p in files if not p.is_file()]
        if missing:
            raise InputError(f"{len(missing)} images listed in {cam_dir / 'data.csv'} are missing (first {missing[0]})",
                             "re-extract the sequence, or trim data.csv to the images present")
        t_ns = np.array([int(r[0]) for r in rows], dtype=np.int64)
        w, h = image_size(files[0])
        for p in files[1:]:
            if image_size(p) != (w, h):
                raise InputError(f"EuRoC images have mixed sizes: {p.name} is {image_size(p)}, expected {w}x{h}",
                                 "pass the frames of one camera only")
        self._cam_raw = load_camera(cam_dir / "sensor.yaml", 0, (w, h))
        yaml_data = parse_yaml(cam_dir / "sensor.yaml")
        self.T_body_cam = self._matrix4(yaml_data, "T_BS", cam_dir / "sensor.yaml")
        self.undistort = bool(undistort)
        self._undistorter = Undistorter(self._cam_raw) if self.undistort else None

        gt_path = Path(gt) if gt is not None else self.mav0 / "state_groundtruth_estimate0" / "data.csv"
        self.gt_path = gt_path if (gt is not None or gt_path.is_file()) else None
        self.frames_listed = len(files)
        self._gt = None
        if self.gt_path is not None:
            t_gt, T_world_body = self._read_gt(self.gt_path)
            qi, ri = associate(t_ns / 1e9, t_gt, self.config.euroc_max_dt_s)
            if len(qi) == 0:
                raise InputError(f"no ground-truth pose of {self.gt_path} is within {self.config.euroc_max_dt_s} s "
                                 f"of a frame of {cam_dir}",
                                 "pass the ground truth of this sequence (body poses, seconds or ns stamps)")
            files, t_ns = [files[k] for k in qi], t_ns[qi]
            self._gt = T_world_body[ri] @ self.T_body_cam[None]
        self.files = files
        self._t = t_ns / 1e9
        self.frames_without_gt = self.frames_listed - len(files)

    @staticmethod
    def _matrix4(data: dict, key: str, path: Path) -> np.ndarray:
        if key not in data:
            raise InputError(f"{path} has no {key}", "pass the sensor.yaml of the EuRoC camera")
        m = data[key]
        vals = m["data"] if isinstance(m, dict) else m
        T = np.asarray(vals, dtype=np.float64)
        if T.size != 16:
            raise InputError(f"{path}: {key} has {T.size} values, expected 16", "fix the sensor.yaml")
        return T.reshape(4, 4)

    def _read_gt(self, path: Path) -> tuple[np.ndarray, np.ndarray]:
        if not path.is_file():
            raise InputError(f"ground-truth file not found: {path}", "check the --gt path")
        first = next((ln for ln in path.read_text().splitlines() if ln.strip() and not ln.startswith("#")), "")
        if "," in first:  # ASL csv: T_world_S of the tracked sensor; its own T_BS maps S → body
            t, T_world_S = read_asl_groundtruth(path)
            yaml_path = path.parent / "sensor.yaml"
            T_BS = self._matrix4(parse_yaml(yaml_path), "T_BS", yaml_path) if yaml_path.is_file() else np.eye(4)
            return t, T_world_S @ np.linalg.inv(T_BS)[None]
        traj = read_tum(path)
        return np.asarray(traj.timestamps, dtype=np.float64), poses_of(traj)

    def describe(self) -> dict:
        return {**super().describe(), "mav0": str(self.mav0), "cam": self.cam_index,
                "undistorted": self.undistort,
                "ground_truth": None if self.gt_path is None else str(self.gt_path),
                "frames_listed": self.frames_listed, "frames_without_gt": self.frames_without_gt}
