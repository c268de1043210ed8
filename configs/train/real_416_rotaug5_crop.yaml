# real_416_rotaug5 with the turned view's border cut from all four images alike (loss.rotation_aug_crop): is
# real_416_rotaug5's over-read of the trained clips' turns (KITTI 00 yaw slope 0.80 -> 1.52) read from the
# replicated border, whose width tells the turn's size?
#   nohup .venv/bin/vo-train --config configs/train/real_416_rotaug5_crop.yaml --out runs/real_416_rotaug5_crop \
#       --init runs/real_416_longer/stage1_independent.pt --threads 1 > runs/real_416_rotaug5_crop.log 2>&1 &
base: real_416_rotaug5.yaml

stages:
  - name: independent
    iterations: 400
    loss:
      dynamic_mask: false
      weights: [1.0, 1.0, 0.1, 0.01, 0.0, 10.0, 0.5, 0.0]
      rotation_equivariance_weight: 5.0
      rotation_aug_crop: true
