# real_416_rotaug with the term at 5 times the weight (at 1 its residual fell only 0.040 -> 0.038 in 400 iterations).
# real_416_longer's stage 1 continued with the rotation-equivariance term (jointgeo/config.py,
# LossConfig.rotation_equivariance_weight): PoseNet also sees I_{t+1} turned by a random rotation
# (<= 1 / 3 / 1 deg in pitch / yaw / roll) and must report the turn. Its control is real_416_longest:
# the same data, schedule and start, without the term. Resumable (checkpoints every 50 iterations):
#   nohup .venv/bin/vo-train --config configs/train/real_416_rotaug5.yaml --out runs/real_416_rotaug5 \
#       --init runs/real_416_longer/stage1_independent.pt --threads 1 > runs/real_416_rotaug5.log 2>&1 &
#   (later: the same command with --resume instead of --init)
# Measured at 400 (figures in jointgeo/config.py, LossConfig.rotation_equivariance_weight): PoseNet's rotation
# error on KITTI 03 701-800 0.489 -> 0.208 deg/frame (yaw gain 0.13 -> 0.81), learned on KITTI 01 rot 1.717 ->
# 0.823 deg/frame, ATE 3.197 -> 1.624 m; but the trained clips lose (KITTI 03 301-800 ATE 8.781 -> 22.546 m,
# KITTI 00 yaw slope 0.80 -> 1.52) and LiDAR AbsRel 0.228 -> 0.268. Not shipped.
base: real_416_long.yaml

stages:
  - name: independent
    iterations: 400
    loss:
      dynamic_mask: false
      weights: [1.0, 1.0, 0.1, 0.01, 0.0, 10.0, 0.5, 0.0]
      rotation_equivariance_weight: 5.0
