# Fine-tuning the shipped weights on your own clip (what `vo-train --video clip.mp4 --fov 80
# --init default --out DIR` uses when no --config is given; the clip replaces data.sources and its
# last --holdout frames join the validation sources). The CPU hour's settings (lite networks at
# 208x64, the resolution of vo_app/weights/default.pt), except:
#  - DepthNet is not held at a constant depth: it starts trained (the hold is for training from scratch);
#  - stage 1 only, 600 iterations (~20 min at the CPU hour's measured 0.5 it/s on a shared 2-core
#    CPU): the shipped weights are a stage-1 checkpoint, and on the CPU hour the joint stages did
#    not improve on it (vo_app/weights/MODEL_CARD.md).
base: cpu_hour.yaml

optim:
  depth_frozen_iterations: 0

log:
  checkpoint_every: 50

stages:
  - name: independent
    iterations: 600
    loss: {dynamic_mask: false, weights: [1.0, 1.0, 0.1, 0.01, 0.0, 10.0, 0.5, 0.0]}
