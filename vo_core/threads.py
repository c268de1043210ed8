"""How many threads torch and OpenCV use (process-wide; one choice, made once per command).

torch's default (one intra-op thread per core) and OpenCV's own pool both spin-wait: on a small
machine that also runs other work they wait for each other, and ``hybrid`` was measured 13× slower
(0.25 fps against 3.3 fps with one thread) on a loaded 2-core machine. The default here therefore
leaves one core free for the other pool, the frame decoder and the rest of the system.
"""

from __future__ import annotations

import os

__all__ = ["default_threads", "configure_threads"]


def available_cores() -> int:
    """Cores this process may run on (the affinity mask, not the machine's count)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # not Linux
        return max(1, os.cpu_count() or 1)


def default_threads() -> int:
    """Half the available cores, at least 1 and at most 4 (1 on a 2-core machine).

    At most 4: batch-1 inference of the small networks and OpenCV's per-frame work stop scaling
    there, and more threads only add spin-waiting.
    """
    return max(1, min(4, available_cores() // 2))


def configure_threads(threads: int | None = None) -> int:
    """Set torch's intra-op and OpenCV's thread counts; ``None`` or 0 picks :func:`default_threads`.

    Returns the count that was set (record it in the run summary).
    """
    if threads is not None and int(threads) < 0:
        raise ValueError(f"threads must be >= 0, got {threads!r}")
    n = int(threads) if threads else default_threads()
    import cv2
    import torch

    torch.set_num_threads(n)
    cv2.setNumThreads(n)
    return n
