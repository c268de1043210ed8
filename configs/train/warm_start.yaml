# The CPU hour with a supervised warm start (issue 13): a stage before the paper's three trains the
# three networks against the synthetic world's exact depth, flow and pose (jointgeo/supervised.py:
# Eigen's scale-invariant log error, PWC-Net's multi-scale EPE on non-occluded pixels, L1 of
# translation + rotation vector), as PWC-Net is trained on synthetic data before self-supervised
# fine-tuning. The targets are taken in the networks' own scale (loss.gt_scale, config.py says why).
# DepthNet is not held at its constant initial depth afterwards: it starts trained.
#   nohup .venv/bin/vo-train --config configs/train/warm_start.yaml --out runs/warm_start > runs/warm_start.log 2>&1 &
# or warm-start alone and --init the self-supervised stages from its stage1_warm_start.pt.
base: cpu_hour.yaml

optim:
  depth_frozen_iterations: 0

stages:
  - name: warm_start
    supervised: true
    iterations: 300
    optim: {lr: 5.0e-4}     # measured on the smoke drive: 1e-3 makes the flow's second step jump to 35 px EPE
  - name: independent
    iterations: 1200
    loss: {dynamic_mask: false, weights: [1.0, 1.0, 0.1, 0.01, 0.0, 10.0, 0.5, 0.0]}
  - name: joint
    iterations: 200
    loss: {weights: [1.0, 1.0, 0.1, 0.01, 0.1, 10.0, 0.5, 0.0]}
  - name: epipolar
    iterations: 200
    loss: {weights: [1.0, 1.0, 0.1, 0.01, 0.1, 10.0, 0.5, 0.1]}
