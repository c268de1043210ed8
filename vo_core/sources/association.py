"""Timestamp association of images with ground-truth poses, and the tolerances it uses.

Same rule as TUM's ``associate.py``: a pair is kept when the two stamps differ by at most
``max_dt`` seconds, and each image and each pose is used at most once, closest pairs first.
Ground truth is never interpolated here: frames without a pose within the tolerance are reported
so that the source can drop them (TUM's evaluation does the same).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..presets import build_config, positive, read_yaml

__all__ = ["AssociationConfig", "associate", "load_association_config"]


@dataclass(frozen=True)
class AssociationConfig:
    """Mirrors ``configs/sources/default.yaml``."""

    #: TUM RGB-D: associate.py's default ``--max_difference`` (GT at 100 Hz, images at 30 Hz).
    tum_max_dt_s: float = 0.02
    #: EuRoC: evo's default association tolerance; Vicon/Leica GT runs at 200 Hz.
    euroc_max_dt_s: float = 0.01

    def __post_init__(self):
        positive(self, "tum_max_dt_s", "euroc_max_dt_s")


def load_association_config(path=None) -> AssociationConfig:
    """Read the ``association:`` block of a sources YAML (defaults when ``path`` is None) with the
    one loader (:func:`vo_core.presets.build_config`: unknown keys and wrong types are refused)."""
    if path is None:
        return AssociationConfig()
    data = read_yaml(path, "source config").get("association") or {}
    return build_config(AssociationConfig, data, file=path, where="association")


def associate(t_query, t_ref, max_dt: float) -> tuple[np.ndarray, np.ndarray]:
    """One-to-one nearest-timestamp matches within ``max_dt``.

    Args:
        t_query: (N,) image stamps in seconds (any order).
        t_ref: (M,) pose stamps in seconds, sorted ascending.
        max_dt: tolerance in seconds.

    Returns:
        ``(qi, ri)``: int arrays of matched positions, ``qi`` ascending.
    """
    tq = np.asarray(t_query, dtype=np.float64).ravel()
    tr = np.asarray(t_ref, dtype=np.float64).ravel()
    if len(tq) == 0 or len(tr) == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    if np.any(np.diff(tr) < 0):
        raise InputError("ground-truth timestamps are not sorted", "sort the ground-truth file by time")
    # Every pair within the tolerance is a candidate, exactly as associate.py (found by a window
    # search instead of its all-pairs loop, since the reference stamps are sorted).
    lo = np.searchsorted(tr, tq - max_dt, side="left")
    hi = np.searchsorted(tr, tq + max_dt, side="right")
    counts = np.maximum(hi - lo, 0)
    cand_q = np.repeat(np.arange(len(tq)), counts)
    cand_r = np.concatenate([np.arange(a, b) for a, b in zip(lo, hi)]) if counts.sum() else np.zeros(0, np.int64)
    cand_d = np.abs(tq[cand_q] - tr[cand_r])
    keep = cand_d <= max_dt
    cand_q, cand_r, cand_d = cand_q[keep], cand_r[keep], cand_d[keep]
    order = np.argsort(cand_d, kind="stable")
    used_q: set[int] = set()
    used_r: set[int] = set()
    pairs = []
    for k in order:
        q, r = int(cand_q[k]), int(cand_r[k])
        if q in used_q or r in used_r:
            continue
        used_q.add(q)
        used_r.add(r)
        pairs.append((q, r))
    pairs.sort()
    if not pairs:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    qi, ri = (np.array(v, dtype=np.int64) for v in zip(*pairs))
    return qi, ri
