# Sliding-window bundle adjustment (vo-run --backend gtsam-ba). vo_app.backend.GtsamBAConfig mirrors
# these values (a test checks). Pixels of the input images, angles in degrees where named _deg,
# radians otherwise, lengths relative to a step's length where named _rel.
backend: gtsam-ba
options:
  # A front-end keyframe becomes a back-end keyframe only this many frames after the last one:
  # klt makes ~98 % of KITTI frames keyframes (0.75 m apart); over such short baselines the window's
  # triangulation lets the scale drift, and each solve costs the same (klt, KITTI 00 0-150, this
  # preset: every 1 -> ATE 0.579 m, 2 -> 0.508 m, 3 -> 0.486 m; klt alone 0.491 m).
  # With the 11 px klt (max_iterations 2, frozen_views 1; ATE KITTI 00 / 01 / 03): 2 -> 0.360 / 0.488 /
  # 0.642, 3 (this) -> 0.378 / 0.268 / 0.473, 4 -> 0.393 / 0.215 / 1.077; window_keyframes 10 -> 0.420 /
  # 0.298 / 1.039; fixed_keyframes 3 -> 0.376 / 0.445 / 0.704 (klt alone 0.441 / 0.191 / 0.786).
  # Cheaper solves, one run each against this preset (BA/FE 0.34 / 0.33 / 0.43): frozen_keyframes 5 ->
  # 0.419 / 0.269 / 0.483 (0.34 / 0.22 / 0.40); max_iterations 1 -> 0.388 / 0.363 / 0.432 (0.28 / 0.28 / 0.34).
  keyframe_every: 3
  # Keyframes in one windowed Levenberg-Marquardt solve; older keyframes are frozen (the "fixed old
  # poses" marginalisation: no ISAM2 marginal can turn ill-conditioned, see smoother.py's restarts).
  window_keyframes: 8
  # The oldest keyframes of a full window are held fixed: 6 DoF of gauge plus the monocular scale
  # (their distance). Larger windows were measured with the klt of the 11 px LK window (max_iterations
  # 2, first_fixed_keyframes 3; ATE klt / hybrid KITTI 00, 01, 03): 8 -> klt 0.357 / 0.247 / 0.489,
  # hybrid 0.204 / 0.556 / 0.583; 16 -> klt 0.304 / 0.233 / 1.041, hybrid 0.301 / 0.260 / - (12: klt
  # 0.358 / 0.221, hybrid 0.318 / 0.388): a longer window mends KITTI 01 for hybrid only by breaking 03.
  fixed_keyframes: 2
  # While the first window fills, this many first keyframes are held, each at its estimate when the
  # next one came (1: the first alone plus the first baseline's length; the first keyframes see
  # only short tracks). klt (11 px LK window) / hybrid, KITTI 00 / 01 / 03, max_iterations 2:
  # 1 -> klt 0.403 / 0.268 / 0.488, hybrid 0.210 / 0.553 / 0.574; 2 -> klt 0.369 / 0.282 / -,
  # hybrid 0.203 / - / -; 3 -> klt 0.357 / 0.247 / 0.489, hybrid 0.204 / 0.556 / 0.583. A gain on
  # klt KITTI 00 alone, and it holds the front end's first steps as they come: on the synthetic
  # test drive (odometry noise 0.004 rad / 5 cm a frame, 10 % outlier tracks) 3 took ATE from 0.027
  # to 0.167 m (1 keeps it under 0.06): 1.
  first_fixed_keyframes: 1
  # Frozen keyframes before the window whose views of the window's landmarks join the solve at their
  # fixed poses (ORB-SLAM's local BA keeps covisible keyframes fixed the same way): they anchor the
  # landmarks' depths over a longer baseline. klt, KITTI 00: ATE 0.557 m with 0, 0.486 m with 10.
  frozen_keyframes: 10
  # Of a landmark's views from those frozen keyframes only its oldest this many join a solve (0:
  # all): the oldest carries the long lever, the views between add factors (the cost is linear in
  # them) more than information. ATE klt (11 px LK window) / hybrid, KITTI 00 / 01 / 03,
  # max_iterations 2: 0 -> klt 0.403 / 0.268 / 0.488, hybrid 0.210 / 0.553 / 0.574; 1 (this) ->
  # klt 0.378 / 0.268 / 0.473, hybrid 0.207 / 0.549 / 0.553; 3 -> klt 0.421 / 0.268 / 0.469, hybrid
  # 0.233 / 0.553 / 0.491 (3 is better on the KITTI 03 video alone).
  frozen_views: 1
  # A KLT track drifts: its error accumulates frame to frame, so its views lie on a slowly sliding
  # point (projected with GT poses, residuals of KITTI 01 tracks grow from a 0.5 px median in their
  # first keyframes to 1.45 px after 12; started from GT poses the BA still drifted to ATE 0.50 m
  # there). The pixel sigma therefore grows with the observation's age (keyframes since the
  # landmark's first view): sigma^2 = pixel_sigma^2 + (track_drift_px * age)^2, so a window trusts
  # a track's recent views and the long lever of its old ones no more than their drift allows.
  # ATE (m) klt / hybrid, KITTI 00 0-150, 01 0-50, 03 301-800 video (front end alone: klt 0.493 /
  # 0.252 / 0.985, hybrid 0.320 / 0.106 / 0.789; COLMAP 0.384 / 0.350 / 0.538):
  #   0   (constant sigma): klt 0.446 / 0.514 / 1.995, hybrid 0.247 / 0.542 / 2.160
  #   0.1:                  klt 0.424 /   -   / 0.810, hybrid 0.228 /   -   / 0.854
  #   0.2:                  klt 0.409 / 0.499 / 0.592, hybrid 0.232 / 0.564 / 0.584
  #   0.3 (this):           klt 0.405 / 0.491 / 0.559, hybrid 0.230 / 0.569 / 0.549
  #   0.5:                  klt 0.428 / 0.477 / 1.021, hybrid 0.209 / 0.573 / 0.596
  #   1.0:                  klt 0.435 / 0.655 / 1.526
  # The cost: on rendered drives (tracks without real drift) BA gains less. The synthetic drive
  # (SyntheticConfig(), 100 frames): klt 1.424 alone: 0.488 with 0, 0.581 with 0.15, 0.615 with 0.2,
  # 0.774 with 0.3; hybrid 0.753: 0.415 / 0.376 / 0.364 / 0.422. bench_real_clips' synth25: klt
  # 1.480: 0.210 with 0, 0.335 with 0.1, 0.833 with 0.3; hybrid 0.296: 0.214 / 0.187 / 0.276. Kept at 0.3 for the real clips (KITTI 03 2.0 -> 0.56 m, under COLMAP x 1.04).
  # KITTI 01 (highway) stays ~2x (klt) / ~5x (hybrid) worse than its front end with every variant
  # tried: see scale_sigma_rel and max_track_keyframes below.
  # With the 11 px klt and max_iterations 2: 0.3 -> klt 0.403 / 0.268 / 0.488, hybrid 0.210 /
  # 0.553 / 0.574; 0.4 -> klt 0.399 / 0.239 / 0.474, hybrid 0.203 / 0.561 / 0.580 (within the
  # noise of neighbouring settings, and 0.5 broke KITTI 03 above): kept at 0.3.
  # Tried and removed: a further sigma along the observation's displacement from the landmark's
  # first view (KLT lags along the flow), 0.1 px per px: KITTI 01 klt 0.491 -> 0.390, hybrid 0.569
  # -> 0.247, but KITTI 00 klt 0.405 -> 0.688 (15 px klt); dropping the observations that moved
  # more than 20 px a frame: KITTI 01 klt 0.268 -> 0.250, KITTI 00 0.403 -> 0.693 (11 px klt,
  # max_iterations 2).
  track_drift_px: 0.3
  # Re-measured with the blended frames (klt KITTI 00 / 01, preset 0.374 / 0.251 m): track_drift_px 0.2 ->
  # 0.371 / 0.278, 0.4 -> 0.394 / 0.215; pixel_sigma 0.7 -> 0.363 / 0.420; window_keyframes 10 -> 0.421 /
  # 0.292; frozen_views 2 -> 0.410 / 0.250; max_iterations 5 -> 0.396 / 0.342 (and 1.5x the cost).
  # > 0: cut each front-end track into landmarks of at most this many keyframes (a drifting track's
  # segments as separate points). klt, KITTI 00 / 01 / 03 with constant sigma: 2 -> 0.502 / 0.241 /
  # 1.146 (BA ~ the front end: two-view landmarks add little), 3 -> 1.109 / 0.307 / 1.551, 4 ->
  # 0.600 / - / 1.336; hybrid KITTI 01: 2 -> 0.111, 3 -> 0.212; the synthetic test drive: 4 -> 0.15 m against
  # 0.06 m uncut (the raw chain 0.18 m). Off: the age-grown sigma above
  # keeps the long tracks' baseline and helps where cutting does not. Re-measured with the age-grown
  # sigma and the blended frames (klt / hybrid KITTI 01 / 00 / 03): 4 -> klt 0.145 / 0.527 / 0.947,
  # hybrid 0.271 / 0.482 / 1.043; 6 -> klt 0.138 / 0.519 / 0.877, hybrid 0.185 / 0.293 / 0.755; 0 ->
  # klt 0.251 / 0.374 / 0.469, hybrid 0.548 / 0.225 / 0.592: the highway still wants short landmarks
  # and the city long ones.
  max_track_keyframes: 0
  # > 0: also cut a track once it moved this many pixels from its segment's first view. Projected
  # with GT poses, KITTI 01 (highway, 60-100 px of flow per keyframe) tracks lag the geometry by
  # +1.1 px along their flow at the newest view and -0.6 px at the first (KLT under-tracks large
  # displacements, which the window reads as a shorter step: its per-keyframe scale against GT ran
  # 0.84-0.95 there, the same from GT poses as from the front end's). With guard_step_ratio 1.5,
  # klt / hybrid KITTI 00 / 01 / 03: 200 -> klt 0.736 / 0.183 / 1.259, hybrid 0.244 / 0.363 / 1.610;
  # 300 -> klt 0.556 / 0.302 / 0.780, hybrid 0.220 / 0.288 / 0.471 (0: klt 0.405 / 0.491 / 0.559,
  # hybrid 0.230 / 0.569 / 0.549). Fixes KITTI 01 for klt only by breaking KITTI 00 and 03: off.
  max_track_px: 0
  # A solve is rejected (the window keeps its estimate) when a free keyframe's refined step is
  # longer or shorter than the front end's by more than this factor or turned from its direction
  # by more than guard_step_deg: one collapsed solve is otherwise frozen in for good (with
  # max_track_px 200 two KITTI 01 keyframe steps came out 3x and 6x long, 25 and 50 deg off: ATE
  # 5.65 m; with the guard 0.183 m). With the rest of this preset it never fires on KITTI 00/01/03
  # (same ATE to the digit). Tighter it acts as a scale prior and disagrees between clips (1.05 and
  # 2 deg: KITTI 01 hybrid 0.112, klt 0.389; KITTI 00 klt 0.608).
  guard_step_ratio: 1.5
  guard_step_deg: 10.0
  # LM iterations per solve: the window is warm-started from the last solve (each keyframe is solved
  # window_keyframes times as the window slides), and on a KITTI 00 window the error after 2
  # iterations is within 0.05 % of 5 iterations' (463.51 vs 463.27 from 577.87), at 0.3 of the cost
  # (each iteration one elimination, ~20 ms for 300 landmarks and 18 poses). klt (11 px LK window)
  # / hybrid, KITTI 00 / 01 / 03 (first_fixed_keyframes 1): 5 -> klt 0.428 / 0.352 / 0.510, hybrid
  # 0.230 / 0.569 / 0.549; 3 -> klt 0.418 / 0.296 / 0.486, hybrid 0.216 / 0.565 / 0.613; 2 (this) ->
  # klt 0.403 / 0.268 / 0.488, hybrid 0.210 / 0.553 / 0.574, BA time 0.5-0.6 of 5's. Two
  # bench_backend_ba runs side by side (klt, KITTI 00 / 01 / 03, BA/FE): 5 iterations and every
  # frozen view 0.69 / 0.60 / 1.09, this preset 0.34 / 0.34 / 0.54 (hybrid 0.10 / 0.07 / 0.11).
  max_iterations: 2
  # Landmarks per solve (the cost is linear in them): those seen by the newest keyframe first, then
  # by track length. One bench_backend_ba run, both settings (ATE KITTI 00 / 01 / 03, BA/FE cost):
  # 300 (this) -> klt 0.378 / 0.268 / 0.473 (0.36 / 0.26 / 0.48), hybrid 0.214 / 0.551 / 0.591 (0.11 / 0.09 /
  # 0.15); 200 -> klt 0.372 / 0.310 / 0.415 (0.27 / 0.18 / 0.33), hybrid 0.205 / 0.381 / 0.617
  # (0.08 / 0.05 / 0.11): a quarter less cost, better on four of six; 150 -> klt 0.369 / 0.417 / 0.699.
  # But the comparison suite with 200: hybrid+gtsam-ba KITTI 03 0.535 -> 0.861 m and the held-out
  # synthetic drive 0.211 -> 0.324 m (KITTI 01 0.553 -> 0.388), klt's mean unchanged (0.453 -> 0.448):
  # the longest clip decides, 300.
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
  # KITTI 01 is not the focal length's: given COLMAP's fx (bench_backend_ba --focal-scale 0.977) klt alone
  # scores 0.076 m and this preset 0.438 m; there outliers decide (cauchy 0.111, outlier_px 2 0.153,
  # cauchy + outlier_px 2 0.093, track_drift_px 0 0.110; min_parallax_deg 2 0.378, window_keyframes 16
  # 0.252, odometry_sigma_trans_rel 0.02 0.250), none under klt's own. At the file's fx cauchy is worse
  # (0.424, with outlier_px 2 0.424, with track_drift_px 0 0.463). KITTI 00 at x0.972: klt 0.230, this
  # preset 0.221. The synthetic world's KLT (1241x376, 2.5 m a frame) has no lag along the flow (+0.000 px
  # median against the truth, bench_klt_lag.py): the lag measured on KITTI 01 is the real images' or
  # their calibration's (bench_gt_triangulation --focal-scale 0.977: PnP on points triangulated from GT
  # poses, rotation error 0.198 -> 0.114 deg, step ratio 1.010 -> 0.988). Nor are the movers the front
  # end's RANSAC outliers: leaving out the tracks its essential matrix rejected at the keyframe, KITTI 00 /
  # 01 / 03 0.368 / 0.396 / 0.524 m (every track it ever rejected: 0.392 / 0.431 / 0.432) against 0.374 /
  # 0.251 / 0.469.
  # Which tracks cost KITTI 01 (2026-12-25, one run each): each klt track triangulated from the GT poses
  # over all its keyframe views, its worst reprojection error the oracle's verdict. Leaving out the
  # tracks worse than 1 / 2 / 4 px (41 / 30 / 21 % of the observations) gives 0.213 / 0.260 / 0.218 m
  # (RPE rot 0.040-0.041 deg against 0.060 with all, klt 0.038): the bad tracks turn the window's
  # rotations, but even the oracle stays above klt's 0.191. At COLMAP's fx (x0.977, klt alone 0.076)
  # 0.092 / 0.134 / 0.191 against 0.438. The focal that fits the GT poses best is not COLMAP's: the
  # median track RMS residual over GT-triangulated points is least at x0.990 on KITTI 01 (0.54 px; 0.66
  # at x1, 0.62 at x0.977) and still falling at x1.01 on KITTI 00 (1.41 px, whose GT poses are noisier).
  # Also tried and removed: each observation's sigma widened along its patch's weak gradient direction
  # (the aperture problem: on KITTI 01 the GT residual's 90th percentile along the flow is 10.4 px where
  # the window's gradient energy along the flow is under a tenth of its total, 2.3 px where it is over
  # 0.7), by 1 / sqrt(max(lambda_min / lambda_max, f)): f 0.1 -> KITTI 01 / 00 / 03 0.332 / 0.510 /
  # 0.337, f 0.03 -> 0.319 / 0.528 / 0.349; dropping those views instead (lambda ratio under 0.1 / 0.2):
  # 0.334 / 0.431 / 0.726 and 0.401 / 0.469 / 0.626 (this preset 0.251 / 0.374 / 0.469).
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
  # Tried and removed (klt of the 15 px LK window, KITTI 01 / 00 / 03): the translation's sigma
  # split along / across the step (direction 0.005 rad, rotation 0.002 rad): klt 0.437 / 0.371 /
  # 0.665 (0.491 / 0.405 / 0.559 without), hybrid 0.535 / 0.231 / 0.616 (0.569 / 0.230 / 0.549).
  # With rotation and direction held to 0.001 and no Cauchy kernel KITTI 01 stayed at 0.46-0.52 m
  # (klt, hybrid), and fell to 0.29 / 0.18 only with the length held to 1 % too: KITTI 01's error
  # is the window's scale (its keyframe steps' length against GT drifts 0.9 -> 1.16, the front
  # end's 1.0 -> 1.09), not its steps' direction.
  odometry_sigma_rot: 0.01
  odometry_sigma_trans_rel: 0.1
  # The front end's length unit in the back end's unit: median length ratio of this many recent
  # keyframe steps, applied to its relative poses (initialisation, priors, non-keyframes). 0: the
  # units are taken as equal, so the odometry prior above pulls the window towards the front end's
  # scale instead of following the window's own.
  scale_ratio_steps: 0
  # > 0: the front end's length of each keyframe step as a (Gaussian) range factor of this sigma
  # relative to the length: a scale-only prior. The refined KITTI 03 trajectory's per-keyframe scale
  # against GT (klt, constant sigma) ran 0.88 -> 1.12 over the clip, the front end's 0.93 -> 1.02.
  # With track_drift_px 0.3, 0.01 pulls KITTI 01 towards the front end (klt 0.491 -> 0.312, hybrid
  # 0.569 -> 0.206) but undoes the gain elsewhere (KITTI 00 klt 0.405 -> 0.491, hybrid 0.230 -> 0.286;
  # KITTI 03 klt 0.559 -> 1.020, hybrid 0.549 -> 0.777): off. For hybrid alone, whose scale is
  # anchored to the road (today's back end, KITTI 01 / 00 / 03 0.548 / 0.225 / 0.592 without): 0.02 ->
  # 0.349 / 0.243 / 0.690, 0.05 -> 0.495 / 0.209 / 0.667: not the front end's 0.149 on the highway.
  scale_sigma_rel: 0.0
  # > 0: each keyframe step's length pulled (range factor, this sigma relative to its length) to the
  # length that puts the road under the keyframe at the reference height: the plane fitted to the
  # tracks the keyframe sees in the road region (triangulated against their oldest view in the last
  # ground_span keyframes), its height against the median of the first ground_calibration heights (the
  # road under a car stays at one height: a scale that cannot drift). A camera on a car: 0 for a
  # handheld or flying one. bench_backend_ba.py, one run each, ATE KITTI 01 / 00 / 03 [m]:
  #   0 (before):  klt 0.251 / 0.374 / 0.469, hybrid 0.487 / 0.191 / 0.779, orb-map 0.211 / 0.235 / 0.848
  #   0.05 (this): klt 0.251 / 0.237 / 0.347, hybrid 0.488 / 0.170 / 0.466, orb-map 0.211 / 0.235 / 0.970
  #   (klt alone 0.191 / 0.441 / 0.787, hybrid 0.263 / 0.305 / 0.961, orb-map 0.156 / 0.223 / 0.473;
  #   COLMAP 0.347 / 0.383 / 0.524); klt 0.02 -> 0.251 / 0.255 / 0.402, 0.01 -> 0.251 / 0.432 / 0.716;
  #   klt with ground_calibration 5 -> 0.250 / 0.227 / 0.466, 3 -> 0.253 / 0.221 / 0.466.
  # The 25 fps synthetic dashcam (bench_real_clips' dash25, 960x540, exact GT): klt+gtsam-ba 0.196 -> 0.100 m,
  # hybrid+gtsam-ba 0.374 -> 0.117 (klt alone 0.221, hybrid 0.156; 39 steps held); the 416x128 synth25 finds no
  # road (too few road tracks at that size) and stays as it was.
  # KITTI 01 does not change: its 50-frame highway gives 17 keyframes, 7 with too few road tracks, so at
  # most 4 steps are held after the reference; orb-map's keyframes see few road points (100 of 128 on
  # KITTI 03 found no road; its change there is the back end's chaos: 4 steps held). The landmarks of
  # the solves alone (300, the longest tracks) held 0-40 road points a keyframe on KITTI 01: too few,
  # hence the separate triangulation. Held to GT step lengths instead (scale_sigma_rel 0.002 on a chain
  # rescaled to GT), klt+gtsam-ba reaches 0.123 / 0.065 m on KITTI 01 / 00 (klt so rescaled: 0.034 /
  # 0.088): on the highway the window's rotations, not only its scale, are what it loses.
  ground_sigma_rel: 0.05
  ground_calibration: 10
  ground_span: 3                  # road points triangulated against their oldest view in the last 3 keyframes
  road_top: 0.6                   # the road region: rows below this fraction of the height (2 cy) ...
  road_half_width: 0.3            # ... within this fraction of the width (2 cx) of the principal point
  ground_min_points: 20           # plane inliers needed
  ground_gate: 0.2                # a road height further than this from the reference (|log|) is not the road
  # The final trajectory's frames between keyframes: the front end's motion from both neighbouring
  # keyframes, scaled to the interval's refined length and blended by the frame's place in it (false:
  # composed onto the frame's own keyframe, as online, which jumps at the next keyframe). ATE
  # KITTI 01 / 00 / 03 (benchmarks/bench_backend_ba.py): klt+gtsam-ba 0.268 / 0.378 / 0.473 ->
  # 0.251 / 0.374 / 0.469 m, hybrid+gtsam-ba 0.551 / 0.214 / 0.591 -> 0.548 / 0.225 / 0.592,
  # orb-map+gtsam-ba - / 0.344 / 1.435 -> 0.525 / 0.347 / 1.433.
  interpolate_frames: true
  # > 0: every solve also refines one focal length (fx = fy, principal point held; GTSAM's Cal3f with
  # GeneralSFMFactor2), with a prior of this sigma (relative) at its last estimate: COLMAP refines the
  # focal length in its bundle adjustment and puts these KITTI clips at 0.97-0.98 x the published fx.
  # bench_backend_ba.py, klt, ATE KITTI 00 / 01 / 03 [m]: 0 -> 0.374 / 0.251 / 0.469; 0.02 -> 0.256 /
  # 0.459 / 0.467 (estimate x0.969 / x1.007 / x0.985); 0.01 -> 0.264 / 0.982 / 0.466 (replayed steps);
  # hybrid 0 -> 0.225 / 0.548 / 0.592, 0.02 -> 0.337 / 0.789 / 0.687: the 50-frame highway (17 solves,
  # too few to find the focal length) and hybrid lose, so it is off. With the K given 10 % off (a --fov
  # guess, --focal-scale), klt alone / held / 0.02: x1.1 KITTI 00 1.958 / 1.653 / 0.491 m (estimate
  # x0.883, the truth ~x0.88), KITTI 03 1.183 / 1.134 / 1.073 (x0.902); x0.9 KITTI 00 1.102 / 0.973 /
  # 0.574 (x1.080), KITTI 03 1.008 / 1.604 / 1.334 (x1.089): the estimate finds the focal length, but
  # the front end's own poses stay made at the wrong K; vo-run --self-calibrate corrects the front end
  # itself. The simulated drive (tests/test_backend_ba.py) with K x1.08: estimate within 0.4 %.
  focal_sigma: 0.0
  # The estimate stays within this fraction of the front end's first focal length.
  focal_max_change: 0.2
