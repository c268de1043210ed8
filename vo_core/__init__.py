"""monovo's shared floor: what every other package stands on, importing nothing of theirs.

* the types and the one pose convention: ``errors`` (``InputError``, ``error_line``), ``pose``
  (``T_world_cam``, first frame identity, ``T_i_j = inv(T_world_i) T_world_j``), ``camera`` (the
  intrinsics contract), ``frame``, ``frontend`` (the ``FrontEnd`` interface, ``StepResult``,
  ``RunResult``), ``trajectory`` (evo trajectories, KITTI/TUM files);
* the inputs: ``calib``, ``sources`` (video, images, KITTI, EuRoC, TUM, the synthetic drive),
  ``synthetic`` (the procedural world with exact ground truth), ``prefetch`` (read-ahead);
* the plumbing: ``presets`` (the one YAML → typed dataclass loader and its checks), ``configs``
  (where the YAML presets live), ``atomic`` (the one atomic writer), ``numeric_text`` (the one reader
  of lines of numbers), ``threads``.

Nothing here imports torch, GTSAM, pycolmap or any other monovo package (``tests/test_floors.py``).
"""
