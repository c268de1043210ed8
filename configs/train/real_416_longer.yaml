# real_416_long's stage 1 (2000 iterations) continued for another 1200 on the same data: its held-out scores were
# still improving at 2000 (LiDAR AbsRel 0.271 @800 -> 0.235 @2000, the first network below v1's 0.241). Resumable
# (checkpoints every 50 iterations); ~1.8 CPU hours at one thread:
#   nohup .venv/bin/vo-train --config configs/train/real_416_longer.yaml --out runs/real_416_longer \
#       --init runs/real_416_long/stage1_independent.pt --threads 1 > runs/real_416_longer.log 2>&1 &
#   (later: the same command with --resume instead of --init)
# Measured (2026-12-24; ran over two sessions, 0.17-0.19 it/s beside other work), `python -m jointgeo.validation`
# on frames never trained on, this run's stage 1 against real_416_long's (v1 in brackets): KITTI 03 701-800 depth
# slope 0.563 against 0.528 (0.178), scale-invariant error 0.503 / 0.512 (0.277), PoseNet rotation 0.500 / 0.509
# deg/frame (0.663), PoseNet yaw gain 0.102 / 0.087 (-0.056: it reads curves at a tenth of their size); LiDAR
# AbsRel 0.212 / 0.235 (0.241), d1 0.661 / 0.614, slope 0.924 / 0.963; synthetic held-out AbsRel / flow EPE 0.217 /
# 5.69 against 0.223 / 5.90. benchmarks/bench_real_clips.py (one thread), ATE KITTI 00 / 01 / 03 / synth25 / dash25
# [m]: learned 4.605 / 3.250 / 8.790 / 0.733 / 0.948 against 6.392 / 3.401 / 8.269 / 0.428 / 0.879 (v1 at 208x64
# 5.801 / 3.212 / 15.280 / 1.515 / 1.618), learned's KITTI 01 rotation 1.778 against 1.817 deg/frame (v1 1.775);
# hybrid 0.273 / 0.127 / 0.879 / 0.231 / 0.210 against 0.254 / 0.110 / 0.860 / 0.270 / 0.155 (v1 0.314 / 0.143 /
# 0.730 / 0.277 / 0.115). Not shipped: depth improves, the odometry does not, no target is met.
base: real_416_long.yaml

stages:
  - name: independent
    iterations: 1200
    loss: {dynamic_mask: false, weights: [1.0, 1.0, 0.1, 0.01, 0.0, 10.0, 0.5, 0.0]}
