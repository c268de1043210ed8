# ablation_small.yaml's stage 1 followed by the joint stage at the paper's λ_c^df = 1, with the fixed
# depth-flow consistency of base.yaml (relative, flow as the target; jointgeo/config.py), from the
# warm run's stage-1 weights:
#   nice -n 10 env OMP_NUM_THREADS=1 .venv/bin/vo-train --config configs/train/ablation_small_joint.yaml \
#       --out runs/ablation/warm_joint --init runs/ablation/warm/stage2_independent.pt --first-stage joint \
#       --threads 1 --no-progress
# ablation_small_joint_paper.yaml is the same with the paper's L_c^df (the collapse).
base: ablation_small.yaml

optim:
  depth_frozen_iterations: 0
  weight_ramp_iterations: 0    # the paper's: λ at once (the collapse needs no ramp to show, nor the fix to hide)

stages:
  - name: independent
    iterations: 100
    loss: {dynamic_mask: false, weights: [1.0, 1.0, 0.1, 0.01, 0.0, 10.0, 0.5, 0.0]}
  - name: joint
    iterations: 40
    loss: {weights: [1.0, 1.0, 0.1, 0.01, 1.0, 10.0, 0.5, 0.0]}
