# vo-run --frontend hybrid: FlowNet-seeded tracks refined at the input resolution, klt's keyframe geometry,
# DepthNet as the scale anchor, PnP then PoseNet as fallbacks (vo_app/frontends/hybrid.py explains each).
# vo_app.frontends.hybrid.HybridConfig mirrors these values (a test checks). Pixels are the input frames'.
# The ATE figures below are single draws: hybrid's ATE moves by up to ~20 % (KITTI 01 0.07-0.18 m) when only the
# rounding of its networks changes (README, ## Speed), so a setting is better only by more than that band.
frontend: hybrid
options:
  # --- networks ---
  precision: fp32                 # fp32, or bf16 autocast (speed option; see benchmarks/bench_learned.py)
  engine: auto                    # auto: ONNX Runtime for DepthNet/PoseNet on a CPU (faster), DepthNet and FlowNet's decoder in int8 where the weights ship their ranges, else torch; or torch / onnx / onnx-int8
  torch_threads: 0                # 0: keep the process setting (vo-run/vo-eval --threads, default half the cores)
  overlap_depth: true             # DepthNet of the new frame in a second thread beside FlowNet and the geometry (same poses)
  overlap_depth_on: keyframes     # keyframes: DepthNet of each new keyframe, read when needed; frames: of every new frame (same poses)
  depth_on_demand: true           # DepthNet of a keyframe only when its depth is read (first pair, PnP/PoseNet fallbacks)
  overlap_flow: true              # FlowNet of the next consecutive pair in the read-ahead thread, a frame ahead (same poses)
  # --- correspondences: FlowNet's flow as the initial guess, Lucas-Kanade refinement ---
  flow_level: 2                   # finest FlowNet level decoded: 2 the whole network; 3 / 4 coarser, cheaper LK seeds
                                  # (bench_frontends KITTI 00, one quiet run: 22.1 / 30.9 / 34.1 fps for 2 / 3 / 4; ATE
                                  # KITTI 01 0.143 / 0.673 / 0.583 m: the highway's large flows need the fine levels)
  refine: true                    # false: the network flow alone (upsampled), checked by flow_fb_threshold_px
  lk_window_px: 15               # 11 measured worse (KITTI 00/01 0.324/0.122 m); 21 measured worse on KITTI 00 / 01 / 03 (0.324 / 0.132 / 1.191 m vs 0.320 / 0.106 / 0.789 m)
  lk_levels: 2                    # pyramid levels of the refinement around the network's guess
                                  # (3: KITTI 00 / 01 / 03 ATE 0.254 / 0.138 / 0.741 m against 0.314 / 0.143 / 0.730 m,
                                  # 21.4 against 22.1 fps: better on the short clips, not on the 358 m video)
  lk_iterations: 30               # 10 / 15 (LK's cost falls ~18 % at 10): ATE KITTI 00 / 01 / 03 701-800 / 03 video / synth25 /
                                  # dash25 0.275 / 0.157 / 0.132 / 0.891 / 0.350 / 0.115 and 0.250 / 0.231 / 0.134 / 0.869 /
                                  # 0.325 / 0.126 against 0.267 / 0.250 / 0.143 / 0.611 / 0.258 / 0.105 m: the video loses
  fb_threshold_px: 1.0            # refined forward-backward consistency
  flow_fb_threshold_px: 3.0       # unrefined network flow's forward-backward consistency
  backward_seed: reference        # backward LK seeded at the track's start; network (FlowNet's backward flow: FlowNet decodes both
                                  # directions) or forward (the forward flow at its end, negated). bench_real_clips, int8, one
                                  # thread, ATE KITTI 00 / 01 / 03 701-800 / 03 video (t_err) / synth25 / dash25 [m]:
                                  #   network                    0.277 / 0.184 / 0.146 / 0.702 (1.29 %) / 0.261 / 0.126
                                  #   network, lk_back_levels 0  0.246 / 0.204 / 0.125 / 0.661 (1.26 %) / 0.265 / 0.098
                                  #   reference                  0.298 / 0.197 / 0.136 / 1.090 (1.62 %) / 0.283 / 0.111
                                  #   reference, lk_back_levels 0 0.267 / 0.250 / 0.143 / 0.611 (1.25 %) / 0.258 / 0.105 (these)
                                  #   forward                    0.312 / 0.074 / 0.122 / 0.886 (1.44 %) / 0.275 / 0.123
                                  #   forward, lk_back_levels 0  0.307 / 0.082 / 0.134 / 0.796 (1.41 %) / 0.287 / 0.159
                                  # (float rounding alone moves these by as much: the int8 note in the README). CPU per frame,
                                  # KITTI 00 1241x376, two passes each: network 78-88 ms, network + lk_back_levels 0 70-87, these 62-63
  lk_back_levels: 0               # the backward pass on the finest level first; tracks it does not bring back within
                                  # fb_threshold_px are checked again on lk_levels (-1: one pass on lk_levels). Seeded at the
                                  # start, a consistent track needs no pyramid; LK costs about the same on every level
  # --- Shi-Tomasi corners that are tracked ---
  max_corners: 1500
  redetect_below: 1000            # re-detect in the empty grid cells below this many tracks (and at keyframes)
  overlap_corners: true           # re-detect in a second thread beside the frame's geometry (same poses)
  grid_cols: 8
  grid_rows: 4
  corner_quality: 0.01
  min_corner_distance_px: 10.0
  # --- essential matrix against the last keyframe ---
  ransac_method: usac_default     # same ATE as usac_accurate on KITTI 00/01/03 (0.320/0.106/0.789 m), faster
  ransac_threshold_px: 1.0
  ransac_confidence: 0.999
  ransac_max_iters: 1000
  cheirality: linear              # E's decomposition: linear (vectorised, same ATE) or opencv (cv2.recoverPose)
  min_inliers: 40
  min_parallax_px: 1.0            # median derotated parallax below this: E's translation not trusted -> PnP
  # --- tracking loss (the pose is held, flagged tracking_lost) ---
  min_features: 100               # tracks alive; fewer: black, blurred, noise or textureless frame
  min_matches: 60                 # tracks shared with the keyframe
  static_flow_px: 0.5             # median flow to the previous good frame below this: static frame -> PnP
  max_lost_frames: 5
  # --- keyframes ---
  keyframe_parallax_px: 3.0       # median derotated parallax to the keyframe that makes a new keyframe
  keyframe_track_ratio: 0.7       # ... or when fewer than this fraction of the keyframe's tracks remain
  keyframe_flow_px: 8.0           # (klt's rules, unused by hybrid: raw flow, absolute track count)
  keyframe_min_matches: 400
  keyframe_min_match_fraction: 0.5
  # --- triangulation, the scale chain and DepthNet's anchor ---
  max_reprojection_px: 2.0
  min_triangulation_angle_deg: 0.2
  min_scale_points: 15
  max_structure_error_px: 3.0
  structure_error_flow_fraction: 0.2
  depth_anchor: 0.0               # fraction of each step's log scale pulled towards DepthNet's (0: pure chain)
  depth_top_crop: 0.4             # image rows above this fraction carry no depth scale (sky, far field)
  depth_margin: 1.5               # depths within this factor of DepthNet's clamps carry no scale
  min_depth_points: 30
  ground_anchor: 0.1              # fraction pulled towards the road plane's scale (the road is at a fixed height)
  ground_reference: chain         # chain: the road height of the first steps; depth: DepthNet's road height
  ground_calibration: 10          # road measurements that set the chain reference
  camera_height_m: 0.0            # camera height above the road when known (m): a metric trajectory (0: unknown)
  anchor_gate: 0.2                # an anchor further than this from the chain (|log ratio|) is an outlier, ignored
  road_top: 0.6                   # the road region: rows below this fraction of the height ...
  road_half_width: 0.3            # ... within this fraction of the width of the principal point
  ground_min_points: 20
  # --- PnP fallback on the keyframe's 3-D points (triangulated, else DepthNet) ---
  structure_pnp: true             # the PnP fallback below (off: straight to PoseNet)
  pnp_threshold_px: 2.0
  pnp_min_inliers: 40
  pnp_iterations: 200
  # --- measurements for the back end ---
  skip_measurements: true
  sigma_px_floor: 0.5
  sigma_rot_floor_rad: 0.002
  sigma_trans_floor_rel: 0.05
  posenet_sigma_rot_rad: 0.005
  posenet_sigma_trans_rel: 0.1
