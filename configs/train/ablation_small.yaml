# The issue-13 ablation on a shared 2-core CPU, one thread each, two runs at a time: stage 1 cold
# (this file), stage 1 after the supervised warm start (ablation_small_warm.yaml), and that plus the
# joint stage with the fixed depth-flow consistency (ablation_small_joint.yaml, --init the warm run's
# stage-1 weights). The CPU hour's data and lite networks at 128x64, batch 2, 100 iterations a stage
# (measured here with four engineers on the two cores: cold 18 min, warm 24 min, joint 4 min, with
# their validations); scored on held-back real frames afterwards with
# `python -m jointgeo.validation` (KITTI 03 frames 701-800, KITTI LiDAR, the KITTI 2015 metric):
#   nice -n 10 env OMP_NUM_THREADS=1 .venv/bin/vo-train --config configs/train/ablation_small.yaml \
#       --out runs/ablation/cold --threads 1 --no-progress
base: cpu_hour.yaml

data:
  width: 128
  height: 64

validation:
  max_triplets: 10
  every: 50

optim:
  batch_size: 2
  depth_frozen_iterations: 20   # a fifth of stage 1, as the CPU hour's 80 of its first 400

log:
  checkpoint_every: 25
  previews: false

stages:
  - name: independent
    iterations: 100
    loss: {dynamic_mask: false, weights: [1.0, 1.0, 0.1, 0.01, 0.0, 10.0, 0.5, 0.0]}
