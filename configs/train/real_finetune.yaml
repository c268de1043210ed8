# Fine-tuning the shipped weights on real driving: the KITTI 03 video's first 400 frames (KITTI 301-700;
# its last 100 frames are held back for validation of odometry and depth) plus KITTI 00 frames 0-150,
# with one synthetic drive kept so flow and depth keep their exact-GT anchor. KITTI 01 is never used.
# Same resolution and networks as vo_app/weights/default.pt (lite, 208x64), stage 1 only (the v1
# schedule's joint stages did not improve on stage 1). ~0.5 it/s on a shared 2-core CPU:
#   nohup .venv/bin/vo-train --config configs/train/real_finetune.yaml --out runs/real_ft \
#       --init vo_app/weights/default.pt > runs/real_ft.log 2>&1 &
base: cpu_hour.yaml

data:
  sources:
    - video: ../../../shared/data/kitti03_f301-800_video/kitti03_f301-800.mp4
      calib: ../../../shared/data/kitti03_f301-800_video/K.txt
      max_frames: 400
    - images: ../../../shared/data/kitti00_f000-150_gray
      calib: ../../../shared/data/kitti00_f000-150_gray/calib_P0P1.txt
    - synthetic: {seed: 0, num_frames: 200}

optim:
  lr: 1.0e-4               # fine-tuning: the paper's rate
  depth_frozen_iterations: 0

log:
  checkpoint_every: 50

stages:
  - name: independent
    iterations: 2000
    loss: {dynamic_mask: false, weights: [1.0, 1.0, 0.1, 0.01, 0.0, 10.0, 0.5, 0.0]}
