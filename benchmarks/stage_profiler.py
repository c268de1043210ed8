"""Where a front end's time goes, per stage, without touching the front end's code.

:class:`StageProfiler` wraps the calls that do a front end's work — OpenCV's detectors, trackers,
RANSAC and triangulation, the network runner's three networks and its resizing, the two-view scale
helpers — in timers for the length of a ``with`` block, and restores them after. Times are
*exclusive*: a wrapped call inside another (the resize inside ``NetworkRunner.depth``) counts for
its own stage only. What no wrapper covers is the front end's Python bookkeeping, reported as the
remainder of the run's wall time.

Why wrappers and not ``cProfile``: cProfile charges every Python call, which inflates exactly the
bookkeeping we want to measure; a few dozen wrapped calls per frame cost microseconds.
"""

from __future__ import annotations

import sys
import threading
import time
from collections import defaultdict
from typing import Any, Callable

import cv2

__all__ = ["StageProfiler", "STAGE_ORDER"]

#: OpenCV functions by stage (module-level ``cv2.NAME``; front ends look them up at call time).
CV2_STAGES = {
    "resize": ("resize", "cvtColor", "remap", "pyrDown"),
    "features": ("goodFeaturesToTrack", "cornerSubPix", "cornerMinEigenVal"),
    "tracking": ("calcOpticalFlowPyrLK", "buildOpticalFlowPyramid"),
    "ransac": ("findEssentialMat", "recoverPose", "solvePnPRansac", "solvePnP", "solvePnPRefineLM",
               "findFundamentalMat", "findHomography"),
    "triangulation": ("triangulatePoints",),
    "matching": ("batchDistance",),
}
#: Methods of OpenCV objects, reached through proxies returned by their factories.
CV2_OBJECT_STAGES = {
    "ORB_create": ("features", ("detect", "compute", "detectAndCompute")),
    "FastFeatureDetector_create": ("features", ("detect",)),
    "BFMatcher": ("matching", ("match", "knnMatch", "radiusMatch")),
    "BFMatcher_create": ("matching", ("match", "knnMatch", "radiusMatch")),
    "DescriptorMatcher_create": ("matching", ("match", "knnMatch", "radiusMatch")),
}
#: Python callables by stage: (module, qualified name).
PY_STAGES = {
    "resize": (("vo_app.frontends.network_runner", "image_to_tensor"),),
    "depthnet": (("vo_app.frontends.network_runner", "NetworkRunner.depth"),),
    "posenet": (("vo_app.frontends.network_runner", "NetworkRunner.pose_pair"),
                ("vo_app.frontends.network_runner", "NetworkRunner.pose_triplet")),
    "flownet": (("vo_app.frontends.network_runner", "NetworkRunner.flow_pair"),
                ("vo_app.frontends.network_runner", "NetworkRunner.flow")),
    "scale": (("baselines.two_view", "depth_scale_ratio"), ("baselines.two_view", "fit_ground_plane")),
    "matching": (("baselines.hamming", "knn2_hamming"),),
}
STAGE_ORDER = ("resize", "features", "matching", "tracking", "flownet", "depthnet", "posenet", "ransac",
               "triangulation", "scale", "bookkeeping")


class _Proxy:
    """An OpenCV object whose named methods are timed; everything else passes through."""

    def __init__(self, obj: Any, timed: dict[str, Callable]):
        self._obj, self._timed = obj, timed

    def __getattr__(self, name: str):
        attr = getattr(self._obj, name)
        return self._timed[name](attr) if name in self._timed else attr


class StageProfiler:
    """``with StageProfiler() as prof: frontend.run(frames)``; then ``prof.breakdown(wall_s)``."""

    def __init__(self):
        self.seconds: dict[str, float] = defaultdict(float)
        self.calls: dict[str, int] = defaultdict(int)
        # Per thread (a front end may run a network in a second thread): the stack of child time
        # inside that thread's open timed calls. Stages then sum over threads.
        self._local = threading.local()
        self._restore: list[tuple[Any, str, Any]] = []

    # --- timing ------------------------------------------------------------------------------
    def timed(self, stage: str, fn: Callable) -> Callable:
        def wrapper(*args, **kwargs):
            children = self._stack()
            children.append(0.0)
            start = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                elapsed = time.perf_counter() - start
                child = children.pop()
                self.seconds[stage] += elapsed - child
                self.calls[stage] += 1
                if children:
                    children[-1] += elapsed
        wrapper.__wrapped__ = fn
        return wrapper

    def _stack(self) -> list[float]:
        if not hasattr(self._local, "children"):
            self._local.children = []
        return self._local.children

    def _patch(self, owner: Any, name: str, value: Any) -> None:
        self._restore.append((owner, name, getattr(owner, name)))
        setattr(owner, name, value)

    # --- installing and removing the wrappers --------------------------------------------------
    def __enter__(self) -> "StageProfiler":
        for stage, names in CV2_STAGES.items():
            for name in names:
                if hasattr(cv2, name):
                    self._patch(cv2, name, self.timed(stage, getattr(cv2, name)))
        for factory, (stage, methods) in CV2_OBJECT_STAGES.items():
            if hasattr(cv2, factory):
                self._patch(cv2, factory, self._proxy_factory(getattr(cv2, factory), stage, methods))
        for stage, targets in PY_STAGES.items():
            for module_name, qualname in targets:
                self._patch_python(stage, module_name, qualname)
        return self

    def __exit__(self, *exc) -> None:
        for owner, name, original in reversed(self._restore):
            setattr(owner, name, original)
        self._restore.clear()

    def _proxy_factory(self, factory: Callable, stage: str, methods: tuple[str, ...]) -> Callable:
        def make(*args, **kwargs):
            return _Proxy(factory(*args, **kwargs), {m: (lambda f, s=stage: self.timed(s, f)) for m in methods})
        return make

    def _patch_python(self, stage: str, module_name: str, qualname: str) -> None:
        module = sys.modules.get(module_name)
        if module is None:
            return  # the front end under test never imported it
        owner_name, _, attr = qualname.rpartition(".")
        if owner_name:  # a method: patch the class, every instance sees it
            owner = getattr(module, owner_name)
            self._patch(owner, attr, self.timed(stage, getattr(owner, attr)))
            return
        original = getattr(module, attr)
        wrapped = self.timed(stage, original)
        # ``from x import f`` copies the reference: patch it wherever it was imported.
        for mod in list(sys.modules.values()):
            namespace = getattr(mod, "__dict__", None)
            if namespace is None:
                continue
            for key, value in list(namespace.items()):
                if value is original:
                    self._patch(mod, key, wrapped)

    # --- the result ----------------------------------------------------------------------------
    def breakdown(self, wall_s: float, frames: int) -> dict[str, float]:
        """Milliseconds per frame of every stage; ``bookkeeping`` is the wall time no stage covers (stages
        that ran side by side in two threads can sum to more than the wall time: then it is 0)."""
        ms = {s: 1e3 * v / frames for s, v in self.seconds.items() if v > 0}
        ms["bookkeeping"] = max(0.0, 1e3 * wall_s / frames - sum(ms.values()))
        return {s: ms[s] for s in STAGE_ORDER if s in ms} | {s: v for s, v in ms.items() if s not in STAGE_ORDER}
