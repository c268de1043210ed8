# real_416_long's stage 1 continued on faster motion: PoseNet's rotation is 0.51 deg/frame on KITTI 03's
# held-back frames (0.7 m/frame in training) but 1.8 deg/frame on the KITTI 01 highway (1-2 m and up to 2 deg a
# frame, never trained on): a motion range the training set never showed. The same real frames are added a
# second time at stride 2 (KITTI 03 1.4 m/frame, KITTI 00 ~1.6 m/frame), so each triplet spans twice the
# motion; KITTI 03 701-800 and KITTI 01 are still never trained on (stride 2 x 200 frames ends at frame 699).
#   nohup .venv/bin/vo-train --config configs/train/real_416_fast.yaml --out runs/real_416_fast \
#       --init runs/real_416_long/stage1_independent.pt --threads 1 > runs/real_416_fast.log 2>&1 &
# Measured (2026-12-24, AMD EPYC, one thread, 52 min beside other work), against real_416_long's stage 1 it started
# from, on frames never trained on (`python -m jointgeo.validation`, `benchmarks/bench_real_clips.py`): KITTI 03
# 701-800 depth slope 0.528 -> 0.426, scale-invariant error 0.512 -> 0.459, PoseNet rotation 0.509 -> 0.502 deg/frame;
# LiDAR AbsRel 0.235 -> 0.247; learned KITTI 01 3.401 m / 1.817 deg/frame -> 3.285 / 1.709 (KITTI 00 rotation 0.442 ->
# 0.312); hybrid KITTI 01 0.110 -> 0.078 m but KITTI 00 0.254 -> 0.293 and KITTI 03 0.860 -> 1.094. The highway's
# rotation error is barely the motion range the training showed: not shipped.
base: real_416_long.yaml

data:
  sources:
    - video: ../../../shared/data/kitti03_f301-800_video/kitti03_f301-800.mp4
      calib: ../../../shared/data/kitti03_f301-800_video/K.txt
      max_frames: 400
    - video: ../../../shared/data/kitti03_f301-800_video/kitti03_f301-800.mp4
      calib: ../../../shared/data/kitti03_f301-800_video/K.txt
      stride: 2
      max_frames: 200
    - images: ../../../shared/data/kitti00_f000-150_gray
      calib: ../../../shared/data/kitti00_f000-150_gray/calib_P0P1.txt
    - images: ../../../shared/data/kitti00_f000-150_gray
      calib: ../../../shared/data/kitti00_f000-150_gray/calib_P0P1.txt
      stride: 2
    - synthetic: {seed: 0, num_frames: 200}

stages:
  - name: independent
    iterations: 600
    loss: {dynamic_mask: false, weights: [1.0, 1.0, 0.1, 0.01, 0.0, 10.0, 0.5, 0.0]}
