"""Landmarks of the bundle-adjustment back end: the front end's tracks gathered per scene point.

No GTSAM here: the bookkeeping (which keyframe saw which track where), the batch triangulation of
new landmarks from the refined keyframe poses and the vectorised reprojection used to gate
outliers. Poses follow :mod:`vo_core.pose` (``T_world_cam``: camera → world, x right, y down, z
forward); pixels are N×2 (u right, v down).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["Landmark", "LandmarkTable", "project", "triangulate_midpoint", "bearings_world"]


@dataclass
class Landmark:
    """One scene point: its track id, where keyframes saw it and (once triangulated) where it is.

    Attributes:
        track_id: the front end's id (``TrackObservations.track_ids``).
        obs: keyframe position (0, 1, ... in the back end's keyframe list) → pixel (2,), in
            ascending position order (keyframes only come later; :meth:`LandmarkTable.forget_before`
            reads the newest view as the last key).
        depth_hint: ``(keyframe position, depth)``: the front end's depth in that keyframe's camera
            (its units), the first one it reported; None when it reported none.
        point: (3,) world position once initialised, else None.
        factors: keyframe position → the back end's cached factor of that observation (opaque here).
        first: keyframe position of the first view (ages count from it).
    """

    track_id: int
    obs: dict = field(default_factory=dict)
    depth_hint: tuple | None = None
    point: np.ndarray | None = None
    factors: dict = field(default_factory=dict)
    #: keyframe position of its first view (a track's age counts from here).
    first: int = 0

    def drop(self, position: int) -> None:
        """Forget the observation from keyframe ``position`` (an outlier)."""
        self.obs.pop(position, None)
        self.factors.pop(position, None)


class LandmarkTable:
    """Track id → :class:`Landmark`, plus which track ids each keyframe saw.

    Memory stays bounded on long runs: :meth:`forget_before` removes landmarks no keyframe of the
    window sees any more (a KLT id never comes back once its track is lost).
    """

    def __init__(self, max_span: int = 0, max_px: float = 0.0):
        self.landmarks: dict[int, Landmark] = {}
        self.seen: dict[int, np.ndarray] = {}  # keyframe position → (N,) track ids it observed
        self.seen_uv: dict[int, np.ndarray] = {}  # keyframe position → N×2 pixels of those ids, as reported
        #: > 0: a track is cut into landmarks of at most this many keyframes (see :meth:`_segments`).
        self.max_span = max_span
        #: > 0: and a new landmark once the track moved this many pixels from its segment's first view.
        self.max_px = max_px
        self._segment_of: dict[int, tuple[int, int]] = {}  # front-end id → (landmark id, first position)
        self._next_id = 0

    def __len__(self) -> int:
        return len(self.landmarks)

    def add_keyframe(self, position: int, track_ids: np.ndarray, pixels_uv: np.ndarray,
                     depths: np.ndarray | None) -> None:
        """Record a keyframe's N observations (``track_ids`` (N,), ``pixels_uv`` N×2, ``depths`` (N,) or None)."""
        track_ids = np.asarray(track_ids, np.int64)
        if self.max_span > 0 or self.max_px > 0:
            track_ids = self._segments(position, track_ids, pixels_uv)
        self.seen[position] = track_ids
        self.seen_uv[position] = np.asarray(pixels_uv, np.float64).reshape(-1, 2)
        get = self.landmarks.get
        # Plain floats: numpy scalar tests per track cost more than the rest of the loop.
        depth_list = None if depths is None else np.where(np.isfinite(depths) & (depths > 0), depths, 0.0).tolist()
        for k, tid in enumerate(track_ids.tolist()):
            lm = get(tid)
            if lm is None:
                lm = self.landmarks[tid] = Landmark(tid, first=position)
            lm.obs[position] = pixels_uv[k]
            if depth_list is not None and lm.depth_hint is None and depth_list[k] > 0:
                lm.depth_hint = (position, depth_list[k])

    def _segments(self, position: int, track_ids: np.ndarray, pixels_uv: np.ndarray) -> np.ndarray:
        """Landmark ids of a keyframe's front-end track ids when tracks are cut every ``max_span``
        keyframes: a KLT track drifts (frame-to-frame tracking error accumulates along it), so its
        oldest and newest pixels are not views of one scene point; each segment is its own landmark,
        re-initialised (triangulated, or at the front end's depth of its first keyframe)."""
        out = np.empty(len(track_ids), np.int64)
        seg = self._segment_of
        span, max_px = self.max_span, self.max_px
        for k, tid in enumerate(track_ids.tolist()):
            entry = seg.get(tid)
            if (entry is None or (span > 0 and position - entry[1] >= span)
                    or (max_px > 0 and np.hypot(*(pixels_uv[k] - entry[2])) > max_px)):
                entry = seg[tid] = (self._next_id, position, pixels_uv[k])
                self._next_id += 1
            out[k] = entry[0]
        return out

    def forget_before(self, position: int) -> None:
        """Remove keyframes older than ``position`` from :attr:`seen` and landmarks only they saw."""
        for p in [p for p in self.seen if p < position]:
            self.seen_uv.pop(p, None)
            for tid in self.seen.pop(p).tolist():
                lm = self.landmarks.get(tid)
                if lm is not None and (not lm.obs or next(reversed(lm.obs)) < position):
                    del self.landmarks[tid]
        if self._segment_of:  # segments of lost tracks: their front-end ids never come back
            live = self.landmarks
            for tid in [t for t, (lid, first, _) in self._segment_of.items() if lid not in live and first < position]:
                del self._segment_of[tid]


def bearings_world(T_world_cam: np.ndarray, pixels_uv: np.ndarray, K: np.ndarray) -> np.ndarray:
    """N×3 unit rays in the world frame of N pixels seen from N cameras (``T_world_cam`` N×4×4)."""
    rays = np.linalg.solve(K, np.column_stack([pixels_uv, np.ones(len(pixels_uv))]).T).T
    rays = np.einsum("nij,nj->ni", T_world_cam[:, :3, :3], rays)
    return rays / np.linalg.norm(rays, axis=1, keepdims=True)


def triangulate_midpoint(T_a: np.ndarray, uv_a: np.ndarray, T_b: np.ndarray, uv_b: np.ndarray,
                         K: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Midpoint triangulation of N points seen in two views each.

    Args:
        T_a, T_b: N×4×4 ``T_world_cam`` of the two views; uv_a, uv_b: N×2 pixels; K: 3×3.

    Returns:
        ``(X N×3 world points, parallax_deg (N,), ok (N,))``; ok when both ray parameters are
        positive (the point lies in front of both cameras) and the rays are not parallel.
    """
    da, db = bearings_world(T_a, uv_a, K), bearings_world(T_b, uv_b, K)
    ca, cb = T_a[:, :3, 3], T_b[:, :3, 3]
    b = np.sum(da * db, axis=1)
    w0 = ca - cb
    d, e = np.sum(da * w0, axis=1), np.sum(db * w0, axis=1)
    denom = 1.0 - b * b
    safe = np.where(denom > 1e-12, denom, 1.0)
    s = (b * e - d) / safe
    t = (e - b * d) / safe
    X = 0.5 * (ca + s[:, None] * da + cb + t[:, None] * db)
    parallax = np.degrees(np.arccos(np.clip(b, -1.0, 1.0)))
    return X, parallax, (denom > 1e-12) & (s > 0) & (t > 0)


def project(T_world_cam: np.ndarray, X: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pixels N×2 and depths (N,) of N world points ``X`` (N×3) in N cameras (N×4×4 ``T_world_cam``)."""
    R, c = T_world_cam[:, :3, :3], T_world_cam[:, :3, 3]
    Xc = np.einsum("nji,nj->ni", R, X - c)  # R^T (X − c): the point in camera coordinates
    z = Xc[:, 2]
    zs = np.where(np.abs(z) > 1e-9, z, 1e-9)
    x, y = Xc[:, 0] / zs, Xc[:, 1] / zs
    uv = np.column_stack([K[0, 0] * x + K[0, 1] * y + K[0, 2], K[1, 1] * y + K[1, 2]])
    return uv, z
