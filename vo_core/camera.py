"""Pinhole camera model with an explicit intrinsics contract.

Intrinsics contract (every source obeys it): ``Frame.camera.K`` is valid for ``Frame.image`` *as
yielded* — after any resize or crop the source applied. ``K`` is 3×3 float64 in pixels, origin at the
centre of the top-left pixel (OpenCV convention), bottom row ``0 0 1``. ``dist`` holds the *raw*
image's distortion in the model ``dist_model`` names: ``"radtan"`` (OpenCV radial-tangential
``k1 k2 p1 p2 k3``) or ``"equidistant"`` (OpenCV fisheye / Kalibr ``k1 k2 k3 k4``); sources that
undistort set it to zeros.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from .errors import InputError

#: Distortion models → number of coefficients (OpenCV's order).
DIST_MODELS = {"radtan": 5, "equidistant": 4}


def _K_entry(row: int, col: int, doc: str) -> property:
    """A read-only property: ``float(K[row, col])``."""
    return property(lambda self: float(self.K[row, col]), doc=doc)


@dataclass(frozen=True)
class Camera:
    K: np.ndarray
    width: int
    height: int
    dist: np.ndarray = field(default_factory=lambda: np.zeros(5))
    #: True when K was guessed (``--fov``) rather than calibrated; outputs say so.
    guessed: bool = False
    dist_model: str = "radtan"

    def __post_init__(self):
        K = np.asarray(self.K, dtype=np.float64)
        check_intrinsics(K)
        if self.width <= 0 or self.height <= 0:
            raise InputError(f"camera size must be positive, got {self.width}x{self.height}")
        if self.dist_model not in DIST_MODELS:
            raise InputError(f"distortion model {self.dist_model!r} is not supported",
                             f"use one of: {', '.join(DIST_MODELS)}")
        dist = np.asarray(self.dist, dtype=np.float64).ravel()
        n = DIST_MODELS[self.dist_model]
        if dist.size > n or not np.all(np.isfinite(dist)):
            raise InputError(f"{self.dist_model} distortion takes {n} finite coefficients, got {dist.size}",
                             "check the calibration file")
        object.__setattr__(self, "K", K)
        object.__setattr__(self, "dist", np.pad(dist, (0, n - dist.size)))

    @property
    def distorted(self) -> bool:
        return bool(np.any(self.dist != 0))

    fx = _K_entry(0, 0, "Focal length along x (px).")
    fy = _K_entry(1, 1, "Focal length along y (px).")
    cx = _K_entry(0, 2, "Principal point's x (px).")
    cy = _K_entry(1, 2, "Principal point's y (px).")

    @property
    def size(self) -> tuple[int, int]:
        """(width, height)."""
        return self.width, self.height

    @property
    def K_inv(self) -> np.ndarray:
        return np.linalg.inv(self.K)

    def rescaled(self, width: int, height: int) -> "Camera":
        """Camera for the same image resized to ``width×height``.

        Pixel-centre convention: a pixel centre u maps to ``(u + 0.5)·s − 0.5``, so
        ``cx' = (cx + 0.5)·sx − 0.5``. (Many peers use ``cx·sx``; the difference is a few tenths of a
        pixel and matters for flow/depth consistency at low resolution.)
        """
        sx, sy = width / self.width, height / self.height
        K = self.K.copy()
        K[0, 0] *= sx
        K[0, 1] *= sx
        K[1, 1] *= sy
        K[0, 2] = (K[0, 2] + 0.5) * sx - 0.5
        K[1, 2] = (K[1, 2] + 0.5) * sy - 0.5
        return replace(self, K=K, width=int(width), height=int(height))

    def cropped(self, x0: int, y0: int, width: int, height: int) -> "Camera":
        K = self.K.copy()
        K[0, 2] -= x0
        K[1, 2] -= y0
        return replace(self, K=K, width=int(width), height=int(height))

    def undistorted(self) -> "Camera":
        return replace(self, dist=np.zeros(5), dist_model="radtan")

    def principal_point_problem(self) -> str | None:
        """Why the principal point cannot be this image's (None when it can).

        Real lenses put it near the centre; one beyond the image's own extent from the centre is a
        calibration for another image size or a swapped/mistyped entry, not an off-centre lens.
        """
        w, h = self.width, self.height
        if not (-0.5 * w <= self.cx <= 1.5 * w and -0.5 * h <= self.cy <= 1.5 * h):
            return (f"principal point ({self.cx:g}, {self.cy:g}) lies far outside the {w}x{h} image "
                    f"(allowed: x in [{-0.5 * w:g}, {1.5 * w:g}], y in [{-0.5 * h:g}, {1.5 * h:g}])")
        return None

    @classmethod
    def from_fov(cls, width: int, height: int, fov_deg: float) -> "Camera":
        """Guess K from a horizontal field of view (principal point at the image centre)."""
        if not (10.0 < fov_deg < 170.0):
            raise InputError(f"--fov {fov_deg:g} is outside (10, 170) degrees",
                             "give the horizontal field of view in degrees, e.g. --fov 90")
        f = (width / 2.0) / np.tan(np.radians(fov_deg) / 2.0)
        K = np.array([[f, 0.0, (width - 1) / 2.0], [0.0, f, (height - 1) / 2.0], [0.0, 0.0, 1.0]])
        return cls(K=K, width=width, height=height, guessed=True)

    @classmethod
    def from_params(cls, fx: float, fy: float, cx: float, cy: float, width: int, height: int,
                    dist=None) -> "Camera":
        K = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
        return cls(K=K, width=width, height=height, dist=np.zeros(5) if dist is None else dist)


def check_intrinsics(K: np.ndarray) -> None:
    """InputError unless ``K`` is a finite upper-triangular 3×3 with bottom row ``0 0 1`` and positive
    focal lengths.

    K[2, 2] ≠ 1 is refused, not normalised: a 3×3 K file is written with 1 there, and dividing by a
    mistyped entry would silently rescale both focal lengths.
    """
    if K.shape != (3, 3) or not np.all(np.isfinite(K)):
        raise InputError(f"camera matrix must be a finite 3×3 matrix, got shape {K.shape}",
                         "check the calibration file")
    if K[0, 0] <= 0 or K[1, 1] <= 0:
        what = "a singular" if K[0, 0] == 0 or K[1, 1] == 0 else "an invalid"
        raise InputError(f"calibration gives {what} camera matrix: focal lengths must be positive "
                         f"(fx={K[0, 0]:g}, fy={K[1, 1]:g})",
                         "pass a calibration with positive focal lengths (--calib FILE) or use --fov DEG")
    tol = 1e-9 * max(1.0, float(np.abs(K).max()))
    if abs(K[2, 2] - 1.0) > 1e-9 or max(abs(K[2, 0]), abs(K[2, 1]), abs(K[1, 0])) > tol:
        raise InputError(f"camera matrix rows must be [fx s cx; 0 fy cy; 0 0 1], got bottom row "
                         f"[{K[2, 0]:g} {K[2, 1]:g} {K[2, 2]:g}] and K[1,0]={K[1, 0]:g}",
                         "fix the calibration (a scaled K: divide it by its K[2,2]; KITTI P matrices are "
                         "normalised when read)")
