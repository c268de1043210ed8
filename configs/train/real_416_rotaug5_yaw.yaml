# real_416_rotaug5 with yaw turns only (pitch and roll bounds 0): with all three, PoseNet took a pitch bias of ~0.15 deg/frame.
# real_416_longer's stage 1 continued with the rotation-equivariance term (jointgeo/config.py,
# LossConfig.rotation_equivariance_weight): PoseNet also sees I_{t+1} turned by a random rotation
# (<= 1 / 3 / 1 deg in pitch / yaw / roll) and must report the turn. Its control is real_416_longest:
# the same data, schedule and start, without the term. Resumable (checkpoints every 50 iterations):
#   nohup .venv/bin/vo-train --config configs/train/real_416_rotaug5_yaw.yaml --out runs/real_416_rotaug5_yaw \
#       --init runs/real_416_longer/stage1_independent.pt --threads 1 > runs/real_416_rotaug5_yaw.log 2>&1 &
#   (later: the same command with --resume instead of --init)
base: real_416_long.yaml

stages:
  - name: independent
    iterations: 200
    loss:
      dynamic_mask: false
      weights: [1.0, 1.0, 0.1, 0.01, 0.0, 10.0, 0.5, 0.0]
      rotation_equivariance_weight: 5.0
      rotation_aug_max_deg: [0.0, 3.0, 0.0]
