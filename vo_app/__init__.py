"""monovo's application: the floors above the shared ``vo_core``.

* floor 1 (beside ``baselines``, ``jointgeo``, ``eval``): ``frontends`` (the networks' front ends,
  ``learned`` and ``hybrid``) and ``backend`` (the GTSAM pose graph and bundle adjustment);
* floor 2: ``registry`` (front-end names → classes, plug-ins by entry point), ``pipeline`` (the one
  ``run(source, frontend, backend)``), ``suite`` (a suite's methods through that pipeline),
  ``run_outputs`` (what ``vo-run`` writes), ``testing`` (test doubles, imported by tests only);
* floor 3: ``cli`` — ``vo-run``, ``vo-eval``, ``vo-train``; nothing imports them.

``tests/test_floors.py`` reads every import and fails on one that looks up a floor or closes a cycle.
"""
