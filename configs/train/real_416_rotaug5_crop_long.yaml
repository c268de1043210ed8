# real_416_rotaug5_crop (the v2 candidate, 400 iterations) continued for 1200 more, the same recipe: its
# term's residual was still falling (0.032 @200 -> 0.028 @400) and KITTI 01's yaw slope rising (0.17 -> 0.39).
# Resumable (checkpoints every 50 iterations); ~1.3 CPU hours at one thread:
#   nohup .venv/bin/vo-train --config configs/train/real_416_rotaug5_crop_long.yaml --out runs/real_416_rotaug5_crop_long \
#       --init runs/real_416_rotaug5_crop/stage1_independent.pt --threads 1 > runs/real_416_rotaug5_crop_long.log 2>&1 &
#   (later: the same command with --resume instead of --init)
# Measured at its 800-iteration checkpoint (stopped at 970, resumable), against the 400-iteration weights it
# continues (shipped as v2): learned KITTI 01 / 03 701-800 / 00 / 03 301-800 / synth25 / dash25 1.895 / 1.202 /
# 3.238 / 27.532 / 0.788 / 1.543 m (v2 1.879 / 1.313 / 3.439 / 10.486 / 0.413 / 1.492); KITTI 03 701-800 PoseNet
# 0.273 deg/frame (0.244), depth slope 0.479 (0.532); LiDAR AbsRel 0.272 (0.232). Longer with weight 5 loses the
# video and depth: not shipped.
base: real_416_rotaug5_crop.yaml

stages:
  - name: independent
    iterations: 1200
    loss:
      dynamic_mask: false
      weights: [1.0, 1.0, 0.1, 0.01, 0.0, 10.0, 0.5, 0.0]
      rotation_equivariance_weight: 5.0
      rotation_aug_crop: true
