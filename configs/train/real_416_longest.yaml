# real_416_longer's stage 1 (3200 iterations in all) continued for another 1200 on the same data: its held-out
# depth was still improving (LiDAR AbsRel 0.271 @800 -> 0.235 @2000 -> 0.212 @3200; the issue's target is 0.20).
# Resumable (checkpoints every 50 iterations); ~1.8 CPU hours at one thread:
#   nohup .venv/bin/vo-train --config configs/train/real_416_longest.yaml --out runs/real_416_longest \
#       --init runs/real_416_longer/stage1_independent.pt --threads 1 > runs/real_416_longest.log 2>&1 &
#   (later: the same command with --resume instead of --init)
# Measured at 400 of its 1200 (3600 in all; runs/real_416_longest/checkpoint.pt is at 400, resume it): LiDAR
# AbsRel 0.228 (0.212 at 3200: three LiDAR frames scatter), KITTI 03 701-800 slope 0.548, yaw gain 0.129.
base: real_416_long.yaml

stages:
  - name: independent
    iterations: 1200
    loss: {dynamic_mask: false, weights: [1.0, 1.0, 0.1, 0.01, 0.0, 10.0, 0.5, 0.0]}
