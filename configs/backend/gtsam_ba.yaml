# Sliding-window bundle adjustment (vo-run --backend gtsam-ba). vo_app.backend.GtsamBAConfig mirrors
# these values (a test checks). Pixels of the input images, angles in degrees where named _deg,
# radians otherwise, lengths relative to a step's length where named _rel.
backend: gtsam-ba
options:
  # A front-end keyframe becomes a back-end keyframe only this many frames after the last one:
  # klt makes ~98 % of KITTI frames keyframes (0.75 m apart); over such short baselines the window's
  # triangulation lets the scale drift, and each solve costs the same (klt, KITTI 00 0-150, this
  # preset: every 1 -> ATE 0.579 m, 2 -> 0.508 m, 3 -> 0.486 m; klt alone 0.491 m).
  keyframe_every: 3
  # Keyframes in one windowed Levenberg-Marquardt solve; older keyframes are frozen (the "fixed old
  # poses" marginalisation: no ISAM2 marginal can turn ill-conditioned, see smoother.py's restarts).
  window_keyframes: 8
  # The oldest keyframes of a full window are held fixed: 6 DoF of gauge plus the monocular scale
  # (their distance). In the first window only the first keyframe is held and the first baseline's
  # length (the front end's), so the first baseline sets the unit and its rotation is still refined.
  fixed_keyframes: 2
  # Frozen keyframes before the window whose views of the window's landmarks join the solve at their
  # fixed poses (ORB-SLAM's local BA keeps covisible keyframes fixed the same way): they anchor the
  # landmarks' depths over a longer baseline. klt, KITTI 00: ATE 0.557 m with 0, 0.486 m with 10.
  frozen_keyframes: 10
  # LM iterations per solve: the window is warm-started from the last solve, 5 reach the noise floor
  # on the synthetic tests (50 moved the result < 1 %).
  max_iterations: 5
  # Landmarks per solve (the cost is linear in them): those seen by the newest keyframe first, then
  # by track length.
  max_landmarks: 300
  # A track needs this many window keyframes to become a landmark (2: triangulable).
  min_observations: 2
  # Smallest ray angle to triangulate; below it the depth is too uncertain to initialise from.
  min_parallax_deg: 0.5
  # Initialise such low-parallax tracks from the front end's depth (klt/hybrid report the depth
  # they triangulated at the keyframe) instead of skipping them.
  depth_init: true
  # A KLT track's pixel error (forward-backward check at 1 px) and the robust kernel on the whitened
  # error: Huber keeps inliers at full weight up to 1.5 sigma and limits an outlier's pull.
  pixel_sigma: 1.0
  kernel: huber
  kernel_param: 1.5
  # Observations still this far off after a solve are dropped for good (a track that slid onto
  # another corner, a moving car): Huber bounds their influence, dropping removes it.
  outlier_px: 4.0
  # Points nearer than this many mean keyframe baselines (or behind the camera) are dropped: a bad
  # triangulation, not a scene point.
  min_depth_baselines: 0.5
  # The front end's relative pose between consecutive keyframes (its own chain) as a Cauchy-wrapped
  # between factor: rotation sigma (rad) and translation sigma relative to the step's length. It
  # holds the window where tracks are few and lends the front end's scale chain a vote. Tuned on
  # klt, KITTI 00 and the KITTI 03 video, which disagree: with a weak prior (0.2 rad / 100 %, and
  # scale_ratio_steps 5) KITTI 00 0.433 m but KITTI 03 1.93 m; with this 10 % prior 0.486 m and
  # 1.050 m (klt alone 0.491 m and 1.314 m).
  odometry_sigma_rot: 0.01
  odometry_sigma_trans_rel: 0.1
  # The front end's length unit in the back end's unit: median length ratio of this many recent
  # keyframe steps, applied to its relative poses (initialisation, priors, non-keyframes). 0: the
  # units are taken as equal, so the odometry prior above pulls the window towards the front end's
  # scale instead of following the window's own.
  scale_ratio_steps: 0
