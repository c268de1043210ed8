# Smoke run (< 2 min on a shared 2-core CPU): the three stages for a few iterations each on a
# short synthetic drive at 128x64 with the lite networks; metrics.jsonl must show the loss falling.
base: base.yaml
threads: 1                 # a shared 2-core CPU: one thread beats two (see jointgeo/config.py)

model:
  preset: lite

data:
  width: 128
  height: 64
  sources:
    - synthetic: {seed: 0, num_frames: 12}
  static_flow_px: 0.5

validation:
  sources:
    - synthetic: {seed: 1000, num_frames: 5}
  max_triplets: 3

loss:
  occlusion_mask_flow: false   # measured: in short runs M_o on the flow term makes flow worse (config.py)

optim:
  lr: 2.0e-4
  batch_size: 2
  depth_frozen_iterations: 4   # a fifth of the run, as the CPU hour's 80 of its first stage
  weight_ramp_iterations: 2

log:
  every: 1
  checkpoint_every: 0      # only at the end of each stage
  tensorboard: false

stages:
  - name: independent
    iterations: 12
    loss: {dynamic_mask: false, weights: [1.0, 1.0, 0.1, 0.01, 0.0, 10.0, 0.5, 0.0]}
  - name: joint
    iterations: 4
    loss: {weights: [1.0, 1.0, 0.1, 0.01, 1.0, 10.0, 0.5, 0.0]}
  - name: epipolar
    iterations: 4
    loss: {weights: [1.0, 1.0, 0.1, 0.01, 1.0, 10.0, 0.5, 0.1]}
