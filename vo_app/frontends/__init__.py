"""The network front ends of monovo: ``learned`` (PoseNet + DepthNet) and ``hybrid`` (DF-VO style).

Modules, lowest first: :mod:`.depth_scale` (pure numpy geometry),
:mod:`.network_runner` (the :class:`GeometryProvider` contract and batch-1 inference of a
checkpoint; :mod:`.onnx_engine` runs DepthNet and PoseNet in ONNX Runtime), :mod:`.base` (what
both front ends share; the ground truth in place of the networks, for tests, is :mod:`vo_app.testing.oracle`), :mod:`.learned`, :mod:`.hybrid`. The registry (:mod:`vo_app.registry`) imports
the front-end modules only when they are used, so nothing here imports torch until then.
"""
