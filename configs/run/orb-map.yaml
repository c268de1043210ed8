# ORB monocular VO tracked against a local map (baselines.orb_map.OrbMapFrontEnd, the tracking thread of
# ORB-SLAM plus a local bundle adjustment). baselines.orb_map.OrbMapConfig mirrors these values (a test
# checks). Pixels refer to the input images. `vo-run --config FILE` reads a copy; a partial `options:`
# mapping overrides only what it names. Experimental (`orb-map`), ATE against the frame-to-frame `orb`
# (configs/run/orb.yaml) and klt (benchmarks/bench_real_clips.py): KITTI 00 0.223 m (orb 0.576, klt 0.441), KITTI
# 01 0.156 m (orb 0.319, klt 0.191), the KITTI 03 video 0.473 m, t_err 1.47 % (orb 3.013 m, 3.84 %; klt 0.787 m,
# 1.31 %), the 25 fps 416x128 synthetic drive 0.171 m (orb 0.542, klt 0.123), with the focal length
# self-calibrated (focal_sigma below); at about half orb's frame rate (bench_frontends KITTI 00, 2026-12-25: 25.3 against 53.1 fps, 0.95x the naive floor), so it is not vo-run's default (klt is).
# The measurements in the comments below were taken with the focal length held (before focal_sigma) unless
# they say otherwise.
frontend: orb-map
options:
  # --- ORB detection (as orb) ---
  n_features: 2000
  oversample: 3.0                 # detect n_features x oversample, keep the strongest per grid cell
  grid_cols: 8                    # bucketing: texture-rich cells cannot take every feature
  grid_rows: 4
  fast_threshold: 10
  scale_factor: 1.2               # ORB-SLAM's pyramid
  n_levels: 8
  patch_size: 31                  # descriptor patch and image border
  min_detection_height_px: 256    # smaller images are upsampled x2, x3, ... for detection
  pixel_centres: false            # true: keypoints of pyramid levels placed by pixel centres (OpenCV's level pixel x
                                  # scale is 0.1-0.3 px off a centre-aligned resize; baselines.opencv_vo.orb_level_to_image).
                                  # Measured worse on every clip (OrbDetectionConfig.pixel_centres has the figures), and on
                                  # the 300-frame synthetic path (bench_map_scale.py, seeds 7 / 0 / 1): -6.9 / -8.6 / -8.6 %
                                  # against -4.4 / -3.5 / -9.0 %
  min_features: 100               # fewer keypoints: the frame is lost as no_features (black, blurred)
  subpixel: true                  # keypoints refined by cv2.cornerSubPix (FAST's are integer pixels of their level):
                                  # ATE KITTI 00/01/03 0.22/0.62/0.62 m against 0.26/0.60/0.97 m without (BA as below)
  subpixel_window_px: 2           # half window of the refinement; scaled by each keypoint's octave (1.2^octave, its
                                  # shift limit too; tried 2026-12-24, removed) the synthetic path went -6.2/-5.0/-10.5 %
                                  # (seeds 7/0/1) and KITTI 00/01/03 0.234/0.141/1.199 m (t_err 1.78 %)
  subpixel_max_shift_px: 1.0      # a keypoint that would move further keeps its position
  # --- initialisation: essential matrix against a reference frame (also after max_lost_frames) ---
  init_ratio_test: 0.8            # Lowe's ratio for the brute-force matches to the reference
  init_max_hamming: 80
  ransac_method: usac_accurate    # USAC with local optimisation: half plain RANSAC's rotation error on KITTI
  ransac_threshold_px: 1.0        # distance to the epipolar line
  ransac_confidence: 0.999
  ransac_max_iters: 1000
  init_min_inliers: 80            # fewer matches than this: the reference is replaced by the current frame
  init_min_parallax_px: 3.0       # median parallax below this: low_parallax, wait for more motion. The derotated one
                                  # (with E's own rotation), capped at init_parallax_max_over_raw x the raw displacement:
                                  # a wrong rotation inflates it (seed 0, replay 1 of bench_map_scale: 10.1 px against
                                  # 1.6 px raw, a map that then pulled the focal length to its bound, path -69.7 %; capped,
                                  # -7.2 %)
  init_parallax_max_over_raw: 1.5 # a true rotation opposing the flow leaves a little more (synth25's first pair: 3.2
                                  # against 2.7 px); the cap at 1 (the smaller of the two) made it wait a fourth frame
                                  # (4 of 150 lost, ATE 0.171 -> 0.195 m)
  init_min_points: 60             # triangulated points the first map needs
  init_max_homography_ratio: 0.7  # wait while a homography explains more than this fraction of E's inliers (ORB-SLAM's
                                  # H-or-F choice as a gate; 1: off): the 25 fps 416x128 synthetic drive's first pair
                                  # had 0.80 and E's translation 48 deg off, KITTI's first pairs 0.2-0.56. ATE synth25
                                  # 3.434 -> 0.164 m (0.6-0.75 alike; 0.5: 0.257), KITTI 00 / 01 / 03 and the held-out
                                  # synthetic drive unchanged (0.301 / 0.453 / 0.406 / 0.551 m)
  # --- triangulation checks (the initial map, and new points when the map is thin) ---
  max_reprojection_px: 2.0        # in both views
  min_triangulation_angle_deg: 0.3
  # --- tracking: motion model -> guided search -> PnP-RANSAC -> motion-only refinement -> second search ---
  search_radius_px: 15.0          # window around each predicted projection (doubled once before giving up)
  refine_radius_px: 4.0           # window of the second search, at the refined pose
  max_hamming: 80                 # ORB-SLAM's TH_HIGH is 100; 80 keeps fewer wrong matches on KITTI
  search_ratio: 0.9               # best vs second-best Hamming distance in a window (ORB-SLAM: 0.9)
  min_matches: 30                 # matched map points needed to try PnP (ORB-SLAM: lost below 30 inliers)
  pnp_threshold_px: 2.5           # inlier reprojection error (ORB-SLAM: sqrt(5.991) px at level 0)
  pnp_iterations: 100             # the window matches are mostly right: RANSAC stops early
  pnp_confidence: 0.99
  refine_rounds: 3                # Levenberg-Marquardt rounds, outliers reclassified in between
  min_tracked: 30                 # inliers after refinement, else few_inliers
  pose_min_observations: 3        # the final pose uses points seen by 3+ keyframes (when 30+ are matched):
                                  # two-view points carry their angle cut's near bias (KITTI 03, 300
                                  # frames: ATE 4.0 m with them, 3.2 m without; KITTI 01: 0.56 m with 2, 0.62 m with 3)
  octave_weights: true            # ORB-SLAM's per-level information (64 % of the keypoints are above level 0): a keypoint
                                  # weighs scale_factor^(-2 octave) in the pose refinement and the local BA, whose Huber
                                  # kernel acts on the whitened error, and its inlier thresholds (pnp_threshold_px,
                                  # ba_huber_px) grow by scale_factor^octave (the chi-square test). ATE KITTI 00 / 01 /
                                  # 03 / synth25 / held-out synthetic: off 0.224 / 0.620 / 1.191 / 3.653 / 0.530 m, on
                                  # 0.301 / 0.453 / 0.406 / 3.434 / 0.551 m (video t_err 1.78 -> 1.05 %). With four
                                  # neighbouring settings (ba_huber_px 2.3 / 2.6, pose_min_observations 2 / 4) on:
                                  # KITTI 01 0.45 / 0.45 / 0.58 / 0.42, the video 0.23 / 0.81 / 0.53 / 1.23, KITTI 00
                                  # 0.31 / 0.36 / 0.26 / 0.26; off: the video 1.29 / 1.23 / 1.14 / 0.39. The weights
                                  # alone (no thresholds, kernel on the raw error): 0.234 / 0.641 / 1.003 / 3.885 / 0.543
  pose_min_angle_deg: 0.0         # ... and whose widest triangulation angle reaches this (0: off). KITTI 00 / 01 /
                                  # 03 / synth25 ATE: 0 -> 0.224 / 0.620 / 1.191 / 3.50 m; 1 -> 0.226 / 0.597 / 1.116 / -;
                                  # 1.5 -> 0.223 / 0.573 / 1.029 / 1.455; 2 -> 0.252 / 0.620 / 0.553 / -; 2.5 -> 0.270 /
                                  # 0.633 / 1.202 / 1.397; 3 -> 0.291 / 0.592 / 0.341 / 3.979 (KITTI 03 is chaotic:
                                  # its ATE swings 0.3-1.2 m between neighbouring settings). 1.5 is better on all four
                                  # but the held-out 416x128 synthetic drive (seed 2024, 120 frames): 0 -> 0.530 m,
                                  # 1 -> 3.203, 1.5 -> 2.144, 2 -> 1.804 (fewer wide-angle points at low resolution): off
  pose_depth_sigma_deg: 0.0       # the soft gate: each point whitened by its depth uncertainty (Z sigma / angle) along
                                  # its creation ray, projected into the frame (0: off). ATE KITTI 00 / 01 / 03 /
                                  # synth25: 0 -> 0.301 / 0.453 / 0.406 / 3.434 m; 0.02 -> 0.339 / 0.410 / - / -;
                                  # 0.03 -> 0.295 / 0.554 / - / -; 0.05 -> 0.301 / 0.600 / 0.323 / 3.431; 0.1 ->
                                  # 0.215 / 0.597 / 0.892 / 3.564; 0.3 -> 0.287 / 0.663; 1.0 -> 0.235 / 0.636: it
                                  # helps KITTI 00 and the video but costs the highway, where the far points are
                                  # what steer the scale well: off
  # --- keyframes and new map points ---
  kf_track_ratio: 0.9             # fewer tracked points than this x the last keyframe's: a keyframe (ORB-SLAM mono)
  kf_parallax_px: 5.0             # ... or this median derotated parallax to the last keyframe
                                  # (pose_min_angle_deg 0, KITTI 00 / 01 / 03: 0.224 / 0.620 / 1.191 m; parallax 3:
                                  # 0.349 / 0.547 / 1.003, 8: 0.364 / 0.620 / 1.695; track ratio 0.8: 0.224 / 0.620 /
                                  # 1.920, 0.95: as 0.9)
  kf_max_frames: 2                # ... or this many frames since it: frequent keyframes keep the map dense
                                  # on a 10 fps car (with 10, KITTI 01 measured 1.29 m ATE; with 2, 0.26 m).
                                  # Every frame (kf_min_frames 1 too, local_keyframes 10, triangulation_keyframes 1)
                                  # fixes the highway but not the video: KITTI 00/01/03 0.21/0.07/5.7 m (03 t_err
                                  # 6.7 %); with 2 triangulation pairs 03 is 3.5 m, with a 20-keyframe BA every
                                  # other keyframe 10.1 m, 4 held keyframes 6.6 m
  kf_min_frames: 2                # ... but not sooner than this unless fewer than thin_map_points are tracked:
                                  # the ratio rule alone made every KITTI 00 frame a keyframe (4.7 fps; 10.6 fps
                                  # and 0.17 m ATE with 2, against 0.20 m)
  triangulation_keyframes: 4      # new points from the new keyframe and each of the last 4, oldest (widest
                                  # baseline) first: with only the last one, short baselines biased the
                                  # new depths ~5 % near on the synthetic drive and the scale shrank.
                                  # On KITTI 01 the widest pairs bias far points far instead (GT-posed
                                  # triangulation of the same pixels: +10-25 % at 60-140 m, the keyframes
                                  # 8 frames apart 0.15-0.25 deg off in rotation). KITTI 01/00 ATE: 2: 0.56/
                                  # 0.25 m; 6: 0.47 m on 01, slower
  epipolar_px: 2.0                # matches searched along epipolar lines of the tracked poses
  new_point_max_hamming: 50       # ORB-SLAM's TH_LOW: a wrong match along the line gives a wrong depth
  new_point_ratio: 0.8
  new_point_min_angle_deg: 1.0    # ORB-SLAM's cos-parallax 0.9998; lower angles are noisy and, cut at a
                                  # threshold, biased near (3 BA iterations, ATE KITTI 00/01/03: 1.0: 0.26/0.53/
                                  # 4.78 m; 1.5: 0.30/0.48/5.03 m; 2.0: 0.41/0.62/3.86 m; converged BA, KITTI 01/00:
                                  # 1.0: 0.62/0.22 m; 1.5: 0.61/0.40 m; 2.0: 0.70/0.52 m)
  new_point_max_octave: 7         # new points only from keypoints found at or below this octave (7: all). 2 holds the
                                  # synthetic drives (300-frame path, seeds 7/0/1: +0.3/+1.6/-7.2 % against -4.4/-3.5/-9.0;
                                  # 4: -3.8/-1.5/-9.7) but the real clips lose: KITTI 00/01/03/synth25 0.265/0.202/1.528
                                  # (t_err 2.38 %)/0.199 m, 3: 0.233/0.172/1.507/0.149, against 0.223/0.156/0.473/0.171.
                                  # Tried 2026-12-24 and removed: new points only from matches found at the same octave in
                                  # both keyframes: seeds -2.4/-0.6/-8.8 %, but KITTI 00/01/03/synth25 0.243/0.148/0.720
                                  # (t_err 1.33 %)/0.158 m; octave difference 0..1: -5.2/-3.1/-8.3 %
  obs_lk_window_px: 0             # > 0: each keyframe observation of a map point moved by Lucas-Kanade (this window, <= 1 px)
                                  # from the point's latest earlier one: ORB's detected flow reads long at coarse octaves
                                  # (bench_keypoint_bias.py). The 300-frame synthetic drive's path, seeds 1 / 7 / 0 (off:
                                  # -9.0 / -4.4 / -3.5 %): 7 px -6.0 / -0.7 / -1.6 %, 11 px -12.5 / +0.0 / -2.4 %, 15 px
                                  # -11.5 / -1.7 / -2.6 %; but ATE KITTI 00 / 01 / 03 (off 0.223 / 0.156 / 0.473 m): 7 px
                                  # 0.278 / 0.206 / 1.167 (t_err 2.14 %), 11 px 0.211 / 0.137 / 1.076, 15 px 0.191 / 0.155 /
                                  # 1.062 (1.75 %); synth25 / dash25 7 px 0.165 / 0.061, 11 px 0.242 / 0.114 m: off
  obs_lk_levels: 0                # ... with these pyramid levels. 7 px, 2 levels: seeds -6.8 / -0.3 / -2.9 %, ATE KITTI 00 / 01 /
                                  # 03 / synth25 / dash25 0.241 / 0.151 / 0.494 (t_err 1.60 %) / 0.180 / 0.074 m against off's
                                  # 0.223 / 0.156 / 0.473 (1.47 %) / 0.171 / 0.066: the test's world holds, the real clips lose
  obs_lk_fb_px: 0.0               # ... kept where tracked back within this. 7 px, 0.2: seeds -7.3 / +1.1 / -4.2 %, KITTI 03
                                  # 0.427 m; with 2 levels too: seeds -9.1 / -0.9 / -2.3 %, ATE 0.231 / 0.161 / 0.513 (1.49 %) /
                                  # 0.160 / 0.113 m
  obs_align_half_px: 0            # > 0: each keyframe observation of a map point, and the second view of each new point, aligned
                                  # (baselines.patch_align, SVO's feature alignment; 4: an 8x8 patch) against the point's first kept
                                  # observation, its patch warped by the affine map of the two poses and the point's depth: the
                                  # same surface point in every view, where re-detected ORB keypoints read the flow long (seed 1,
                                  # median radial error +0.041 px detected, +0.007 aligned with true depth and poses). The 300-frame
                                  # synthetic path, medians of 4 replays (bench_real_clips' perturbation), seeds 7 / 0 / 1: off
                                  # -4.7 / -2.9 / -11.3 %, 4: +0.2 / +3.1 / -8.6 % (the common shrinking is gone; what is left is
                                  # each world's own walk, and seed 1's moving cars: without them its off run ends at 0.94 instead
                                  # of 0.87 of its speed). Real clips, medians of 3 replays, ATE KITTI 00 / 01 / 03 / synth25 /
                                  # dash25: off 0.220 / 0.156 / 0.602 (t_err 1.75 %) / 0.196 / 0.052 m, 4: 0.241 / 0.150 / 0.834
                                  # (1.70 %) / 0.225 / 0.095 (these with its first, forward-additive form; the inverse-compositional
                                  # one: KITTI 00 / dash25 0.225 / 0.098, seed 7 unperturbed -1.2 % against -0.3), and it costs
                                  # frame rate (KITTI 00: 21.9 -> 13.4 fps in one run before that form and the cached reference
                                  # gradients; the alignment is still 2.3 of the run's 13 s): off
  obs_align_max_shift_px: 1.0     # ... kept where it moves at most this far from the detection. 0.5: ATE 0.223 / 0.139 / 1.008
                                  # (1.83 %) / 0.205 / 0.047 m; seeds 7 / 0 / 1 -2.3 / -2.8 / -10.0 % (3 replays; one of seed 0's
                                  # re-initialises, off or on, and its path is -70 %)
  obs_align_max_residual: 12.0    # ... and its RMS difference (patch means removed) stays under this many gray levels
  obs_align_keyframes: 30         # keyframe images kept as references (older points start from their oldest kept view)
  thin_map_points: 300            # a keyframe observing fewer points than this accepts min_triangulation_angle_deg
                                  # (sharp turns: KITTI 03 lost 12 frames and re-initialised without it)
  # --- local bundle adjustment (Levenberg-Marquardt, Schur complement, Huber) at every keyframe ---
  local_ba: true                  # without it KITTI 00 measured 1.70 m ATE instead of 0.50 m
  ba_keyframes: 10                # the window: the last 10 keyframes and the points they observe twice or more
                                  # (KITTI 03, 300 frames: 2.7 m ATE; with 6, 3.2 m). With the BA converged
                                  # (below), KITTI 01/03 ATE: 10: 0.60/0.97 m; 8: 0.42/1.45 m; 6: 0.22/4.32 m
  ba_fixed_keyframes: 2           # the oldest 2 are held: that fixes the gauge and the scale of the window
                                  # (KITTI 01 ATE 0.62 m; 4: 0.53 m; 3 of a 12-keyframe window: 0.55 m; up to 20
                                  # older keyframes' views of the window's points added, held: 0.59-0.66 m). The 300-frame
                                  # synthetic drive's path, seeds 7 / 0 / 1 (bench_map_scale.py; these settings -4.4 / -3.5 /
                                  # -9.0 %): 3 held -4.8 / -6.8 / -5.4 %; 4 of 12 -3.8 / -3.1 / -6.5 %; 6 of 14 -4.2 / -2.9 / -6.4 %
  ba_iterations: 10               # at most; the scale is the window's weakest direction: 3 stopped short of it and
                                  # the map shrank on KITTI 03 (a synthetic window: tests/test_local_ba.py).
                                  # ATE KITTI 00/01/03 (t_err 03), no subpixel: 3: 0.26/0.53/4.78 m (5.43 %);
                                  # 4: 0.37/0.56/2.56 m (3.16 %); 6: 0.42/0.66/0.69 m (1.30 %);
                                  # 10: 0.37/0.67/0.85 m (1.35 %); 10 with ba_rel_tol 0.001: 0.26/0.60/0.97 m (1.60 %)
  ba_huber_px: 2.45               # kernel threshold; observations beyond it afterwards are removed
  ba_rel_tol: 0.001               # stop the iterations once a step lowers the cost by less than this fraction
                                  # Tried and removed: BA observations of points triangulated under a0 weighing
                                  # (a/a0)^2: a0 = 2 deg KITTI 00 / 01 / 03 0.210 / 0.580 / 1.991 m, 5 deg 0.284 / 0.481 / 2.588
                                  # The 300-frame synthetic drive's scale (path with the first baseline's unit; the test's
                                  # seed 7, seeds 0 and 1): these settings -4.4 / -3.5 / -9.0 %; the BA converged (30
                                  # iterations, ba_rel_tol 1e-5) -1.4 / -1.4 / -8.3 %, but KITTI 00 / 01 / 03 / synth25 /
                                  # dash25 0.248 / 0.117 / 1.460 (t_err 2.35 %) / 0.273 / 0.161 m. The map shrinks along
                                  # every seed (speed ratio 1.0 -> 0.83-0.95 over 300 m): the local BA does not (its window
                                  # span moves by -0.003 % a keyframe on average), each new keyframe's tracked step is already
                                  # short. Not the cause, measured with ground truth: moving cars (their keypoints dropped:
                                  # seed 1 -9.1 %), depth edges, new points' angle cut (points at 1.0-1.3 deg sit 1.2 % near,
                                  # a tenth of them; new_point_min_angle_deg 1.5: seed 1 -8.0 %), the resolution (832x256:
                                  # -6.0 / -3.5 %), the focal length (held: -0.9 / -4.1 / -9.6 %), the tracking: on seed 1
                                  # without local BA, tracked against map points moved to their ground-truth positions (in
                                  # the map's unit) as they are made, the path is -1.4 % (speed ratio 1.00 for 250 frames),
                                  # against -31 % with its own points: the shrinking is in the points the map makes (local
                                  # BA takes -31 % to -9 %), not in the tracking. No angle cut does not cure it
                                  # (new_point_min_angle_deg 0.3: seed 1 -9.7 %, with pose_min_angle_deg 1.0 -7.8 %; 0.5 / 0.25:
                                  # seeds 1 / 7 -9.7 / -5.5 % and -7.2 / -2.0 %). Seed 1's new points by depth over their
                                  # pair's baseline, depth / truth: 0-5 1.016, 5-10 1.000, 10-20 0.993, 20-40 0.942 (a
                                  # twentieth of them); by 50-frame bin 0.996-0.998 in every bin, so its faster fall after
                                  # frame 100 is not in the points made there (2026-12-25). What
                                  # is biased: a new point's keypoint in the older keyframe sits 0.03-0.06 px (median)
                                  # closer to the principal point than the true projection of the newer one's, so radial
                                  # flows read long and new points come out near (subpixel off / a 4 px window: -11.3 /
                                  # -11.7 % on seed 1)
  focal_sigma: 0.005               # self-calibration, as COLMAP refines the focal length in its BA: each local BA refines
                                  # one fx = fy multiplier, prior sigma this relative to the last estimate (0: K held).
                                  # COLMAP's self-calibration puts the KITTI 00 / 01 clips at 0.972 / 0.977 x the
                                  # published fx, and klt with fx x 0.98 scores 0.243 / 0.050 / 0.697 m (KITTI 00 / 01
                                  # / 03, against 0.441 / 0.191 / 0.787). ATE KITTI 00 / 01 / 03 / synth25 / dash25:
                                  # held 0.301 / 0.453 / 0.406 / 0.164 / 0.055 m; these four lines 0.223 / 0.156 /
                                  # 0.473 / 0.171 / 0.066 (estimate 0.967 / 0.981 / 0.980 / 1.000 / 0.997; KITTI 03
                                  # t_err 1.05 -> 1.47 %). KITTI 03 swings with any setting: 0.41 / 0.51 / 0.58 / 0.81 m
                                  # at 35 / 25 calibration keyframes, sigma 0.002 / 0.003. Given a K 10 % off (a --fov
                                  # guess), KITTI 00 x0.9 / x1.1: 0.247 / 0.178 m, estimate 0.965 / 0.971, held 1.080 /
                                  # 1.566 (klt 1.102 / 1.958); dash25 x0.9 / x1.1: 0.251 / 0.219 against 0.346 / 0.273.
                                  # The 300-frame synthetic drive (exact K, unit = the first baseline): path -4.4 %
                                  # (held -0.9 %), speed drift -2.8 % (held -2.8 %). The plain random walk (no
                                  # calibration phase) at 0.003 / 0.01: 0.224 / 0.409 / 0.591 / 0.206 / 0.052, 0.253 /
                                  # 0.494 / 1.339 / 0.196 / 0.050: it converges, but the young map was built at the given K
  focal_calibration_keyframes: 30 # while the map has at most 30 keyframes the local BA spans all of them, only the first
                                  # held and the first baseline's length held (the map's unit), and no point is culled
                                  # for being out of view (it still ties the held keyframes to the newest). A second held
                                  # keyframe, posed at the given K, pins the focal length: KITTI 01 0.396 m, the 300-frame
                                  # synthetic path -6.5 %; with the culling: 0.173 m and -6.7 %
  focal_calibration_sigma: 0.01   # the prior sigma during that phase (with it held, KITTI 01 0.522 m)
  focal_max_change: 0.2           # the estimate stays within +-20 % of the given focal length
  # Tried 2026-12-25 and removed: the bundle-adjustment back end's road prior inside orb-map (each keyframe's
  # step held in the local BA, a 5 % prior, to the length that keeps the road plane of its map points at the
  # first 10 keyframes' median height). With the points' own positions it fed back (their heights do not
  # follow a stretched step): seed 7 path +37 %. Triangulated afresh against the last 3 keyframes, the
  # 416x128 drive's road heights spread 0.5-2.2 units from keyframe to keyframe: seeds 7 / 1 -14.6 / -3.2 %
  # (2 % prior: -9.0 / -17.0 %) against -4.4 / -9.0 % without.
  # --- the local map and culling (ORB-SLAM's MapPointCulling) ---
  local_keyframes: 5              # points seen in the last 5 keyframes are searched in every frame
                                  # (10: KITTI 00/01/03 0.21/0.38/3.18 m against 0.22/0.62/0.62 m; 15, 20 as 10)
  cull_min_visible: 5             # found-ratio test once a point was predicted in view this often
  cull_found_ratio: 0.25          # found / predicted-in-view below this: culled
  cull_min_observations: 3        # keyframes that must observe a point within 2 keyframes of its creation
  # --- loss ---
  relocalise_keyframes: 5         # on loss: descriptor matches + PnP against each of the last 5 keyframes
  reloc_ratio_test: 0.8
  reloc_min_inliers: 40
  max_lost_frames: 10             # consecutive losses before the map is dropped and re-initialised
  # --- threads ---
  async_mapping: false            # a keyframe's mapping (new points, local BA, culling) runs while the next frame is
                                  # detected (ORB-SLAM's local-mapping thread); the map and the tracked poses are the
                                  # same, keyframes report their tracked pose. bench_frontends KITTI 00, on / off:
                                  # 28.0 / 27.5 fps with 2 OpenCV threads (OpenCV already fills both cores), 26.2 /
                                  # 22.7 with 1; ATE KITTI 00 / 01 / 03 0.300 / 0.446 / 0.408 m (off 0.301 / 0.453 /
                                  # 0.406); orb-map+gtsam on the video 0.448 m (off 0.330: the pose graph wants the
                                  # refined keyframes): off. Tracking the next frame against the map as it was before
                                  # the mapping (ORB-SLAM's full concurrency, emulated in sequence): KITTI 00 / 01 / 03
                                  # 0.398 / 0.406 / 2.433 m, synth25 0.294, dash25 0.070: the next frame needs the new points
  # Tried and removed: a road-plane scale anchor (two_view.fit_ground_plane on the map points in the road region
  # at each keyframe, the map rescaled about the keyframe towards the first 5 keyframes' median camera height by
  # gain x the log ratio beyond a dead band, over an 8-10 keyframe median). KITTI 01 / 00 ATE: gain 0.3, band 0.03
  # -> 0.367 / 0.954 m; 0.1, 0.05 -> 0.442 / 0.545; 0.2, 0.08 -> 0.451 / 0.775 (0.453 / 0.301 without): ORB finds
  # 14-220 road points a keyframe and their height scatters ~8 %, as much as the drift it should correct
  # --- measurements for the pose-graph back end (sigmas are heuristic, as orb's) ---
  sigma_px_floor: 0.5
  sigma_rot_floor_rad: 0.002
  sigma_trans_floor_rel: 0.05
