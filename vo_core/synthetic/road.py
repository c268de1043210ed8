"""The road centre line ``x = f(z)`` on the ground plane, arc length, and poses along it.

Scene frame (internal to the synthetic world): x right, y down, z forward, the ground is the plane
``y = 0`` (so points above ground have y < 0). The centre line is a sum of two seeded sinusoids in
x as a function of z, scaled to the configured peak curvature; headings stay well below 90°, so z
is monotonic along the road and every quantity is a cheap closed-form or table function of z.
Rotations about the vertical axis follow :func:`yaw_rotation`: heading ψ points the camera's z
axis along ``(sin ψ, 0, cos ψ)``.
"""

from __future__ import annotations

import numpy as np

__all__ = ["Road", "yaw_rotation", "pitch_rotation", "roll_rotation"]

_TABLE_STEP_M = 0.05


def yaw_rotation(psi) -> np.ndarray:
    """Rotation about the (down-pointing) y axis; ``R @ [0, 0, 1] = [sin ψ, 0, cos ψ]``."""
    c, s = np.cos(psi), np.sin(psi)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def pitch_rotation(theta) -> np.ndarray:
    """Rotation about the camera x axis (positive = nose up, y down)."""
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def roll_rotation(phi) -> np.ndarray:
    c, s = np.cos(phi), np.sin(phi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


class Road:
    """Centre line ``x = f(z)`` with an arc-length table over ``[z_min, z_max]``."""

    def __init__(self, rng: np.random.Generator, curvature: float, z_min: float, z_max: float):
        self.wavelengths = np.array([rng.uniform(260.0, 420.0), rng.uniform(110.0, 190.0)])
        self.phases = rng.uniform(0.0, 2.0 * np.pi, size=2)
        self.weights = np.array([1.0, 0.45])
        self.omegas = 2.0 * np.pi / self.wavelengths
        # |f''| <= amplitude · Σ w ω²; the bound is reached where the phases align. Scaling by the
        # bound (not by the peak over the driven stretch) keeps the road independent of how far
        # the sequence and its cars reach.
        self.amplitude = curvature / float((self.weights * self.omegas**2).sum())
        self.offset = 0.0
        self.offset = float(self.x(0.0))  # the centre line passes through x = 0 at z = 0
        # Arc-length table on the grid z = k·step, integrated outwards from z = 0 so that the value
        # at any z does not depend on the table's extent (bit-identical scenes for any range).
        k_lo = min(int(np.floor(z_min / _TABLE_STEP_M)), -1)
        k_hi = max(int(np.ceil(z_max / _TABLE_STEP_M)), 1)
        z_pos = np.arange(0, k_hi + 1) * _TABLE_STEP_M
        z_neg = np.arange(0, k_lo - 1, -1) * _TABLE_STEP_M
        s_pos = self._arc_from_zero(z_pos)
        s_neg = -self._arc_from_zero(z_neg)
        self.z_tab = np.concatenate([z_neg[::-1], z_pos[1:]])
        self.s_tab = np.concatenate([s_neg[::-1], s_pos[1:]])

    def _arc_from_zero(self, z: np.ndarray) -> np.ndarray:
        """|arc length| from z[0] = 0 along the grid z (trapezoid rule, monotone z)."""
        ds = np.sqrt(1.0 + self.slope(z) ** 2)
        return np.concatenate([[0.0], np.cumsum(0.5 * (ds[1:] + ds[:-1]) * _TABLE_STEP_M)])

    def x(self, z):
        """Centre line x at forward coordinate z (any shape)."""
        z = np.asarray(z, dtype=np.float64)
        (w0, w1), (o0, o1), (p0, p1) = self.weights, self.omegas, self.phases
        return self.amplitude * (w0 * np.sin(o0 * z + p0) + w1 * np.sin(o1 * z + p1)) - self.offset

    def slope(self, z):
        """dx/dz of the centre line."""
        z = np.asarray(z, dtype=np.float64)
        (w0, w1), (o0, o1), (p0, p1) = self.weights, self.omegas, self.phases
        return self.amplitude * (w0 * o0 * np.cos(o0 * z + p0) + w1 * o1 * np.cos(o1 * z + p1))

    def heading(self, z):
        return np.arctan(self.slope(z))

    def road_coordinates(self, x, z):
        """For ground points (x, z): signed distance right of the centre line (to first order in
        the curvature) and cos, sin of the road heading there."""
        slope = self.slope(z)
        cos = 1.0 / np.sqrt(1.0 + slope**2)
        sin = slope * cos
        return (x - self.x(z)) * cos, cos, sin

    def z_at(self, s):
        """Forward coordinate of the centre-line point at arc length s (table inverse)."""
        return np.interp(s, self.s_tab, self.z_tab)

    def s_at(self, z):
        return np.interp(z, self.z_tab, self.s_tab)

    def frame_at(self, s, lateral: float = 0.0):
        """Point at arc length s shifted ``lateral`` m to the right, and the heading there."""
        z = self.z_at(s)
        psi = self.heading(z)
        point = np.stack([self.x(z) + lateral * np.cos(psi), np.zeros_like(z), z - lateral * np.sin(psi)], -1)
        return point, psi
