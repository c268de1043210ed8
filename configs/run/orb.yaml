# The ORB VO, `orb` (baselines.opencv_vo.OrbFrontEnd): an essential matrix per frame against the last
# keyframe and a depth-ratio scale chain. baselines.opencv_vo.OrbConfig mirrors these values (a test
# checks). Pixels refer to the input images. The map-based tracker is `orb-map` (configs/run/orb-map.yaml):
# better on KITTI 00, the KITTI 03 video and the 25 fps synthetic drive, worse on KITTI 01. vo-run's default is klt
# (configs/run/klt.yaml), ahead of orb on every clip measured.
frontend: orb
options:
  # --- essential matrix (cv2.findEssentialMat + recoverPose) ---
  ransac_method: usac_default     # ransac | usac_accurate | usac_magsac | usac_default | lmeds; USAC's
                                  # local optimisation halves the rotation error on KITTI vs plain RANSAC;
                                  # usac_default: the same ATE as usac_accurate on KITTI 00/01/03, faster
  ransac_threshold_px: 1.0        # distance to the epipolar line
  ransac_confidence: 0.999
  ransac_max_iters: 1000
  cheirality: linear              # E's decomposition: linear (vectorised; ATE 0.576/0.319/3.013 m vs 3.011 on 03) or opencv
  min_inliers: 40
  # --- tracking loss (the frame falls back to constant velocity, flagged tracking_lost) ---
  min_features: 100               # fewer: black, blurred or textureless frame
  min_matches: 60                 # correspondences with the keyframe
  static_flow_px: 0.5             # median flow to the previous good frame below this: static/repeated frame
  max_lost_frames: 5              # consecutive losses before the current frame becomes a new keyframe
  # --- keyframes ---
  keyframe_flow_px: 8.0           # median flow to the keyframe that makes a new keyframe
  keyframe_min_matches: 300       # ... or fewer correspondences than this
  keyframe_min_match_fraction: 0.5  # ... capped at this fraction of the keyframe's features (as klt; orb keeps 2000, so KITTI and synthetic are unchanged)
  # --- triangulation and relative scale ---
  max_reprojection_px: 2.0
  min_triangulation_angle_deg: 0.2
  min_scale_points: 15            # points known from the previous pair needed for the depth-ratio scale
  max_structure_error_px: 3.0     # known points must land within this (+ fraction x flow) of their matches
  structure_error_flow_fraction: 0.2
  # --- fallback when the essential matrix fails ---
  structure_pnp: false            # PnP-RANSAC on the keyframe's triangulated points when E fails (klt's default); for orb
                                  # ATE KITTI 00 / 01 / 03 0.576 / 0.319 / 3.030 m (off 3.013 on 03, 2 frames lost there),
                                  # synthetic drive at 25 fps 1.199 (off 0.542), held-out synthetic 0.733 (off 1.373): off
  pnp_threshold_px: 2.0
  pnp_min_inliers: 40
  pnp_iterations: 200
  # --- measurements for the back end (sigmas are heuristic, see MonoVOFrontEnd._sigmas) ---
  skip_measurements: true         # also measure against the keyframe before the last
  sigma_px_floor: 0.5
  sigma_rot_floor_rad: 0.002
  sigma_trans_floor_rel: 0.05
  # --- ORB detection and matching ---
  n_features: 2000
  oversample: 3.0                 # detect n_features x oversample, keep the strongest per grid cell
  grid_cols: 8
  grid_rows: 4
  fast_threshold: 10
  scale_factor: 1.2
  n_levels: 8                     # Cheaper detection, measured for speed (bench_real_clips, one thread; ATE KITTI 00 /
                                  # 01 / 03, this preset 0.576 / 0.319 / 3.013 m at 30 fps): n_features 1500 (41 fps)
                                  # 0.447 / 0.659 / 2.223; oversample 1.5 1.117 / 1.149 / 6.277; n_levels 4 0.389 /
                                  # 0.222 / 11.145; both 2.375 / 0.832 / 2.403: the frame-to-frame chain swings either
                                  # way with any change of its features, so none is a speed-up at equal accuracy
  patch_size: 31                  # descriptor patch and image border
  min_detection_height_px: 256    # smaller images are upsampled x2, x3, ... for detection
  pixel_centres: false            # true: keypoints of pyramid levels placed by pixel centres (OpenCV's level pixel x
                                  # scale is 0.1-0.3 px off a centre-aligned resize; baselines.opencv_vo.orb_level_to_image).
                                  # Measured worse on every clip (OrbDetectionConfig.pixel_centres has the figures)
  ratio_test: 0.8                 # Lowe's ratio, k = 2 nearest neighbours (Hamming)
  max_hamming: 80
                                  # Tried and removed: matching each keyframe feature only within a window around
                                  # its position (ORB-SLAM's SearchForInitialization, ratio test in the window):
                                  # 1.2-1.7x faster but ATE KITTI 00 / 01 / 03 0.576 / 0.319 / 3.01 m ->
                                  # 100 px 1.61 / 0.46 / 16.6, 150 px 1.52 / 1.16 / 6.3, 200 px 1.35 / 0.53 / 12.5
