# real_416_rotaug5_yaw (200 iterations, yaw turns only) continued for 200 more, to compare with
# real_416_rotaug5 (all three axes) at the same 400 iterations.
#   nohup .venv/bin/vo-train --config configs/train/real_416_rotaug5_yaw_cont.yaml --out runs/real_416_rotaug5_yaw_cont \
#       --init runs/real_416_rotaug5_yaw/stage1_independent.pt --threads 1 > runs/real_416_rotaug5_yaw_cont.log 2>&1 &
# Measured at 400: as real_416_rotaug5 (KITTI 03 701-800 rotation 0.214 deg/frame, learned KITTI 01 rot 0.877,
# ATE 1.851 m; KITTI 03 301-800 20.236 m) with no pitch bias at 200 (0.15 deg/frame with all three axes then).
base: real_416_rotaug5_yaw.yaml
