# real_416_rotaug5 with the turned view's border cut from all four images alike (loss.rotation_aug_crop): is
# real_416_rotaug5's over-read of the trained clips' turns (KITTI 00 yaw slope 0.80 -> 1.52) read from the
# replicated border, whose width tells the turn's size?
#   nohup .venv/bin/vo-train --config configs/train/real_416_rotaug5_crop.yaml --out runs/real_416_rotaug5_crop \
#       --init runs/real_416_longer/stage1_independent.pt --threads 1 > runs/real_416_rotaug5_crop.log 2>&1 &
# Measured at 400 (against real_416_rotaug5 / the control without the term): the term's residual 0.028 (0.029);
# KITTI 03 701-800 PoseNet rotation 0.244 deg/frame, yaw gain 0.73 (0.208, 0.81 / 0.489, 0.13); learned rot
# KITTI 01 0.878 deg/frame (0.823 / 1.717), ATE KITTI 01 / 03 701-800 / 00 / 03 301-800 1.879 / 1.313 / 3.439 /
# 10.486 m (1.624 / 1.205 / 2.962 / 22.546; control 3.197 / 1.312 / 3.382 / 8.781; v1 3.212 / 1.328 / 5.801 /
# 15.280); LiDAR AbsRel 0.232 (0.268 / 0.228); KITTI 00 yaw slope 1.29 (1.52 / 0.80). The border was most of
# the cost: the best learned weights yet on every real clip against v1, the v2 candidate. hybrid KITTI 03 701-800
# / 01 / 00 0.133 / 0.109 / 0.305 m (control 0.139 / 0.127 / 0.285).
base: real_416_rotaug5.yaml

stages:
  - name: independent
    iterations: 400
    loss:
      dynamic_mask: false
      weights: [1.0, 1.0, 0.1, 0.01, 0.0, 10.0, 0.5, 0.0]
      rotation_equivariance_weight: 5.0
      rotation_aug_crop: true
