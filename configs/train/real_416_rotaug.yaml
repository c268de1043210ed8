# real_416_longer's stage 1 continued with the rotation-equivariance term (jointgeo/config.py,
# LossConfig.rotation_equivariance_weight): PoseNet also sees I_{t+1} turned by a random rotation
# (<= 1 / 3 / 1 deg in pitch / yaw / roll) and must report the turn. Its control is real_416_longest:
# the same data, schedule and start, without the term. Resumable (checkpoints every 50 iterations):
#   nohup .venv/bin/vo-train --config configs/train/real_416_rotaug.yaml --out runs/real_416_rotaug \
#       --init runs/real_416_longer/stage1_independent.pt --threads 1 > runs/real_416_rotaug.log 2>&1 &
#   (later: the same command with --resume instead of --init)
# Measured at 400 iterations against the control at 400 (benchmarks/bench_posenet_rotation.py,
# python -m jointgeo.validation, bench_real_clips.py learned): the term's residual 0.040 -> 0.038 (barely
# learnt); PoseNet yaw slope KITTI 00 / 03 held-back / 01 0.65 / 0.21 / 0.04 (control 0.80 / 0.17 / 0.01),
# validation yaw gain 0.202 (0.129), rotation 0.442 (0.489) deg/frame, LiDAR AbsRel 0.247 (0.228);
# learned ATE KITTI 00 / 01 / 03 4.529 / 3.188 / 11.510 m (control 3.382 / 3.197 / 8.781): too weak.
base: real_416_long.yaml

stages:
  - name: independent
    iterations: 400
    loss:
      dynamic_mask: false
      weights: [1.0, 1.0, 0.1, 0.01, 0.0, 10.0, 0.5, 0.0]
      rotation_equivariance_weight: 1.0
