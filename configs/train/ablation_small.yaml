# The issue-13 ablation on a shared 2-core CPU (~1 h for its three runs, one thread each): stage 1
# cold (this file), stage 1 after the supervised warm start (ablation_small_warm.yaml), and that
# plus the joint stage with the fixed depth-flow consistency (ablation_small_joint.yaml, --init the
# warm run's stage-1 weights). The CPU hour's data, networks and 208x64 (the v1 weights' size, so
# the v1 weights score on the same frames), shortened; scored on held-back real frames afterwards
# with `python -m jointgeo.validation` (KITTI 03 frames 701-800, KITTI LiDAR, KITTI 2015 flow):
#   nice -n 10 env OMP_NUM_THREADS=1 .venv/bin/vo-train --config configs/train/ablation_small.yaml \
#       --out runs/ablation/cold --threads 1 --no-progress
base: cpu_hour.yaml

validation:
  every: 100

log:
  checkpoint_every: 50
  previews: false

stages:
  - name: independent
    iterations: 400
    loss: {dynamic_mask: false, weights: [1.0, 1.0, 0.1, 0.01, 0.0, 10.0, 0.5, 0.0]}
