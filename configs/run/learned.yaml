# vo-run --frontend learned: PoseNet odometry with the scale carried by DepthNet.
# vo_app.frontends.learned.LearnedConfig mirrors these values (a test checks).
# Pixels are those of the network input (the checkpoint's resolution); depths are network units.
frontend: learned
options:
  mode: triplet               # triplet: PoseNet on (t-1, t, t+1) as trained; pairwise: on (t, t+1)
  skip_measurements: true     # offer (t-1, t+1) to the back end instead of (t, t-1) (never both)
  depth_every: 1              # DepthNet on every n-th frame only (speed); frames between keep the factor.
                              # 2 / 3: ATE KITTI 00/01/03 5.25/3.51/17.6 and 4.84/3.92/20.3 m vs 5.80/3.21/15.3 m: stays 1
  overlap_depth: true         # DepthNet of the new frame in a second thread beside PoseNet: same poses,
                              # KITTI 00 9.4 -> 11.8 fps (2.46x -> 3.09x the floor, one loaded run)
  precision: fp32             # fp32, or bf16 autocast (speed option; see benchmarks/bench_learned.py)
  engine: auto                # auto: ONNX Runtime for DepthNet/PoseNet on a CPU (faster), DepthNet and FlowNet's decoder in int8 where the weights ship their ranges, else torch; or torch / onnx / onnx-int8
  torch_threads: 0            # 0: keep the process setting (vo-run/vo-eval --threads, default half the cores)
  # Depth-scale chain (vo_app/frontends/depth_scale.py). Untuned until shipped weights exist.
  scale_anchor: 0.1           # pull of each frame's log depth factor back to the network's scale
  scale_grid_step_px: 4       # spacing of the points that carry the scale to the next frame
  scale_depth_margin: 1.5     # depths within x1.5 of DepthNet's range ends (saturated, sky) carry no scale
  scale_min_points: 50
  # PoseNet reports no uncertainty: fixed standard deviations for the back end.
  min_image_contrast: 3.0           # thumbnail std below this (gray levels): blank frame, lost
  min_frame_correlation: 0.3        # thumbnail correlation with the last good frame below this: noise or a cut, lost
  posenet_sigma_rot_rad: 0.005      # ~0.3 degrees per step
  posenet_sigma_trans_rel: 0.1      # of the translation's length
