# v2 (real_416_rotaug5_crop, shipped as vo_app/weights/v2_416x128.pt) continued with the rotation-equivariance
# term at weight 1 instead of 5: weight 5 run on past 400 iterations lost the KITTI 03 video and depth
# (real_416_rotaug5_crop_long at 800: 27.5 m, LiDAR AbsRel 0.272); weight 1 alone taught no turning (residual
# 0.040 -> 0.038, real_416_rotaug.yaml). Does weight 1 keep what weight 5 taught while the photometric terms
# bring depth and the video back? Resumable (checkpoints every 50):
#   nohup .venv/bin/vo-train --config configs/train/real_416_v2_hold1.yaml --out runs/real_416_v2_hold1 \
#       --init runs/real_416_rotaug5_crop/stage1_independent.pt --threads 1 > runs/real_416_v2_hold1.log 2>&1 &
# Measured at 400 (27 min at two threads), against v2: no. It forgets the turning and the rest goes too: learned
# KITTI 01 / 03 701-800 / 00 / 03 301-800 / synth25 / dash25 2.200 / 1.318 / 3.804 / 14.747 / 0.990 / 2.279 m (v2
# 1.879 / 1.313 / 3.439 / 10.486 / 0.413 / 1.492), KITTI 01 rotation 1.152 deg/frame (0.878); KITTI 03 701-800
# PoseNet 0.324 deg/frame, yaw gain 0.47 (0.244, 0.73), depth slope 0.568 (0.532); LiDAR AbsRel 0.294 (0.232).
base: real_416_rotaug5_crop.yaml

stages:
  - name: independent
    iterations: 400
    loss:
      dynamic_mask: false
      weights: [1.0, 1.0, 0.1, 0.01, 0.0, 10.0, 0.5, 0.0]
      rotation_equivariance_weight: 1.0
      rotation_aug_crop: true
