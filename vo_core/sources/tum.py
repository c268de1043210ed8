"""TUM RGB-D (``--tum DIR``)::

    DIR/rgb.txt           "timestamp rgb/<timestamp>.png" per line, '#' comments
    DIR/rgb/*.png         640×480 colour
    DIR/groundtruth.txt   "timestamp tx ty tz qx qy qz qw": T_world_cam of the RGB optical frame

Intrinsics: the calibration given (``--calib``), else TUM's published values for the sensor named
by the ``freiburgN`` of rgb.txt's header or the folder name (fr1/fr2 images are distorted, so they
are undistorted like EuRoC's; fr3 images are already undistorted).

Ground truth is associated with TUM ``associate.py``'s rule (nearest within ``tum_max_dt_s``,
0.02 s, one-to-one); frames without a match are dropped (counted in ``describe()``), so every
yielded frame has a pose; the first one is the identity. ``Frame.index`` counts the kept frames. TUM's GT is already camera-to-world of
the optical frame, so no extrinsic is applied.

Sparse copies (like ``shared/data/tum_fr3_long_office_household_sparse``) keep a few of the
listed images in other sub-folders: an image not at its listed path is looked up by file name in
the folder's sub-folders, and entries without an image are skipped (counted in ``describe()``).
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from ..calib import CameraSpec, Undistorter, resolve_camera
from ..camera import Camera
from ..errors import InputError
from ..trajectory import poses_of, read_tum
from .association import AssociationConfig, associate
from .base import SourceOptions
from .images import IMAGE_SUFFIXES, ListedFramesSource, image_size

__all__ = ["TumSource", "TUM_INTRINSICS", "tum_camera", "read_tum_list"]

#: (fx, fy, cx, cy, k1, k2, p1, p2, k3) of the TUM RGB-D sensors, 640×480, from the dataset's
#: "intrinsic camera calibration" page; ``ros`` is the ROS default used when the sensor is unknown.
TUM_INTRINSICS = {
    "fr1": (517.3, 516.5, 318.6, 255.3, 0.2624, -0.9531, -0.0054, 0.0026, 1.1633),
    "fr2": (520.9, 521.0, 325.1, 249.7, 0.2312, -0.7849, -0.0033, -0.0001, 0.9172),
    "fr3": (535.4, 539.2, 320.1, 247.6, 0.0, 0.0, 0.0, 0.0, 0.0),
    "ros": (525.0, 525.0, 319.5, 239.5, 0.0, 0.0, 0.0, 0.0, 0.0),
}


def tum_camera(sensor: str, width: int = 640, height: int = 480) -> Camera:
    """TUM's calibration of ``sensor`` (``fr1``/``fr2``/``fr3``/``ros``), fitted to the image size."""
    from ..calib import fit_to_image

    fx, fy, cx, cy, *dist = TUM_INTRINSICS[sensor]
    cam = Camera.from_params(fx, fy, cx, cy, 640, 480, dist=np.array(dist))
    return fit_to_image(cam, width, height, what=f"TUM {sensor} calibration")


def read_tum_list(path: Path) -> list[tuple[float, str]]:
    """``timestamp filename`` lines of ``rgb.txt``."""
    out = []
    for n, line in enumerate(Path(path).read_text(errors="replace").splitlines(), 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        toks = line.split()
        try:
            out.append((float(toks[0]), toks[1]))
        except (ValueError, IndexError):
            raise InputError(f"{path}:{n} is not a 'timestamp filename' line",
                             "pass a TUM RGB-D folder with its original rgb.txt") from None
    return out


def _sensor_of(folder: Path, list_path: Path) -> str | None:
    header = "\n".join(ln for ln in list_path.read_text(errors="replace").splitlines()[:5] if ln.startswith("#"))
    m = re.search(r"freiburg(\d)", header) or re.search(r"(?:freiburg|fr)(\d)", folder.name)
    return f"fr{m.group(1)}" if m and f"fr{m.group(1)}" in TUM_INTRINSICS else None


class TumSource(ListedFramesSource):
    """Frames of a TUM RGB-D sequence (RGB only).

    Args:
        folder: the sequence folder (``rgb.txt``, ``rgb/``, ``groundtruth.txt``).
        options: stride / max-frames / resize.
        camera: calibration to use instead of TUM's published one (a Camera or ``(w, h)`` spec).
        undistort: remap fr1/fr2 images to the undistorted pinhole camera with the same K.
        config: association tolerance.
    """

    name = "tum"
    vehicle_camera = False  # hand-held: no road at one height under the camera

    def __init__(self, folder, options: SourceOptions | None = None, camera: CameraSpec | None = None,
                 undistort: bool = True, config: AssociationConfig | None = None):
        super().__init__(options)
        self.config = config or AssociationConfig()
        folder = Path(folder)
        if not folder.is_dir():
            raise InputError(f"TUM folder not found: {folder}", "check the --tum path")
        list_path = folder / "rgb.txt"
        if not list_path.is_file():
            raise InputError(f"{folder} has no rgb.txt", "pass a TUM RGB-D sequence folder (rgb.txt, rgb/, groundtruth.txt)")
        self.folder = folder
        entries = read_tum_list(list_path)
        by_name = None  # built only for sparse copies, whose images are not at their listed paths
        stamps, files = [], []
        for t, rel in entries:
            p = folder / rel
            if not p.is_file():
                if by_name is None:
                    by_name = {q.name: q for q in folder.glob("*/*") if q.suffix.lower() in IMAGE_SUFFIXES}
                p = by_name.get(Path(rel).name)
            if p is not None:
                stamps.append(t)
                files.append(p)
        self.frames_listed = len(entries)
        self.frames_without_image = len(entries) - len(files)
        if not files:
            raise InputError(f"none of the {len(entries)} images listed in {list_path} exists",
                             "unpack the sequence's rgb/ folder next to rgb.txt")
        w, h = image_size(files[0])
        for p in files[1:]:
            if image_size(p) != (w, h):
                raise InputError(f"TUM images have mixed sizes: {p.name} is {image_size(p)}, expected {w}x{h}",
                                 "pass the frames of one sequence only")
        self.sensor = _sensor_of(folder, list_path)
        if camera is not None:
            self._cam_raw = resolve_camera(camera, w, h, f"--tum {folder}")
        else:
            self._cam_raw = tum_camera(self.sensor or "ros", w, h)
        self.undistort = bool(undistort) and bool(np.any(self._cam_raw.dist != 0))
        self._undistorter = Undistorter(self._cam_raw) if self.undistort else None

        t = np.array(stamps, dtype=np.float64)
        gt_path = folder / "groundtruth.txt"
        self.gt_path = gt_path if gt_path.is_file() else None
        self._gt = None
        if self.gt_path is not None:
            traj = read_tum(gt_path)
            qi, ri = associate(t, traj.timestamps, self.config.tum_max_dt_s)
            if len(qi) == 0:
                raise InputError(f"no pose of {gt_path} is within {self.config.tum_max_dt_s} s of an image",
                                 "pass the groundtruth.txt of this sequence")
            files, t = [files[k] for k in qi], t[qi]
            self._gt = poses_of(traj)[ri]
        self.frames_without_gt = self.frames_listed - self.frames_without_image - len(files)
        self.files, self._t = files, t

    def describe(self) -> dict:
        return {**super().describe(), "folder": str(self.folder), "sensor": self.sensor,
                "ground_truth": None if self.gt_path is None else str(self.gt_path),
                "frames_listed": self.frames_listed, "frames_without_image": self.frames_without_image,
                "frames_without_gt": self.frames_without_gt}
