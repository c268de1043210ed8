# About an hour on a shared 2-core CPU: two synthetic drives plus the real KITTI 00 frames 0-150
# (never KITTI 01: it is held out), at 208x64 (416x128 gives ~4x fewer iterations in the hour;
# measured here: ~0.5 it/s at 208x64, batch 4, one thread), lite networks, all three stages
# (stage 1 longest: it is where depth, pose and flow learn; the joint stages refine), DepthNet held
# at its constant initial depth for the first 80 iterations (jointgeo/config.py says why); validated
# on a held-back synthetic drive (another seed) before training, every 250 iterations and after each
# stage; stage{n}_{name}.pt keeps each stage's weights beside the final checkpoint.
#   nohup .venv/bin/vo-train --config configs/train/cpu_hour.yaml --out runs/cpu_hour > runs/cpu_hour.log 2>&1 &
base: base.yaml
threads: 1                 # a shared 2-core CPU: one thread beats two (see jointgeo/config.py)

model:
  preset: lite

data:
  width: 208
  height: 64
  sources:
    - synthetic: {seed: 0, num_frames: 200}
    - synthetic: {seed: 1, num_frames: 200}
    - images: ../../../shared/data/kitti00_f000-150_gray
      calib: ../../../shared/data/kitti00_f000-150_gray/calib_P0P1.txt
  static_flow_px: 0.5

validation:
  sources:
    - synthetic: {seed: 1000, num_frames: 40}
  max_triplets: 20
  every: 250

loss:
  occlusion_mask_flow: false   # measured: in short runs M_o on the flow term makes flow worse (config.py)

optim:
  lr: 2.0e-4               # twice the paper's: a short run
  batch_size: 4
  depth_frozen_iterations: 80  # measured: PoseNet's forward motion is learnt by ~50 (jointgeo/config.py)
  weight_ramp_iterations: 100  # half of stage 2: at once, λ_c^df = 1 collapsed flow and depth in 30 its

log:
  every: 10
  checkpoint_every: 50

stages:
  - name: independent
    iterations: 1200
    loss: {dynamic_mask: false, weights: [1.0, 1.0, 0.1, 0.01, 0.0, 10.0, 0.5, 0.0]}
  # λ_c^df = 0.1, not the paper's 1: measured here, 1 (even ramped in over 100 iterations) dragged
  # flow and depth to zero parallax by the end of stage 2 (validation EPE 3.27 -> 6.17 px, AbsRel
  # 0.29 -> 0.63; pose kept): zero motion satisfies the depth-flow consistency exactly, and after an
  # hour's stage 1 the two frameworks still disagree on 70 % of the pixels.
  - name: joint
    iterations: 200
    loss: {weights: [1.0, 1.0, 0.1, 0.01, 0.1, 10.0, 0.5, 0.0]}
  - name: epipolar
    iterations: 200
    loss: {weights: [1.0, 1.0, 0.1, 0.01, 0.1, 10.0, 0.5, 0.1]}
