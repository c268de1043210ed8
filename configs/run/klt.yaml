# KLT monocular VO (baselines.opencv_vo.KltFrontEnd). baselines.opencv_vo.KltConfig mirrors these
# values (a test checks). Pixels refer to the input images. `vo-run --config FILE` reads a copy; a
# partial `options:` mapping overrides only what it names.
frontend: klt
options:
  # --- essential matrix (cv2.findEssentialMat + recoverPose) ---
  ransac_method: usac_default     # ransac | usac_accurate | usac_magsac | usac_default | lmeds; usac_default: same ATE
                                  # as usac_accurate on KITTI 00/01/03, E 0.94 -> 0.55 ms
  ransac_threshold_px: 1.0        # distance to the epipolar line
  ransac_confidence: 0.999
  ransac_max_iters: 1000
  cheirality: linear              # E's decomposition: linear (vectorised; same ATE on 00/01/03, -5 ms a frame) or opencv (recoverPose)
  min_inliers: 40
  # --- tracking loss (the frame falls back to constant velocity, flagged tracking_lost) ---
  min_features: 100               # tracks alive; fewer: black, blurred or textureless frame
  min_matches: 60                 # tracks shared with the keyframe
  static_flow_px: 0.5             # median flow to the previous good frame below this: static/repeated frame
  max_lost_frames: 5              # consecutive losses before the current frame becomes a new keyframe
  # --- keyframes ---
  keyframe_flow_px: 8.0           # median flow to the keyframe that makes a new keyframe
  keyframe_min_matches: 400       # ... or fewer shared tracks than this
  keyframe_min_match_fraction: 0.5  # ... capped at this fraction of the keyframe's own tracks: on a 416x128 image klt
                                  # tracks ~300 corners and the fixed count keyframed every frame. ATE synthetic
                                  # drive at 25 fps / held-out synthetic 2.010 / 0.905 -> 0.123 / 0.568 m (0.3: 0.115,
                                  # 0.7: 0.104 on the first); KITTI 00 / 01 / 03 unchanged (0.441 / 0.191 / 0.786 m)
  # --- triangulation and relative scale ---
  max_reprojection_px: 2.0
  min_triangulation_angle_deg: 0.2
  min_scale_points: 15            # points known from the previous pair needed for the depth-ratio scale
  max_structure_error_px: 3.0     # known points must land within this (+ fraction x flow) of their matches
  structure_error_flow_fraction: 0.2
  # --- fallback when the essential matrix fails ---
  structure_pnp: true             # PnP-RANSAC on the keyframe's triangulated points when E fails (a car creeping at a
                                  # light); off: lost. KITTI 03: 6 lost -> 6 posed by PnP, ATE 0.786 -> 0.787 m, rotation
                                  # error 0.045 -> 0.034 deg/frame; KITTI 00 / 01 and the synthetic drives unchanged
  pnp_threshold_px: 2.0
  pnp_min_inliers: 40
  pnp_iterations: 200
  # --- measurements for the back end (sigmas are heuristic, see MonoVOFrontEnd._sigmas) ---
  skip_measurements: true         # also measure against the keyframe before the last
  sigma_px_floor: 0.5
  sigma_rot_floor_rad: 0.002
  sigma_trans_floor_rel: 0.05
  # --- Shi-Tomasi corners and pyramidal Lucas-Kanade ---
  max_corners: 1500
  redetect_below: 1000            # re-detect in the empty grid cells below this many tracks (and at keyframes)
  overlap_corners: true           # re-detect in a second thread beside the frame's geometry (same poses)
  grid_cols: 8
  grid_rows: 4
  corner_quality: 0.01
  min_corner_distance_px: 10.0
  lk_window_px: 11                # ATE KITTI 00/01/03 0.441/0.191/0.786 m vs 0.493/0.252/0.985 at 15, LK 41 -> 18 ms (see KltConfig)
  lk_levels: 3
  lk_iterations: 30
  fb_threshold_px: 1.0            # forward-backward consistency
  backward_seed: end              # the backward track starts where the forward one ended (no motion); reference: at its start
  lk_back_levels: -1              # >= 0: the backward pass on this many levels first, what it does not bring back again on
                                  # lk_levels (hybrid's default, with reference seeds). bench_real_clips, ATE KITTI 00 / 01 /
                                  # 03 701-800 / 03 video (t_err) / synth25 / dash25 [m]: these 0.441 / 0.191 / 0.098 / 0.787
                                  # (1.31 %) / 0.123 / 0.221; reference, 0: 0.469 / 0.213 / 0.093 / 1.317 (1.78 %) / 0.162 /
                                  # 0.157 for 22-23 ms CPU a frame against 24-25 (KITTI 00: window 11 is OpenCV's cheap path);
                                  # end, 0: 0.450 / 0.195 / 0.094 / 0.507 (1.15 %) / 0.122 / 0.183 for 26-27 ms (most
                                  # tracks move beyond a level's reach and are checked twice): both off
