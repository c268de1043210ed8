# The real-road recipe at the issue's resolution: 416x128 (4x the pixels of the shipped 208x64),
# the lite networks started from the shipped weights (all three nets are fully convolutional, so the
# 208x64 weights are a valid start at 416x128: the encoders see the same scales of texture twice as
# large), the real frames of configs/train/real_finetune.yaml (KITTI 03 video 301-700 + KITTI 00
# 0-150; KITTI 03 701-800 and KITTI 01 are never trained on) plus one synthetic drive, then the
# joint stages with the relative, flow-detached depth-flow consistency of base.yaml (the fix of
# the collapse to zero motion). About 4x the 208x64 iteration time (~10 s/it on one CPU thread):
# the whole schedule is ~3 CPU hours; resumable at every checkpoint.
#   nohup .venv/bin/vo-train --config configs/train/real_416.yaml --out runs/real_416 \
#       --init vo_app/weights/default.pt > runs/real_416.log 2>&1 &
#   .venv/bin/vo-train --out runs/real_416 --resume     # after an interruption
# Measured (2026-12-24, AMD EPYC, one thread, 4.2 s/it, the whole schedule in 72 min), v1 -> stage 1 ->
# joint -> epipolar, `python -m jointgeo.validation` on frames never trained on: KITTI 03 701-800 depth
# slope 0.178 -> 0.527 -> 0.585 -> 0.491, scale-invariant error 0.277 -> 0.437 -> 0.480 -> 0.476, PoseNet
# rotation 0.663 -> 0.513 -> 0.513 -> 0.529 deg/frame; KITTI LiDAR AbsRel 0.241 -> 0.271 -> 0.250 -> 0.221;
# learned on KITTI 01 3.21 -> 3.65 (stage 1) / 3.56 m (epipolar), hybrid 0.143 -> 0.122 / 0.262 m. Not
# shipped: no target met, and it trains on the KITTI 03 frames the README's video row scores.
base: real_finetune.yaml

data:
  width: 416
  height: 128

log:
  checkpoint_every: 20

stages:
  - name: independent
    iterations: 800
    loss: {dynamic_mask: false, weights: [1.0, 1.0, 0.1, 0.01, 0.0, 10.0, 0.5, 0.0]}
  - name: joint
    iterations: 100
    loss: {weights: [1.0, 1.0, 0.1, 0.01, 0.1, 10.0, 0.5, 0.0]}
  - name: epipolar
    iterations: 100
    loss: {weights: [1.0, 1.0, 0.1, 0.01, 0.1, 10.0, 0.5, 0.1]}
