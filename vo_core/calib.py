"""Reading camera intrinsics from the calibration files users actually have.

:func:`load_camera` recognises, by content rather than by file name:

* KITTI odometry/object ``calib.txt``: keyed lines ``P0: …`` … ``P3: …`` (12 numbers, a 3×4
  projection matrix each); ``cam`` picks ``P{cam}``;
* KITTI raw ``calib_cam_to_cam.txt``: ``P_rect_0N`` with the rectified size ``S_rect_0N``;
  ``cam`` picks N (the rectified images of ``image_0N`` use these);
* bare KITTI projection lines: 12 numbers a line, no keys (``calib_P0P1.txt``); line ``cam`` is
  used, so the default is the first line;
* a 3×3 K as text (three lines of three numbers, or nine numbers on one line);
* YAML: OpenCV ``FileStorage`` / ROS ``camera_info`` (``camera_matrix``,
  ``distortion_coefficients``, ``image_width``/``image_height``), EuRoC ``sensor.yaml``
  (``intrinsics: [fu, fv, cu, cv]``, radial-tangential ``distortion_coefficients``,
  ``resolution: [w, h]``), a Kalibr camchain (``cam0:``, ``cam1:`` … nested, ``distortion_coeffs``;
  ``cam`` picks ``camN``) and ORB-SLAM2/3 settings (``Camera.fx`` / ``Camera1.fx`` …,
  ``Camera.type: PinHole`` or ``KannalaBrandt8``);
* COLMAP ``cameras.txt`` (SIMPLE_PINHOLE, PINHOLE, SIMPLE_RADIAL, RADIAL, OPENCV, OPENCV_FISHEYE; ``cam``
  picks the N-th listed camera).

Image size: KITTI files carry no size (except ``S_rect``), so the caller passes the size of the
images the calibration will be used with. When a file does carry a size and the images differ, K
is rescaled if the aspect ratio agrees (a downscaled video of the calibrated camera) and rejected
otherwise.

Every problem raises :class:`~vo_core.errors.InputError` naming the file and the fix.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Callable, Union

import numpy as np

from .camera import Camera, check_intrinsics
from .errors import InputError
from .numeric_text import NotNumbers, numeric_lines

__all__ = [
    "load_camera", "read_calibration", "resolve_camera", "fit_to_image", "camera_spec", "CameraSpec", "fov_warning",
    "k_from_projection", "read_keyed_matrices", "parse_yaml", "numbers", "unreadable", "Undistorter",
]

#: A fixed camera, or a function building one once the image size is known (``--fov``, bare K).
CameraSpec = Union[Camera, Callable[[int, int], Camera]]

# Aspect ratios closer than this are "the same camera, resized" (1241×376 vs an even-width
# 1240×376 video re-encode is 0.08 %); beyond it a calibration belongs to another sensor mode.
_ASPECT_TOLERANCE = 0.01


def fov_warning(fov_deg: float | None = None) -> str:
    """The warning a command prints once when K was guessed with ``--fov`` (no ``warning:`` prefix)."""
    what = "--fov" if fov_deg is None else f"--fov {fov_deg:g}"
    return (f"intrinsics guessed from {what} (principal point at the image centre, no distortion); "
            "metric accuracy needs a real calibration (--calib FILE)")


def k_from_projection(P: np.ndarray) -> np.ndarray:
    """3×3 K of a 3×4 projection matrix ``P = K [R | t]``.

    Rectified KITTI matrices have ``R = I`` so K is the left 3×3 block; general matrices are
    RQ-decomposed (OpenCV) and normalised so that ``K[2, 2] = 1``.
    """
    P = np.asarray(P, dtype=np.float64).reshape(3, 4)
    M = P[:, :3]
    if np.allclose(np.tril(M, -1), 0.0, atol=1e-9 * max(1.0, np.abs(M).max())):
        K = M.copy()
    else:
        import cv2
        K = cv2.decomposeProjectionMatrix(P)[0]
    if abs(K[2, 2]) < 1e-12:
        return K  # singular; Camera() rejects it with the standard message
    return K / K[2, 2]


def read_keyed_matrices(path: Path) -> dict[str, np.ndarray]:
    """``key: n1 n2 …`` lines → {key: float array}; lines whose values are not numbers
    (``calib_time: 09-Jan-2012 13:57:47``) are skipped."""
    out: dict[str, np.ndarray] = {}
    for line in _read_text(path, "calibration").splitlines():
        key, sep, rest = line.partition(":")
        if not sep:
            continue
        try:
            out[key.strip()] = np.array([float(v) for v in rest.split()], dtype=np.float64)
        except ValueError:
            continue
    return out


def _numeric_rows(path: Path) -> list[list[float]] | None:
    """The numbers of each line of ``path``, or None when it is not a file of numbers."""
    try:
        return [row for _, row in numeric_lines(_read_text(path, "calibration"))]
    except NotNumbers:
        return None


def parse_yaml(path: Path) -> dict:
    """Parse OpenCV-flavoured YAML (``%YAML:1.0`` header, ``!!opencv-matrix`` tags) with PyYAML.

    ``!!opencv-matrix`` nodes stay mappings (``rows``, ``cols``, ``data``): their numbers are
    converted where the key is known, so a non-numeric entry is reported by file and key.
    """
    import yaml

    class _Loader(yaml.SafeLoader):
        pass

    _Loader.add_constructor("tag:yaml.org,2002:opencv-matrix",
                            lambda loader, node: loader.construct_mapping(node, deep=True))
    text = _read_text(path, "calibration")
    # OpenCV writes "%YAML:1.0", which is not a valid YAML directive for PyYAML.
    text = re.sub(r"^%YAML[: ]?1\.\d+\s*\n", "", text)
    try:
        data = yaml.load(text, Loader=_Loader)
    except yaml.YAMLError as err:
        first = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise InputError(f"{path} is not valid YAML ({first})",
                         "pass an OpenCV/ROS/EuRoC camera YAML, a KITTI calib.txt or a 3×3 K file") from None
    if not isinstance(data, dict):
        raise InputError(f"{path} is YAML but not a mapping of calibration keys",
                         "pass an OpenCV/ROS/EuRoC camera YAML with camera_matrix or intrinsics")
    return data


def unreadable(path, what: str) -> InputError:
    """The one-line error for a file or folder this user may not read (raise it ``from None``)."""
    mode = "u+rx" if Path(path).is_dir() else "u+r"
    return InputError(f"permission denied reading {what} {path}",
                      f"make it readable for this user (chmod {mode} {path}) or pass a readable copy")


def _read_text(path: Path, what: str) -> str:
    """The file's text; an unreadable file is an InputError naming it (not a PermissionError)."""
    try:
        return Path(path).read_text(errors="replace")
    except PermissionError:
        raise unreadable(path, f"{what} file") from None


def numbers(value, what: str, path: Path) -> np.ndarray:
    """``value`` (a number, a list, or an OpenCV/ROS ``{data: [...]}`` mapping) as a float array;
    anything non-numeric is an InputError naming the file and the key."""
    if isinstance(value, dict) and "data" in value:  # ROS camera_info / OpenCV matrix node
        value = value["data"]
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        flat = value if isinstance(value, (list, tuple)) else [value]
        bad = next((v for v in np.ravel(np.asarray(flat, dtype=object)) if not _is_number(v)), value)
        raise InputError(f"{path}: {what} holds a non-numeric value {bad!r}",
                         f"write only numbers in {what} of the calibration file") from None
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{path}: {what} holds a non-finite value (nan/inf)", f"fix {what} in the calibration file")
    return arr


def _is_number(v) -> bool:
    try:
        float(v)
        return not isinstance(v, bool)
    except (TypeError, ValueError):
        return False


def _as_matrix(value, shape, what: str, path: Path) -> np.ndarray:
    arr = numbers(value, what, path)
    if arr.size != int(np.prod(shape)):
        raise InputError(f"{path}: {what} has {arr.size} values, expected {int(np.prod(shape))}",
                         "fix the calibration file")
    return arr.reshape(shape)


def _size(w, h, what: str, path: Path) -> tuple[int, int]:
    wh = numbers([w, h], what, path)
    if np.any(wh <= 0) or np.any(wh != np.round(wh)):
        raise InputError(f"{path}: {what} {wh[0]:g}x{wh[1]:g} is not a positive whole image size",
                         "fix the image size in the calibration file")
    return int(wh[0]), int(wh[1])


#: Names of the distortion models, as calibration tools write them → monovo's model (camera.DIST_MODELS).
_DIST_MODEL_NAMES = {
    "radial-tangential": "radtan", "radtan": "radtan", "plumb_bob": "radtan", "rational_polynomial": "radtan",
    "none": "radtan", "equidistant": "equidistant", "fisheye": "equidistant", "kannala-brandt": "equidistant",
    "kannala_brandt": "equidistant", "kb4": "equidistant",
}


def _distortion(data: dict, path: Path) -> tuple[np.ndarray, str]:
    """(coefficients, model) of a calibration YAML; unsupported models are refused, never mis-applied."""
    name = str(data.get("distortion_model", "radial-tangential")).strip().lower()
    model = _DIST_MODEL_NAMES.get(name)
    if model is None:
        raise InputError(f"{path}: distortion model {name!r} is not supported",
                         "monovo undistorts radial-tangential (plumb_bob) and equidistant (fisheye) lenses; "
                         "undistort the images first and pass a calibration without distortion")
    key = next((k for k in ("distortion_coefficients", "distortion_coeffs") if k in data), "dist_coeffs")
    d = numbers(data.get(key, []), key, path).ravel()
    if model == "equidistant":
        if d.size != 4:
            raise InputError(f"{path}: the equidistant (fisheye) model takes 4 coefficients k1..k4, got {d.size}",
                             "write distortion_coefficients: [k1, k2, k3, k4]")
        return d, model
    if d.size > 5 and np.any(d[5:] != 0):
        raise InputError(f"{path}: {d.size} distortion coefficients (rational model) are not supported",
                         "use the radial-tangential model (k1 k2 p1 p2 [k3])")
    out = np.zeros(5)
    out[: min(5, d.size)] = d[:5]
    return out, model


def _camera_from_yaml(path: Path, data: dict, cam: int):
    cams = sorted(k for k in data if re.fullmatch(r"cam\d+", str(k)))
    if cams and isinstance(data[cams[0]], dict):  # Kalibr camchain: cam0:, cam1: ... nested
        key = f"cam{cam}"
        if key not in data:
            raise InputError(f"{path} has no {key}", f"pick one of {', '.join(cams)} with --cam N")
        return _camera_from_yaml(path, data[key], 0)
    prefix = next((p for p in ("Camera1.", "Camera.") if f"{p}fx" in data), None)
    if prefix is not None:  # ORB-SLAM2/3 settings
        return _camera_from_orbslam(path, data, prefix, cam)
    if cam != 0:
        raise InputError(f"{path} holds one camera, but --cam {cam} was asked for",
                         "drop --cam or pass the calibration of that camera")
    if "camera_matrix" in data:
        K = _as_matrix(data["camera_matrix"], (3, 3), "camera_matrix", path)
        dist, model = _distortion(data, path)
        size = None
        if "image_width" in data and "image_height" in data:
            size = _size(data["image_width"], data["image_height"], "image_width/image_height", path)
        return K, dist, model, size
    if "intrinsics" in data:  # EuRoC / Kalibr-style sensor.yaml
        model = str(data.get("camera_model", "pinhole"))
        if model != "pinhole":
            raise InputError(f"{path}: camera model {model} is not supported",
                             "monovo reads pinhole cameras (radial-tangential or equidistant distortion)")
        fu, fv, cu, cv = _as_matrix(data["intrinsics"], (4,), "intrinsics", path)
        K = np.array([[fu, 0.0, cu], [0.0, fv, cv], [0.0, 0.0, 1.0]])
        dist, dmodel = _distortion(data, path)
        size = None
        if "resolution" in data:
            w, h = _as_matrix(data["resolution"], (2,), "resolution", path)
            size = _size(w, h, "resolution", path)
        return K, dist, dmodel, size
    raise InputError(f"{path} has neither camera_matrix nor intrinsics",
                     "pass an OpenCV/ROS camera YAML (camera_matrix, distortion_coefficients) "
                     "or a EuRoC sensor.yaml (intrinsics, distortion_coefficients)")


def _camera_from_orbslam(path: Path, data: dict, prefix: str, cam: int):
    """ORB-SLAM2 (``Camera.fx``) / ORB-SLAM3 (``Camera1.fx``, ``Camera.type``) settings YAML."""
    if cam != 0 and prefix == "Camera.":
        raise InputError(f"{path} holds one camera, but --cam {cam} was asked for", "drop --cam")
    if cam not in (0, 1) and prefix == "Camera1.":
        raise InputError(f"{path}: ORB-SLAM3 settings hold Camera1 and Camera2, not --cam {cam}", "use --cam 0 or 1")
    p = f"Camera{cam + 1}." if prefix == "Camera1." else prefix
    kind = str(data.get("Camera.type", "PinHole")).strip().lower()
    if kind not in ("pinhole", "kannalabrandt8"):
        raise InputError(f"{path}: Camera.type {data.get('Camera.type')!r} is not supported",
                         "monovo reads PinHole and KannalaBrandt8 (fisheye) cameras")

    def num(name, default=None):
        if f"{p}{name}" not in data:
            if default is None:
                raise InputError(f"{path} has no {p}{name}", "write the ORB-SLAM settings of a pinhole camera")
            return default
        return float(numbers(data[f"{p}{name}"], f"{p}{name}", path).ravel()[0])

    K = np.array([[num("fx"), 0.0, num("cx")], [0.0, num("fy"), num("cy")], [0.0, 0.0, 1.0]])
    if kind == "kannalabrandt8":
        dist, model = np.array([num(k, 0.0) for k in ("k1", "k2", "k3", "k4")]), "equidistant"
    else:
        dist, model = np.array([num(k, 0.0) for k in ("k1", "k2", "p1", "p2", "k3")]), "radtan"
    size = None
    for w, h in ((f"{p}width", f"{p}height"), ("Camera.width", "Camera.height")):
        if w in data and h in data:
            size = _size(data[w], data[h], f"{w}/{h}", path)
            break
    return K, dist, model, size


#: COLMAP camera models (cameras.txt) monovo reads: parameter names in COLMAP's order.
_COLMAP_MODELS = {
    "SIMPLE_PINHOLE": ("f", "cx", "cy"), "PINHOLE": ("fx", "fy", "cx", "cy"),
    "SIMPLE_RADIAL": ("f", "cx", "cy", "k1"), "RADIAL": ("f", "cx", "cy", "k1", "k2"),
    "OPENCV": ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2"),
    "OPENCV_FISHEYE": ("fx", "fy", "cx", "cy", "k1", "k2", "k3", "k4"),
}


def _camera_from_colmap(path: Path, lines: list[str], cam: int):
    """COLMAP ``cameras.txt``: ``CAMERA_ID MODEL WIDTH HEIGHT PARAMS…``; ``cam`` picks the N-th camera."""
    if cam >= len(lines):
        raise InputError(f"{path} lists {len(lines)} camera(s), so there is no camera {cam}",
                         f"use --cam 0..{len(lines) - 1}")
    fields = lines[cam].split()
    model = fields[1]
    if model not in _COLMAP_MODELS:
        raise InputError(f"{path}: COLMAP camera model {model} is not supported",
                         f"use one of {', '.join(_COLMAP_MODELS)} (or undistort the images with COLMAP first)")
    names = _COLMAP_MODELS[model]
    values = numbers(fields[4:], f"camera {fields[0]} parameters", path).ravel()
    if values.size != len(names):
        raise InputError(f"{path}: camera {fields[0]} ({model}) has {values.size} parameters, expected {len(names)}",
                         "fix the cameras.txt line")
    v = dict(zip(names, values))
    fx, fy = v.get("fx", v.get("f")), v.get("fy", v.get("f"))
    K = np.array([[fx, 0.0, v["cx"]], [0.0, fy, v["cy"]], [0.0, 0.0, 1.0]])
    if model == "OPENCV_FISHEYE":
        dist, dmodel = np.array([v["k1"], v["k2"], v["k3"], v["k4"]]), "equidistant"
    else:
        dist, dmodel = np.array([v.get("k1", 0.0), v.get("k2", 0.0), v.get("p1", 0.0), v.get("p2", 0.0), 0.0]), "radtan"
    return K, dist, dmodel, _size(fields[2], fields[3], "WIDTH/HEIGHT", path)


def _camera_from_text(path: Path, cam: int):
    body = [ln.strip() for ln in _read_text(path, "calibration").splitlines() if ln.strip() and not ln.startswith("#")]
    if body and all(re.fullmatch(r"\d+\s+[A-Z_]+\s+\d+\s+\d+(\s+\S+)+", ln) for ln in body):
        return _camera_from_colmap(path, body, cam)

    keyed = read_keyed_matrices(path)
    kitti_keys = sorted(k for k in keyed if re.fullmatch(r"P\d", k))
    rect_keys = sorted(k for k in keyed if re.fullmatch(r"P_rect_\d\d", k))
    if rect_keys:  # KITTI raw calib_cam_to_cam.txt
        key = f"P_rect_{cam:02d}"
        if key not in keyed:
            raise InputError(f"{path} has no {key}", f"pick one of {', '.join(rect_keys)} with --cam N")
        P = _as_matrix(keyed[key], (3, 4), key, path)
        size_key = f"S_rect_{cam:02d}"
        size = None
        if size_key in keyed and keyed[size_key].size == 2:
            size = (int(round(keyed[size_key][0])), int(round(keyed[size_key][1])))
        return k_from_projection(P), np.zeros(5), "radtan", size
    if kitti_keys:  # KITTI odometry / object calib.txt
        key = f"P{cam}"
        if key not in keyed:
            raise InputError(f"{path} has no {key}", f"pick one of {', '.join(kitti_keys)} with --cam N")
        return k_from_projection(_as_matrix(keyed[key], (3, 4), key, path)), np.zeros(5), "radtan", None
    rows = _numeric_rows(path)
    if not rows:
        raise InputError(f"cannot parse calibration {path}",
                         "pass a KITTI calib.txt (P0: …), KITTI projection lines (12 numbers a line), "
                         "a 3×3 K as text, or an OpenCV/EuRoC YAML")
    widths = {len(r) for r in rows}
    if widths == {12}:  # bare KITTI projection lines, line N = camera N
        if cam >= len(rows):
            raise InputError(f"{path} has {len(rows)} projection lines, so there is no camera {cam}",
                             f"use --cam 0..{len(rows) - 1}")
        return k_from_projection(np.array(rows[cam])), np.zeros(5), "radtan", None
    if cam != 0:
        raise InputError(f"{path} holds one camera matrix, but --cam {cam} was asked for",
                         "drop --cam or pass the calibration of that camera")
    if widths == {3} and len(rows) == 3:
        return np.array(rows, dtype=np.float64), np.zeros(5), "radtan", None
    if len(rows) == 1 and len(rows[0]) == 9:
        return np.array(rows[0], dtype=np.float64).reshape(3, 3), np.zeros(5), "radtan", None
    raise InputError(f"cannot parse calibration {path}: {len(rows)} lines of {sorted(widths)} numbers",
                     "pass a KITTI calib.txt (P0: …), KITTI projection lines (12 numbers a line), "
                     "a 3×3 K as text, or an OpenCV/EuRoC YAML")


def fit_to_image(camera: Camera, width: int, height: int, what: str = "calibration") -> Camera:
    """The camera for images of ``width×height``: as is, rescaled (same aspect), or an InputError."""
    if (camera.width, camera.height) == (width, height):
        return camera
    a_cal, a_img = camera.width / camera.height, width / height
    if abs(a_cal / a_img - 1.0) > _ASPECT_TOLERANCE:
        raise InputError(f"{what} is for {camera.width}x{camera.height} images but the input is "
                         f"{width}x{height} (another aspect ratio)",
                         "pass the calibration of this camera mode, or --fov DEG")
    return camera.rescaled(width, height)


def read_calibration(path, cam: int = 0) -> tuple[np.ndarray, np.ndarray, tuple[int, int] | None]:
    """``(K 3×3, dist, (width, height) or None)`` as stored in a calibration file.

    K is checked (finite, bottom row 0 0 1, positive focal lengths) here, so every caller fails early.
    """
    K, dist, _, size = _read(path, cam)
    return K, dist, size


def _read(path, cam: int):
    """``(K, dist, distortion model, size or None)`` of a calibration file, K checked."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"calibration file not found: {path}", "check the --calib path")
    cam = 0 if cam is None else int(cam)
    if cam < 0:
        raise InputError(f"--cam must be >= 0, got {cam}")
    head = _read_text(path, "calibration")[:4096]
    if path.suffix.lower() in (".yaml", ".yml") or head.lstrip().startswith("%YAML"):
        K, dist, model, size = _camera_from_yaml(path, parse_yaml(path), cam)
    else:
        K, dist, model, size = _camera_from_text(path, cam)
    try:
        check_intrinsics(K)
    except InputError as err:
        raise InputError(f"{path}: {err}") from None
    return K, dist, model, size


def load_camera(path, cam: int = 0, image_size: tuple[int, int] | None = None) -> Camera:
    """Camera from a calibration file (formats in the module docstring).

    Args:
        path: calibration file.
        cam: camera index in files holding several (KITTI ``P{cam}`` / ``P_rect_0{cam}`` / line
            ``cam`` of bare projection lines); must be 0 for single-camera files.
        image_size: ``(width, height)`` of the images it will be used with. Needed for files that
            carry no size (KITTI); files with a size are fitted to it (:func:`fit_to_image`).

    A principal point far outside the image is refused (:meth:`Camera.principal_point_problem`).
    """
    K, dist, model, size = _read(path, cam)
    if size is None:
        if image_size is None:
            raise InputError(f"{path} does not say the image size", "pass image_size=(width, height)")
        size = image_size
    try:
        camera = Camera(K=K, width=int(size[0]), height=int(size[1]), dist=dist, dist_model=model)
    except InputError as err:
        raise InputError(f"{path}: {err}") from None
    if image_size is not None:
        camera = fit_to_image(camera, int(image_size[0]), int(image_size[1]), what=str(path))
    problem = camera.principal_point_problem()
    if problem is not None:
        raise InputError(f"{path}: {problem}",
                         "check cx/cy in the calibration (and that it is for this camera and image size)")
    return camera


def camera_spec(calib=None, cam: int = 0, fov: float | None = None) -> CameraSpec | None:
    """What ``--calib``/``--fov`` ask for, as a function of the image size (None when neither).

    Validated now (missing file, unparseable or singular K, ``--fov`` range) so that errors come
    before any frame is read; the camera is built for the real size once the source knows it.
    """
    if calib is not None and fov is not None:
        raise InputError("both --calib and --fov were given", "pass only one: a calibration or a field of view")
    if fov is not None:
        fov = float(fov)
        Camera.from_fov(100, 100, fov)  # range check now
        return lambda w, h: Camera.from_fov(w, h, fov)
    if calib is not None:
        read_calibration(calib, cam)
        return lambda w, h: load_camera(calib, cam, (w, h))
    return None


def resolve_camera(spec: CameraSpec | None, width: int, height: int, source: str) -> Camera:
    """Camera for a source's raw ``width×height`` images from a :data:`CameraSpec`."""
    if spec is None:
        raise InputError(f"{source} needs camera intrinsics",
                         "pass --calib FILE (KITTI/OpenCV/EuRoC calibration or a 3×3 K) or --fov DEG")
    if isinstance(spec, Camera):
        return fit_to_image(spec, width, height, what="the given camera")
    return spec(width, height)


class Undistorter:
    """Remaps raw images of a distorted camera (radial-tangential or equidistant/fisheye) to the
    pinhole camera with the same K; the maps are built once, here.

    Keeping K (rather than ``getOptimalNewCameraMatrix``) is what the EuRoC/TUM pipelines of ORB-SLAM
    and DSO-style peers feed their front ends; borders that map outside the raw image become black.
    """

    def __init__(self, camera: Camera):
        import cv2

        self.camera = camera
        self.active = camera.distorted
        if self.active:
            size = (camera.width, camera.height)
            if camera.dist_model == "equidistant":
                self._maps = cv2.fisheye.initUndistortRectifyMap(camera.K, camera.dist.reshape(4, 1), np.eye(3),
                                                                 camera.K, size, cv2.CV_16SC2)
            else:
                self._maps = cv2.initUndistortRectifyMap(camera.K, camera.dist, None, camera.K, size, cv2.CV_16SC2)

    def __call__(self, image: np.ndarray) -> np.ndarray:
        """H×W[×3] uint8 raw image → undistorted image of the same size."""
        if not self.active:
            return image
        import cv2
        return cv2.remap(image, self._maps[0], self._maps[1], interpolation=cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_CONSTANT)

    def describe(self) -> dict:
        """What summary.json records: the raw camera's model and coefficients, and that frames were remapped."""
        return {"model": self.camera.dist_model if self.active else "none",
                "coefficients": self.camera.dist.tolist(), "undistorted": self.active}
