"""The thread policy of :mod:`vo_core.threads`: networks, OpenCV and NumPy/SciPy's OpenBLAS."""

from __future__ import annotations

import os

import cv2
import numpy as np
import scipy.linalg  # noqa: F401  (SciPy's own OpenBLAS, loaded before the policy is applied)
import torch
from threadpoolctl import threadpool_info

from vo_core.threads import configure_threads


def test_openblas_runs_one_thread_whatever_the_networks_and_opencv_get(keep_threads):
    """Every loaded OpenBLAS (NumPy's and SciPy's) is pinned to one thread, and one loaded later is told so
    by the environment; torch and OpenCV keep what the policy gives them."""
    openblas = [lib for lib in threadpool_info() if lib["internal_api"] == "openblas"]
    assert openblas, "NumPy's OpenBLAS should be loaded"
    assert configure_threads(2, 2) == 2
    assert torch.get_num_threads() == 2 and cv2.getNumThreads() == 2
    after = [lib for lib in threadpool_info() if lib["internal_api"] == "openblas"]
    assert len(after) == len(openblas) and all(lib["num_threads"] == 1 for lib in after)
    assert os.environ["OPENBLAS_NUM_THREADS"] == "1"
    a = np.random.default_rng(0).normal(size=(300, 300))
    np.testing.assert_allclose(a @ np.linalg.inv(a), np.eye(300), atol=1e-8)  # still a working BLAS
