# real_416_rotaug5 (400 iterations of the rotation-equivariance term at 5) continued for 400 more: at 400
# the term's residual was still falling (0.040 -> 0.029) and PoseNet's yaw gain still moving (KITTI 00
# 1.52, KITTI 03 held-back 0.81, KITTI 01 0.37).
#   nohup .venv/bin/vo-train --config configs/train/real_416_rotaug5_cont.yaml --out runs/real_416_rotaug5_cont \
#       --init runs/real_416_rotaug5/stage1_independent.pt --threads 1 > runs/real_416_rotaug5_cont.log 2>&1 &
# Measured at 800: KITTI 01 yaw slope 0.37 -> 0.57, learned rot 0.823 -> 0.764 deg/frame; KITTI 03 701-800
# 0.229 deg/frame; KITTI 00's yaw over-read grows (slope 1.72) and a roll bias appears (0.13 deg/frame).
base: real_416_rotaug5.yaml
