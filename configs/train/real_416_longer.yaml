# real_416_long's stage 1 (2000 iterations) continued for another 1200 on the same data: its held-out scores were
# still improving at 2000 (LiDAR AbsRel 0.271 @800 -> 0.235 @2000, the first network below v1's 0.241). Resumable
# (checkpoints every 50 iterations); ~1.8 CPU hours at one thread:
#   nohup .venv/bin/vo-train --config configs/train/real_416_longer.yaml --out runs/real_416_longer \
#       --init runs/real_416_long/stage1_independent.pt --threads 1 > runs/real_416_longer.log 2>&1 &
#   (later: the same command with --resume instead of --init)
base: real_416_long.yaml

stages:
  - name: independent
    iterations: 1200
    loss: {dynamic_mask: false, weights: [1.0, 1.0, 0.1, 0.01, 0.0, 10.0, 0.5, 0.0]}
