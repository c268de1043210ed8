"""The two nearest binary descriptors (Hamming distance) of every query: the matcher of the ORB front ends.

Exact brute force either way, with two engines that give the same answer (tested on KITTI ORB
descriptors: every distance and every nearest index equal; ties go to the lower train index):

* ``faiss`` (default): FAISS's ``IndexBinaryFlat``, blocked popcount kernels. One 2000 × 2000 match of
  256-bit ORB descriptors on this 2-core AMD EPYC: 3.2 ms on one thread against OpenCV's 12.7 ms
  (1.8 against 6.2 ms on two threads each). It runs on one thread: the matcher runs beside the
  read-ahead thread that detects the next frame, and an OpenMP pool that spin-waits would take its core.
* ``opencv``: ``cv2.batchDistance(..., NORM_HAMMING, K=2)``, what ``BFMatcher.knnMatch(k=2)`` computes,
  used when FAISS is not installed.
"""

from __future__ import annotations

import cv2
import numpy as np

try:  # FAISS is a dependency; the fallback keeps a trimmed install matching.
    import faiss

    faiss.omp_set_num_threads(1)
except ImportError:  # pragma: no cover - exercised only without faiss-cpu
    faiss = None

__all__ = ["ENGINES", "default_engine", "knn2_hamming"]

ENGINES = ("faiss", "opencv")


def default_engine() -> str:
    return "faiss" if faiss is not None else "opencv"


def knn2_hamming(desc_query: np.ndarray, desc_train: np.ndarray, k: int = 2,
                 engine: str | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Distances and rows of the ``k`` nearest ``desc_train`` rows of each ``desc_query`` row.

    Args:
        desc_query: Q×B uint8 descriptors (B bytes each, a multiple of 8 for FAISS: ORB's 32).
        desc_train: T×B uint8.
        k: neighbours per query (1 or 2 in monovo).
        engine: ``faiss``, ``opencv`` or None (FAISS when installed).

    Returns:
        ``(dist Q×k int32, idx Q×k int32)``, nearest first; with fewer than ``k`` train rows FAISS pads
        with ``idx`` −1, OpenCV returns fewer columns (callers ask for 2 of at least 2).
    """
    engine = engine or default_engine()
    if engine not in ENGINES:
        raise ValueError(f"unknown Hamming engine {engine!r}; choose one of {', '.join(ENGINES)}")
    query = np.ascontiguousarray(desc_query, dtype=np.uint8)
    train = np.ascontiguousarray(desc_train, dtype=np.uint8)
    if engine == "opencv" or faiss is None or query.shape[1] % 8 or len(query) == 0 or len(train) == 0:
        dist, idx = cv2.batchDistance(query, train, cv2.CV_32S, normType=cv2.NORM_HAMMING, K=k)
        return dist.astype(np.int32), idx.astype(np.int32)
    index = faiss.IndexBinaryFlat(query.shape[1] * 8)
    index.add(train)
    dist, idx = index.search(query, k)  # fewer train rows than k: idx −1, dist INT32_MAX
    return dist.astype(np.int32), idx.astype(np.int32)
