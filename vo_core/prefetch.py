"""Read ahead: the next frames are decoded in a background thread while the current one is processed.

Decoding a KITTI PNG or an H.264 frame takes 8-10 ms at 1241×376 (``benchmarks/bench_frontends.py``);
OpenCV releases the GIL while it decodes, so on two cores the decode overlaps the front end's work
instead of adding to it. Order, exceptions and early stops behave as with the source itself: frames
come out in order, an error raised by the source is raised by the consumer at the frame where it
happened, and a consumer that stops early (an error, Ctrl-C, ``break``) stops the reader.
"""

from __future__ import annotations

import queue
import threading
from typing import Iterable, Iterator, TypeVar

__all__ = ["prefetched"]

T = TypeVar("T")
_END = object()


class _Raised:
    def __init__(self, error: BaseException):
        self.error = error


def prefetched(items: Iterable[T], depth: int = 2) -> Iterator[T]:
    """Iterate ``items`` with up to ``depth`` of them read ahead in a daemon thread (``depth`` 0: inline)."""
    if depth <= 0:
        yield from items
        return
    buffer: queue.Queue = queue.Queue(maxsize=depth)
    stop = threading.Event()

    def put(value) -> bool:
        while not stop.is_set():
            try:
                buffer.put(value, timeout=0.1)
                return True
            except queue.Full:
                continue
        return False

    def read() -> None:
        try:
            for item in items:
                if not put(item):
                    return
        except BaseException as err:  # handed to the consumer, raised there
            put(_Raised(err))
            return
        put(_END)

    reader = threading.Thread(target=read, name="monovo-prefetch", daemon=True)
    reader.start()
    try:
        while True:
            item = buffer.get()
            if item is _END:
                return
            if isinstance(item, _Raised):
                raise item.error
            yield item
    finally:
        stop.set()
        reader.join(timeout=1.0)
