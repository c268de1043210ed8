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


# --- a front end's per-frame preparation runs in the read-ahead thread ---------------------------------

@pytest.fixture(scope="module")
def drive():
    from vo_core.sources.synthetic import SyntheticSource
    from vo_core.synthetic import SyntheticConfig

    return list(SyntheticSource(SyntheticConfig(num_frames=30, seed=3), with_flow=False))


@pytest.mark.parametrize("name", ["orb", "orb-map"])
def test_prepared_keypoints_come_from_the_read_ahead_thread_and_change_no_pose(drive, name):
    """run() detects each frame's keypoints in the read-ahead thread (prepare); stepping the frames by
    hand detects them inline. The poses must be bit-identical, and prepare must not run on the caller's thread."""
    import numpy as np

    from vo_app.registry import build_frontend

    ahead = build_frontend(name)
    threads = set()
    prepare = ahead.prepare

    def spy(frame):
        threads.add(threading.current_thread().name)
        return prepare(frame)

    ahead.prepare = spy
    prepared = ahead.run(drive)
    assert threads == {"monovo-prefetch"}

    inline = build_frontend(name)
    inline.reset()
    stepped = np.stack([inline.step(f).T_world_cam for f in drive])
    assert len(prepared.steps) == len(drive) and np.array_equal(prepared.poses, stepped)
    assert np.linalg.norm(stepped[-1, :3, 3]) > 0  # it moved: the comparison is not of two origins


def test_an_error_in_prepare_is_raised_at_its_frame(drive):
    from vo_app.registry import build_frontend

    frontend = build_frontend("orb")
    seen = []

    def prepare(frame):
        if frame.index == 5:
            raise ValueError("frame 5 cannot be prepared")
        return None  # step then detects inline

    frontend.prepare = prepare
    with pytest.raises(ValueError, match="frame 5"):
        frontend.run(drive, progress=lambda step: seen.append(step.index))
    assert seen == [0, 1, 2, 3, 4]


def test_hybrid_flow_runs_a_frame_ahead_with_the_same_poses(drive):
    """hybrid's FlowNet of each consecutive pair runs in the read-ahead thread (overlap_flow) and the
    tracking takes it: no flow is computed on the stepping thread, and the poses are bit-identical
    to stepping by hand (every flow inline) with the shipped networks."""
    import numpy as np

    from vo_app.registry import build_frontend

    ahead = build_frontend("hybrid")
    flow_threads = []

    def spy(method):
        def spied(a, b):
            flow_threads.append(threading.current_thread().name)
            return method(a, b)
        return spied

    # the forward flow alone (the default backward seed) or both directions (backward_seed: network)
    ahead.provider.flow, ahead.provider.flow_pair = spy(ahead.provider.flow), spy(ahead.provider.flow_pair)
    prepared = ahead.run(drive[:15])
    assert flow_threads.count("monovo-prefetch") == 14 and "MainThread" not in flow_threads, flow_threads

    inline = build_frontend("hybrid")
    inline.reset()
    stepped = np.stack([inline.step(f).T_world_cam for f in drive[:15]])
    assert np.array_equal(prepared.poses, stepped) and np.linalg.norm(stepped[-1, :3, 3]) > 0


def test_learned_depth_is_prepared_two_frames_at_once_with_the_same_poses(drive):
    """learned's DepthNet runs in a pool of two prepare threads, never on the stepping thread, and the
    poses are bit-identical to stepping by hand with the shipped networks."""
    import numpy as np

    from vo_app.registry import build_frontend

    ahead = build_frontend("learned")
    engine = ahead.provider._onnx  # the shipped default: DepthNet in ONNX Runtime
    depth_threads = []
    depth = engine.depth

    def spy(image):
        depth_threads.append(threading.current_thread().name)
        return depth(image)

    engine.depth = spy
    prepared = ahead.run(drive[:15])
    assert len(depth_threads) == 15 and all(t.startswith("monovo-prepare") for t in depth_threads), depth_threads
    assert len(set(depth_threads)) == 2

    inline = build_frontend("learned")
    inline.reset()
    stepped = np.stack([inline.step(f).T_world_cam for f in drive[:15]])
    assert np.array_equal(prepared.poses, stepped) and np.linalg.norm(stepped[-1, :3, 3]) > 0


def test_a_run_stopped_early_leaves_no_prepare_thread_running(drive):
    """A consumer that stops (an error in the progress callback, as Ctrl-C would) stops the read-ahead
    thread and the prepare pool with it: no prepare thread outlives the run."""
    from vo_app.registry import build_frontend

    frontend = build_frontend("learned")

    def stop_at_5(step):
        if step.index == 5:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        frontend.run(drive, progress=stop_at_5)
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline and any(t.name.startswith(("monovo-prepare", "monovo-prefetch"))
                                              for t in threading.enumerate()):
        time.sleep(0.05)
    assert not [t.name for t in threading.enumerate() if t.name.startswith(("monovo-prepare", "monovo-prefetch"))]
