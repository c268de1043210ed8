"""Test support: stand-ins with exact answers, for tests and benchmarks only.

Nothing in the product imports this package. ``oracle`` answers the networks' questions (depth,
flow, pose) from the synthetic world's ground truth, so a learned front end's geometry can be tested
without trained weights; ``simulated_odometry`` and ``simulated_tracks`` make a front end's
measurements (relative poses with known noise, feature tracks with pixel noise and outliers) for the
back ends' tests.
"""
