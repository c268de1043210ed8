"""monovo evaluation: every number computed as its reference tool does, with its protocol.

Pure metric modules (numpy/evo only, float64; each function names the reference it reproduces):

* :mod:`.alignment` — kitti-odom-eval's alignment modes over evo's Umeyama fit;
* :mod:`.matching` — pairing estimate and ground truth by frame index or timestamp, never interpolated;
* :mod:`.kitti_odometry` — KITTI devkit drift ``t_err`` / ``r_err``;
* :mod:`.trajectory_metrics` — ATE (evo APE) and RPE;
* :mod:`.snippet_ate` — SfMLearner's 5/3-frame snippet ATE;
* :mod:`.flow_io`, :mod:`.flow_metrics` — KITTI flow PNG / ``.flo``, EPE and Fl-all;
* :mod:`.lidar`, :mod:`.depth_metrics` — LiDAR sparse depth, Eigen-split depth metrics.

Composition: :mod:`.config` (``configs/eval/metrics.yaml``), :mod:`.files` (reads that fail as one
line, outputs checked before work, atomic writes), :mod:`.rotation_check`, :mod:`.trajectory_files`,
:mod:`.evaluate` (one estimate, all metrics, reasons for n/a), :mod:`.suite` and
:mod:`.suite_config` (methods × sequences), :mod:`.extra` (``--extra``: the user's own results),
:mod:`.report` (tables, CSV, plots), :mod:`.paper_table` (``--table md|latex|csv``),
:mod:`.single_plot` (``--plot``), :mod:`.cli` (``vo-eval``).
"""
