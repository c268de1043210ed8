"""Reading ahead keeps the source's order, its errors and its early stops."""

import threading
import time

import pytest

from vo_core.prefetch import prefetched


def test_order_and_count_are_the_source_s():
    assert list(prefetched(range(100), depth=3)) == list(range(100))
    assert list(prefetched(iter([]), depth=2)) == []
    assert list(prefetched(range(5), depth=0)) == list(range(5))


def test_an_error_is_raised_at_the_frame_where_it_happened():
    def source():
        yield from range(4)
        raise ValueError("frame 4 is unreadable")

    seen = []
    with pytest.raises(ValueError, match="frame 4"):
        for item in prefetched(source(), depth=2):
            seen.append(item)
    assert seen == [0, 1, 2, 3]


def test_a_consumer_that_stops_early_stops_the_reader():
    produced = []

    def source():
        for i in range(1000):
            produced.append(i)
            yield i

    for item in prefetched(source(), depth=2):
        if item == 10:
            break
    time.sleep(0.3)  # the reader notices the stop within its 0.1 s put timeout
    assert len(produced) <= 10 + 1 + 2 + 1  # consumed, the one in hand, the buffer, one blocked put
    assert not any(t.name == "monovo-prefetch" and t.is_alive() for t in threading.enumerate())


def test_reading_happens_while_the_consumer_works():
    read_at = []

    def source():
        for i in range(4):
            read_at.append(time.perf_counter())
            yield i

    consumed_at = []
    for _ in prefetched(source(), depth=2):
        consumed_at.append(time.perf_counter())
        time.sleep(0.05)
    # Item 1 was read before the consumer had finished with item 0 (it would wait otherwise).
    assert read_at[1] < consumed_at[0] + 0.05
