# Base training config of the joint depth / flow / pose networks (vo-train). The paper's method
# parameters; jointgeo.config.TrainConfig's dataclass defaults mirror this file (a test checks).
# Presets inherit it with `base: base.yaml` and override what differs. Stage overrides apply to
# the base `loss` / `optim` sections (not to the previous stage).

seed: 0
threads: 0                 # CPU threads of torch/OpenCV (0: their default); 1 on a shared machine

model:
  preset: default          # configs/model/{default,lite}.yaml; sections depth/pose/flow override it
  # Ablation switch (the paper's contribution 1): pose: {attention: false}

data:
  width: 416
  height: 128
  sources:                 # vo_core.sources.factory.open_source keywords, or {synthetic: {...}}
    - synthetic: {seed: 0, num_frames: 200}
  static_flow_px: 1.0      # drop triplets whose median LK flow t-1 -> t+1 is below this (px)
  cache_frames: true       # keep decoded frames in memory (false for large data sets)
  warm_start_sources:      # frames of a supervised warm-start stage (exact GT: the synthetic world)
    - synthetic: {seed: 0, num_frames: 200}
  augment:
    flip_prob: 0.5         # horizontal flip of the triplet, K adjusted
    reverse_prob: 0.0      # the triplet backwards (t+1, t, t-1); on for data that also moves backwards (config.py)
    jitter_prob: 0.5       # one colour jitter for the three frames, network inputs only
    brightness: 0.2
    contrast: 0.2
    saturation: 0.2
    hue: 0.05

validation:                # held-back frames with GT: depth AbsRel, flow EPE, 3-frame snippet ATE
  sources:
    - synthetic: {seed: 1000, num_frames: 40}
  max_triplets: 20
  every: 0                 # also every N iterations (0: before training and after each stage)

loss:
  # lambda = [ph_d, ph_f, c_d, c_f, c_df, s_d, s_f, g]; stages override it (paper, Training details)
  weights: [1.0, 1.0, 0.1, 0.01, 0.0, 10.0, 0.5, 0.0]
  beta1: 0.15              # L_ph = beta1 |I' - I| + beta2 SSIM-loss
  beta2: 0.85
  smooth_alpha: 150.0      # edge-aware weight exp(-alpha |d2 I|); 10 lets flat depth win (jointgeo/config.py)
  occlusion_delta: 0.48    # M_o threshold (OAUnFlow)
  occlusion_temperature: 0.00392156862745098   # 1/255: errors in grey levels (see jointgeo/masks.py)
  depth_occlusion_from: flow    # M_o of the depth terms from the flow's errors (not PoseNet's; config.py)
  occlusion_mask_flow: true     # M_o on L_ph^f as the paper; short runs learn flow better without (config.py)
  dynamic_alpha1: 0.01     # M_d: |F_rig - F_net|^2 < a1 (|F_rig|^2 + |F_net|^2) + a2
  dynamic_alpha2: 0.5
  flow_consistency_form: unit   # unit | paper (see jointgeo/losses.py)
  num_scales: 4
  # L_c^df: relative (normalised by the flows' magnitudes) | paper (px, as printed), and the side
  # that is a fixed target: flow | none (the paper) | rigid. relative + flow fixes the collapse of
  # the joint stages to zero motion at λ_c^df = 1 (measured, jointgeo/config.py).
  depth_flow_consistency_form: relative
  depth_flow_consistency_detach: flow
  # Ablation switches (the paper's contributions 2-4):
  dynamic_mask: true
  flow_direction_consistency: true
  epipolar: true
  epipolar_max_points: 2000     # RANSAC of F_est on static, non-occluded flow correspondences
  epipolar_min_points: 200      # fewer static ones (a badly wrong pose): all valid, non-occluded
  epipolar_threshold_px: 1.0
  epipolar_confidence: 0.99
  epipolar_max_iters: 500
  # The supervised warm start (stages with `supervised: true`, jointgeo/supervised.py; warm_start.yaml):
  gt_depth_weight: 1.0          # Eigen's scale-invariant log error (or L1 on inverse depth)
  gt_flow_weight: 0.1           # PWC-Net's multi-scale EPE (px), non-occluded pixels
  gt_pose_weight: 1.0           # L1 of translation (m) + gt_rotation_weight x L1 of rotation vector (rad)
  gt_depth_form: silog          # silog | inv_l1
  gt_silog_lambda: 0.5          # Eigen et al.'s λ
  gt_scale: network             # targets in the networks' own scale (network) or metres (metric); config.py
  gt_max_depth: 80.0
  gt_flow_level_weights: [0.32, 0.08, 0.02, 0.01, 0.005]   # PWC-Net's α, finest first
  gt_rotation_weight: 10.0      # DeepVO weights rotation up (κ = 100 on squared errors)
  # Not in the paper: PoseNet on a view of I_{t+1} turned by a random rotation must report the turn
  # (jointgeo/config.py has what it measured; configs/train/real_416_rotaug*.yaml). 0: off.
  rotation_equivariance_weight: 0.0
  rotation_aug_max_deg: [1.0, 3.0, 1.0]   # bounds about x (pitch), y (yaw), z (roll)
  rotation_aug_crop: false      # cut the turned view's border from every image alike (config.py)

optim:
  lr: 1.0e-4               # Adam, lr 1e-4 -> 1e-5 after 200K iterations (paper)
  betas: [0.9, 0.999]
  lr_milestones: [200000]
  lr_gamma: 0.1
  batch_size: 4
  weight_decay: 0.0
  grad_clip: 0.0           # 0: off
  depth_frozen_iterations: 200   # DepthNet fixed at its constant initial depth while PoseNet
                                 # learns the motion first (from scratch; see jointgeo/config.py)
  weight_ramp_iterations: 2000   # each stage's new λ ramped in from the previous stage's (config.py)

log:
  every: 10                # metrics.jsonl line every N iterations (averaged over them)
  checkpoint_every: 500
  keep_stage_checkpoints: true   # also stage{n}_{name}.pt with each stage's final weights (float16)
  tensorboard: true        # only if torch.utils.tensorboard imports
  previews: true           # previews/*.png: depth and flow of held-back frames at each validation

stages:                    # stage lengths are not given in the paper
  - name: independent      # depth-pose and flow trained independently; no dynamic mask yet
    iterations: 100000
    loss: {dynamic_mask: false, weights: [1.0, 1.0, 0.1, 0.01, 0.0, 10.0, 0.5, 0.0]}
  - name: joint            # + depth-flow consistency; the dynamic mask separates moving objects
    iterations: 100000
    loss: {weights: [1.0, 1.0, 0.1, 0.01, 1.0, 10.0, 0.5, 0.0]}
  - name: epipolar         # + the epipolar constraint from 8-point RANSAC on the flow
    iterations: 100000
    loss: {weights: [1.0, 1.0, 0.1, 0.01, 1.0, 10.0, 0.5, 0.1]}
