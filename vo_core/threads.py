"""How many threads the networks (torch, ONNX Runtime) and OpenCV use: a per-stage policy, set once per command.

The two kinds of work scale differently on a small CPU. Batch-1 inference of the small networks
loses from a second thread (``learned`` 27.4 → 16.6 fps with 2 threads on this 2-core machine, quiet):
torch's OpenMP pool spin-waits, and on a loaded machine ``hybrid`` was once 13× slower (0.25 against
3.3 fps). OpenCV's per-point work (Lucas-Kanade over ~1500 corners, matching) splits cleanly and
gains (``klt`` 14.2 → 17.8 fps, its Lucas-Kanade 46.6 → 28.7 ms), and its pthreads pool sleeps
between calls, so it does not fight the network pool that runs between them. Hence the default:
the networks get half the cores (1 here), OpenCV all of them (2 here), both at most 4.

NumPy's and SciPy's OpenBLAS get one thread, always. The geometry's matrices are small (a local bundle
adjustment's normal equations, PnP, E), where OpenBLAS's threads spin beside OpenCV's and its threaded
kernels round differently: on KITTI 00 with OpenBLAS's default two threads orb-map took 139.6 ms of CPU a
frame against 78.1 (13.6 against 20.1 fps), and its ATE changed with the thread count (0.226 against
0.223 m; the KITTI 03 video 0.733 against 0.473), so a run's poses depended on its environment.
"""

from __future__ import annotations

import os

__all__ = ["default_threads", "default_opencv_threads", "configure_threads", "single_threaded_blas"]


def available_cores() -> int:
    """Cores this process may run on (the affinity mask, not the machine's count)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # not Linux
        return max(1, os.cpu_count() or 1)


def default_threads() -> int:
    """The networks' threads: half the available cores, at least 1 and at most 4 (1 on a 2-core machine).

    At most 4: batch-1 inference of the small networks stops scaling there, and more threads only
    add spin-waiting.
    """
    return max(1, min(4, available_cores() // 2))


def default_opencv_threads() -> int:
    """OpenCV's threads: the available cores, at most 4 (its per-frame work stops scaling there)."""
    return max(1, min(4, available_cores()))


def configure_threads(threads: int | None = None, opencv_threads: int | None = None) -> int:
    """Set torch's intra-op threads (which ONNX Runtime sessions follow) and OpenCV's, and pin OpenBLAS to one
    (:func:`single_threaded_blas`).

    ``threads`` None or 0 applies the policy (:func:`default_threads` for the networks,
    :func:`default_opencv_threads` for OpenCV); an explicit ``threads`` is used for both unless
    ``opencv_threads`` says otherwise (``--threads 1``: one thread everywhere).

    Returns the networks' count (record it in the run summary).
    """
    for value in (threads, opencv_threads):
        if value is not None and int(value) < 0:
            raise ValueError(f"threads must be >= 0, got {value!r}")
    n = int(threads) if threads else default_threads()
    n_cv = int(opencv_threads) if opencv_threads else (int(threads) if threads else default_opencv_threads())
    import cv2
    import torch

    torch.set_num_threads(n)
    cv2.setNumThreads(n_cv)
    single_threaded_blas()
    return n


def single_threaded_blas() -> None:
    """One thread for every OpenBLAS loaded (NumPy's, SciPy's; not torch's own pools), and for one loaded later."""
    from threadpoolctl import ThreadpoolController

    os.environ["OPENBLAS_NUM_THREADS"] = "1"  # read by an OpenBLAS when it loads (SciPy's, on first use)
    ThreadpoolController().select(internal_api="openblas").limit(limits=1)
