# real_416.yaml's schedule continued: its stage-1 validation was still falling at iteration 800
# (synthetic held-out AbsRel 0.301 @250 -> 0.273 @500 -> 0.257 @800), so stage 1 goes on for another
# 1200 iterations from real_416's stage-1 weights (2000 in all), then the same joint and epipolar
# stages. Same data, resolution and networks; KITTI 03 701-800 and KITTI 01 are never trained on.
# ~1.7 CPU hours at one thread:
#   nohup .venv/bin/vo-train --config configs/train/real_416_long.yaml --out runs/real_416_long \
#       --init runs/real_416/stage1_independent.pt --threads 1 > runs/real_416_long.log 2>&1 &
# Measured (2026-12-24, AMD EPYC, one thread, 1 h 58 min beside other work): stage 1 -> joint -> epipolar,
# `python -m jointgeo.validation` on frames never trained on (real_416's 800-iteration stage 1 and v1 in brackets):
# KITTI 03 701-800 depth slope 0.528 -> 0.480 -> 0.500 (0.527, v1 0.178), scale-invariant error 0.512 -> 0.515
# -> 0.537 (0.437, v1 0.277), PoseNet rotation 0.509 -> 0.503 -> 0.493 deg/frame (0.513, v1 0.663); KITTI
# LiDAR AbsRel 0.235 -> 0.267 -> 0.276 (0.271, v1 0.241: stage 1 is the first network here below v1), slope
# 0.963 -> 1.005 -> 1.020; synthetic held-out AbsRel / flow EPE 0.223 / 5.90 -> 0.228 / 5.93 -> 0.229 / 5.97 px
# (0.257 / 6.76). benchmarks/bench_real_clips.py, KITTI 01 (never trained on): learned 3.401 -> 3.618 -> 3.468 m,
# 1.817 -> 1.985 -> 1.835 deg/frame (v1 3.212, 1.775); hybrid 0.110 -> 0.202 -> 0.226 m (v1 0.143). Not
# shipped: no target met, learned still behind v1 on the highway, and the joint stages do not improve stage 1.
base: real_416.yaml

log:
  checkpoint_every: 50

stages:
  - name: independent
    iterations: 1200
    loss: {dynamic_mask: false, weights: [1.0, 1.0, 0.1, 0.01, 0.0, 10.0, 0.5, 0.0]}
  - name: joint
    iterations: 100
    loss: {weights: [1.0, 1.0, 0.1, 0.01, 0.1, 10.0, 0.5, 0.0]}
  - name: epipolar
    iterations: 100
    loss: {weights: [1.0, 1.0, 0.1, 0.01, 0.1, 10.0, 0.5, 0.1]}
