# The paper's joint stages on v2 (real_416_rotaug5_crop's stage 1, shipped as vo_app/weights/v2_416x128.pt):
# the issue asks that both joint stages improve on stage 1, and on v2 they were never run. The stages of
# real_416.yaml (λ_c^df = 0.1, then the epipolar term at 0.1), each keeping v2's rotation-equivariance term
# (weight 5, border cut) so that only the joint terms are new. Resumable (checkpoints every 50):
#   nohup .venv/bin/vo-train --config configs/train/real_416_v2_joint.yaml --out runs/real_416_v2_joint \
#       --init v2 --first-stage joint --threads 1 > runs/real_416_v2_joint.log 2>&1 &
# Measured (2026-12-24, one thread, 300 iterations in 34 min beside other work), v2 -> joint -> epipolar:
# - the trainer's synthetic held-out frames: depth AbsRel 0.250 -> 0.237 -> 0.269, flow EPE 5.51 -> 5.61 -> 5.49 px,
#   3-frame ATE 0.036 -> 0.016 -> 0.028 m;
# - python -m jointgeo.validation (frames never trained on): KITTI 03 701-800 depth slope 0.532 -> 0.424 -> 0.471,
#   scale-invariant error 0.417 -> 0.423 -> 0.485, PoseNet 0.244 -> 0.227 -> 0.233 deg/frame (yaw gain 0.73 -> 0.76
#   -> 0.88); LiDAR AbsRel 0.232 -> 0.223 -> 0.269 (delta<1.25 0.642 -> 0.623 -> 0.609);
# - bench_real_clips, learned, KITTI 01 / 03 701-800 / 00 / 03 301-800 / synth25 / dash25: 1.879 / 1.313 / 3.439 /
#   10.486 / 0.413 / 1.492 m -> 1.801 / 1.327 / 4.907 / 20.092 / 0.593 / 1.943 -> 1.699 / 1.247 / 5.374 / 29.631 /
#   0.866 / 1.392; KITTI 01 rotation 0.878 -> 0.866 -> 0.756 deg/frame.
# The joint stage helps the synthetic frames (its masks keep 15-28 % of the pixels for the depth terms, those where
# v2's rigid flow and FlowNet's agree) and the epipolar one the held-out real clips a little, but both lose the
# trained clips, the 358 m video most (2-3x). Not shipped: both joint stages do not improve on stage 1.
base: real_416_rotaug5_crop.yaml

stages:
  - name: independent
    iterations: 400
    loss:
      dynamic_mask: false
      weights: [1.0, 1.0, 0.1, 0.01, 0.0, 10.0, 0.5, 0.0]
      rotation_equivariance_weight: 5.0
      rotation_aug_crop: true
  - name: joint
    iterations: 200
    loss:
      weights: [1.0, 1.0, 0.1, 0.01, 0.1, 10.0, 0.5, 0.0]
      rotation_equivariance_weight: 5.0
      rotation_aug_crop: true
  - name: epipolar
    iterations: 100
    loss:
      weights: [1.0, 1.0, 0.1, 0.01, 0.1, 10.0, 0.5, 0.1]
      rotation_equivariance_weight: 5.0
      rotation_aug_crop: true
