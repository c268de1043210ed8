# ablation_small.yaml after the supervised warm start (warm_start.yaml's stage, shortened):
#   nice -n 10 env OMP_NUM_THREADS=1 .venv/bin/vo-train --config configs/train/ablation_small_warm.yaml \
#       --out runs/ablation/warm --threads 1 --no-progress
base: ablation_small.yaml

optim:
  depth_frozen_iterations: 0   # DepthNet starts trained: no hold at the constant initial depth

stages:
  - name: warm_start
    supervised: true
    iterations: 100
    optim: {lr: 5.0e-4}
  - name: independent
    iterations: 100
    loss: {dynamic_mask: false, weights: [1.0, 1.0, 0.1, 0.01, 0.0, 10.0, 0.5, 0.0]}
