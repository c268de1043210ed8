"""The local map of the ``orb`` tracker (:mod:`baselines.orb_map`): map points, keyframes, guided search.

Pure data and vectorised numpy; no tracking policy lives here.

* :class:`MapPoints` — struct-of-arrays of 3-D points in the world frame (the first camera), each with
  a run-unique id, the ORB descriptor it was last seen with in a keyframe and the counters ORB-SLAM's
  culling uses (how often it was predicted in view, how often it was found).
* :class:`MapKeyframe` — a keyframe's pose ``T_world_cam``, its keypoints and, per keypoint, the id
  of the map point it observes (−1: none).
* :func:`project`, :func:`search_by_projection` (a window around each projection, best Hamming
  distance with a ratio test, one keypoint per map point) and :func:`search_epipolar` (matches of
  unmapped keypoints of two keyframes along their epipolar lines, for new points).

Descriptors are N×32 uint8 (256-bit ORB); pixels N×2 float (u right, v down) of the input image.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from vo_core.pose import invert, skew

from .hamming import knn2_hamming

__all__ = ["MapPoints", "MapKeyframe", "Observations", "project", "hamming", "search_by_projection", "search_epipolar",
           "best_per_query", "knn2"]

def hamming(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N,) int64 Hamming distances of row-paired N×32 uint8 descriptors (popcount of 4 × 64 bits)."""
    x = np.bitwise_xor(np.ascontiguousarray(a).view(np.uint64), np.ascontiguousarray(b).view(np.uint64))
    return np.bitwise_count(x).sum(axis=1, dtype=np.int64)


class MapPoints:
    """Map points in the world frame, rows sorted by id (ids only grow, culling keeps the order).

    Attributes (one row per point):
        ids: (N,) int64, unique for the whole run (also after a re-initialisation), the
            ``track_ids`` a bundle-adjustment back end sees.
        X: N×3 float64 position in the world frame (trajectory units).
        desc: N×32 uint8 descriptor of the latest keyframe observation.
        first_kf, last_kf: (N,) int64 keyframe counters (not frame indices) of the creation and the
            latest keyframe observation.
        n_obs: (N,) int64 keyframes that observe the point.
        n_visible, n_found: (N,) int64 tracked frames that had the point in view / matched it
            (ORB-SLAM's found ratio, for culling).
        angle_deg: (N,) widest triangulation angle seen so far (creation pair, then each new keyframe
            against ``ref_centre``): the depth's relative uncertainty falls as its inverse.
        ref_centre: N×3 camera centre of the older keyframe of the creating pair.
    """

    def __init__(self) -> None:
        self._next_id = 0
        self.ids = np.zeros(0, np.int64)
        self.X = np.zeros((0, 3))
        self.desc = np.zeros((0, 32), np.uint8)
        self.first_kf = np.zeros(0, np.int64)
        self.last_kf = np.zeros(0, np.int64)
        self.n_obs = np.zeros(0, np.int64)
        self.n_visible = np.zeros(0, np.int64)
        self.n_found = np.zeros(0, np.int64)
        self.angle_deg = np.zeros(0)
        self.ref_centre = np.zeros((0, 3))

    def __len__(self) -> int:
        return len(self.ids)

    def clear(self) -> None:
        """Drop every point; ids keep growing (a re-initialised map never reuses an id)."""
        self.cull(np.zeros(len(self), dtype=bool))

    def add(self, X: np.ndarray, desc: np.ndarray, kf_counter: int, angle_deg: np.ndarray | None = None,
            ref_centre: np.ndarray | None = None) -> np.ndarray:
        """Append N×3 world points observed by two keyframes; returns their new (N,) ids."""
        n = len(X)
        angle = np.zeros(n) if angle_deg is None else np.broadcast_to(np.asarray(angle_deg, np.float64), (n,))
        centre = np.zeros((n, 3)) if ref_centre is None else np.broadcast_to(np.asarray(ref_centre, np.float64), (n, 3))
        self.angle_deg = np.concatenate([self.angle_deg, angle])
        self.ref_centre = np.concatenate([self.ref_centre, centre])
        ids = np.arange(self._next_id, self._next_id + n, dtype=np.int64)
        self._next_id += n
        self.ids = np.concatenate([self.ids, ids])
        self.X = np.concatenate([self.X, np.asarray(X, np.float64).reshape(-1, 3)])
        self.desc = np.concatenate([self.desc, np.asarray(desc, np.uint8).reshape(-1, 32)])
        self.first_kf = np.concatenate([self.first_kf, np.full(n, kf_counter, np.int64)])
        self.last_kf = np.concatenate([self.last_kf, np.full(n, kf_counter, np.int64)])
        self.n_obs = np.concatenate([self.n_obs, np.full(n, 2, np.int64)])
        self.n_visible = np.concatenate([self.n_visible, np.ones(n, np.int64)])
        self.n_found = np.concatenate([self.n_found, np.ones(n, np.int64)])
        return ids

    def rows(self, ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(rows, present)`` of (M,) ids: row of each id, and whether it is still in the map."""
        ids = np.asarray(ids, np.int64)
        rows = np.searchsorted(self.ids, ids)
        rows = np.minimum(rows, max(len(self.ids) - 1, 0))
        present = (self.ids[rows] == ids) if len(self.ids) else np.zeros(len(ids), dtype=bool)
        return rows, present

    def widen_angles(self, rows: np.ndarray, centre: np.ndarray) -> None:
        """Raise ``angle_deg`` of ``rows`` to the angle at each point between its rays to ``ref_centre``
        and to ``centre`` (3, a new keyframe's camera centre, world frame) where that one is wider."""
        a = self.ref_centre[rows] - self.X[rows]
        b = np.asarray(centre, np.float64) - self.X[rows]
        with np.errstate(invalid="ignore", divide="ignore"):
            cos = np.sum(a * b, axis=1) / (np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1))
        angle = np.degrees(np.arccos(np.clip(np.nan_to_num(cos, nan=1.0), -1.0, 1.0)))
        self.angle_deg[rows] = np.maximum(self.angle_deg[rows], angle)

    def cull(self, keep: np.ndarray) -> int:
        """Keep only rows where ``keep`` (N,) bool; returns how many were removed."""
        removed = int((~keep).sum())
        for name in ("ids", "X", "desc", "first_kf", "last_kf", "n_obs", "n_visible", "n_found", "angle_deg",
                     "ref_centre"):
            setattr(self, name, getattr(self, name)[keep])
        return removed


class Observations:
    """Keyframe observations of map points, the measurements of the local bundle adjustment.

    Attributes (one row per observation): pid (M,) map point id, kf (M,) keyframe counter, kp (M,)
    keypoint row in that keyframe, uv M×2 float64 pixel.
    """

    def __init__(self) -> None:
        self.pid = np.zeros(0, np.int64)
        self.kf = np.zeros(0, np.int64)
        self.kp = np.zeros(0, np.int64)
        self.uv = np.zeros((0, 2))

    def __len__(self) -> int:
        return len(self.pid)

    def add(self, pid: np.ndarray, kf_counter: int, kp_rows: np.ndarray, uv: np.ndarray) -> None:
        n = len(pid)
        self.pid = np.concatenate([self.pid, np.asarray(pid, np.int64)])
        self.kf = np.concatenate([self.kf, np.full(n, kf_counter, np.int64)])
        self.kp = np.concatenate([self.kp, np.asarray(kp_rows, np.int64)])
        self.uv = np.concatenate([self.uv, np.asarray(uv, np.float64).reshape(-1, 2)])

    def rows_per_point(self, pids: np.ndarray, exclude_kf: int, among: np.ndarray | None = None,
                       latest: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """For each map point of ``pids`` (unique) observed by a keyframe other than ``exclude_kf`` (and one
        of the counters ``among``, where given): the row of its earliest such observation (``latest``: its
        newest; rows are appended in keyframe order), and the point's position in ``pids``."""
        mask = np.isin(self.pid, pids) & (self.kf != exclude_kf)
        if among is not None:
            mask &= np.isin(self.kf, among)
        cand = np.flatnonzero(mask)
        if latest:
            cand = cand[::-1]
        _, first = np.unique(self.pid[cand], return_index=True)
        rows = cand[first]
        order = np.argsort(pids)
        return rows, order[np.searchsorted(pids, self.pid[rows], sorter=order)]

    def keep(self, mask: np.ndarray) -> None:
        for name in ("pid", "kf", "kp", "uv"):
            setattr(self, name, getattr(self, name)[mask])


@dataclass
class MapKeyframe:
    """A keyframe of the local map.

    Attributes:
        index: source frame index; counter: keyframe number in this run (0, 1, ...).
        T_world_cam: 4×4 pose when it was inserted.
        pts: N×2 float32 keypoints; desc: N×32 uint8 their descriptors.
        point_ids: (N,) int64 map point id each keypoint observes, −1 where none.
        octaves: (N,) int64 pyramid level each keypoint was detected on.
        gray: H×W uint8 image where the keyframe's observations are re-localised from (else None).
    """

    index: int
    counter: int
    T_world_cam: np.ndarray
    pts: np.ndarray
    desc: np.ndarray
    point_ids: np.ndarray
    octaves: np.ndarray
    gray: np.ndarray | None = None


def project(X_world: np.ndarray, T_world_cam: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pixels (N×2) and depths (N,) along z of N×3 world points in the camera at ``T_world_cam``.

    Points at or behind the camera get NaN pixels.
    """
    T_cam_world = invert(T_world_cam)
    Xc = np.asarray(X_world, np.float64) @ T_cam_world[:3, :3].T + T_cam_world[:3, 3]
    z = Xc[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = (Xc[:, :2] / z[:, None]) * np.diag(K)[:2] + K[:2, 2]
    uv[z <= 0] = np.nan
    return uv, z


def best_per_query(q: np.ndarray, t: np.ndarray, d: np.ndarray, *, max_distance: int,
                   ratio: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """From candidate pairs (query q, target t, Hamming d), the best target per query.

    A query keeps its best candidate when ``d ≤ max_distance`` and ``d < ratio × second best``
    (Lowe's test among the candidates of its window); a target claimed by several queries goes to
    the closest. Returns ``(q, t, d)`` of the kept pairs, sorted by query.
    """
    if len(q) == 0:
        return q, t, d
    order = np.lexsort((d, q))
    q, t, d = q[order], t[order], d[order]
    first = np.ones(len(q), dtype=bool)
    first[1:] = q[1:] != q[:-1]
    starts = np.flatnonzero(first)
    second = np.full(len(starts), np.iinfo(np.int32).max, dtype=np.int64)
    has_second = starts + 1 < len(q)
    has_second[has_second] = q[starts[has_second] + 1] == q[starts[has_second]]
    second[has_second] = d[starts[has_second] + 1]
    bq, bt, bd = q[starts], t[starts], d[starts]
    keep = (bd <= max_distance) & (bd < ratio * second)
    bq, bt, bd = bq[keep], bt[keep], bd[keep]
    # One target per query: the closest wins.
    order = np.lexsort((bd, bt))
    uniq = np.ones(len(order), dtype=bool)
    uniq[1:] = bt[order][1:] != bt[order][:-1]
    sel = np.sort(order[uniq])
    return bq[sel], bt[sel], bd[sel]


def search_by_projection(uv: np.ndarray, desc: np.ndarray, tree: cKDTree, kp_desc: np.ndarray, radius_px: float,
                         *, max_distance: int, ratio: float,
                         max_candidates: int = 8) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Guided matching of projected map points to the keypoints of a frame.

    Args:
        uv: M×2 predicted pixels of the map points; desc: M×32 their descriptors.
        tree: KD-tree of the frame's N×2 keypoints; kp_desc: N×32 their descriptors.
        radius_px: search window (a disc) around each prediction; at most ``max_candidates``
            keypoints nearest to the prediction are compared (one vectorised k-NN query).

    Returns:
        ``(map_rows, kp_rows, distance)`` of the accepted matches: the best Hamming distance of each
        window, ``≤ max_distance`` and ``< ratio ×`` the window's second best; a keypoint claimed by
        several map points goes to the closest descriptor.
    """
    empty = np.zeros(0, np.int64)
    if len(uv) == 0 or tree.n == 0:
        return empty, empty, empty
    k = int(min(max_candidates, tree.n))
    _, idx = tree.query(uv, k=k, distance_upper_bound=radius_px)
    idx = idx.reshape(len(uv), k)
    found = idx < tree.n
    q, c = np.nonzero(found)
    if len(q) == 0:
        return empty, empty, empty
    t = idx[q, c]
    dist = np.full((len(uv), k), np.iinfo(np.int32).max, dtype=np.int64)
    dist[q, c] = hamming(desc[q], kp_desc[t])
    order = np.argsort(dist, axis=1)[:, :2] if k >= 2 else np.zeros((len(uv), 1), np.int64)
    rows = np.arange(len(uv))
    best = dist[rows, order[:, 0]]
    second = dist[rows, order[:, 1]] if k >= 2 else np.full(len(uv), np.iinfo(np.int32).max)
    keep = (best <= max_distance) & (best < ratio * second)
    mq = np.flatnonzero(keep)
    mt = idx[mq, order[mq, 0]]
    md = best[mq]
    # One map point per keypoint: the closest descriptor wins.
    o = np.lexsort((md, mt))
    uniq = np.ones(len(o), dtype=bool)
    uniq[1:] = mt[o][1:] != mt[o][:-1]
    sel = np.sort(o[uniq])
    return mq[sel].astype(np.int64), mt[sel].astype(np.int64), md[sel]


def knn2(desc_query: np.ndarray, desc_train: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The two nearest train descriptors (Hamming) of every query as flat (query, train, distance) int64
    pairs, for :func:`best_per_query` (:func:`~baselines.hamming.knn2_hamming`: the same pairs as
    ``BFMatcher.knnMatch(k=2)``, as arrays, without a DMatch object per pair)."""
    k = 2 if len(desc_train) >= 2 else 1
    dist, idx = knn2_hamming(desc_query, desc_train, k)
    q = np.repeat(np.arange(len(desc_query), dtype=np.int64), k)
    t, d = idx.reshape(-1).astype(np.int64), dist.reshape(-1).astype(np.int64)
    ok = t >= 0
    return q[ok], t[ok], d[ok]


def search_epipolar(pts_a: np.ndarray, desc_a: np.ndarray, pts_b: np.ndarray, desc_b: np.ndarray,
                    K: np.ndarray, T_a_b: np.ndarray, *, max_line_px: float, max_distance: int,
                    ratio: float) -> tuple[np.ndarray, np.ndarray]:
    """Matches between keypoints of two posed keyframes a and b that agree with their epipolar geometry.

    Brute-force Hamming matching b → a (:func:`knn2`) with Lowe's ratio
    test, then only pairs within ``max_line_px`` of each other's epipolar line are kept (the pose
    ``T_a_b`` is known from tracking, so no essential matrix is estimated). A search masked to the
    epipolar band (every candidate of the band compared, its ratio test within the band) was slower and
    lets ~20 % more ambiguous matches through (KITTI 00 ATE 0.32 against 0.22 m).

    Returns:
        ``(rows_a, rows_b)`` (M,) int64 of the matches.
    """
    empty = np.zeros(0, np.int64)
    if len(pts_a) < 2 or len(pts_b) < 2:
        return empty, empty
    q, ta, d = knn2(desc_b, desc_a)
    qb, ta, _ = best_per_query(q, ta, d, max_distance=max_distance, ratio=ratio)
    if len(qb) == 0:
        return empty, empty
    Kinv = np.linalg.inv(K)
    R, t = T_a_b[:3, :3], T_a_b[:3, 3]
    # x_a^T F x_b = 0 with X_a = R X_b + t: E = [t]x R, F = K^-T E K^-1; line in a of b's point: F x_b.
    F = Kinv.T @ skew(t) @ R @ Kinv
    lines = np.c_[pts_b[qb], np.ones(len(qb))] @ F.T
    dist = np.abs(np.sum(lines * np.c_[pts_a[ta], np.ones(len(ta))], axis=1))
    dist /= np.maximum(np.linalg.norm(lines[:, :2], axis=1), 1e-12)
    keep = dist <= max_line_px
    return ta[keep], qb[keep]
