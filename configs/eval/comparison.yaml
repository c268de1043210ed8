# The end-to-end comparison of the README: every method, with and without the GTSAM back ends, on the
# real KITTI 00 and 01 frames and the KITTI 03 video (358 m) of ../shared/data, and on a held-back
# synthetic drive (a seed used neither for training nor for validation of the shipped weights).
#   vo-eval --suite configs/eval/comparison.yaml --out runs/comparison
# KITTI 01 and 03 were never used for training; KITTI 00 frames 0-150 were (self-supervised, no labels).
name: comparison
data_root: ../../../shared/data
methods: [orb, orb-map, klt, colmap, learned, hybrid]
backends: [none, gtsam, gtsam-ba]   # gtsam-ba: bundle adjustment over klt/hybrid tracks
metrics: metrics.yaml
align: 7dof
sequences:
  - name: kitti00_f000-150
    images: kitti00_f000-150_gray
    calib: kitti00_f000-150_gray/calib_P0P1.txt
    times: kitti00_f000-150_gray/times.txt
    gt: kitti00_f000-150_gray/poses.txt
  - name: kitti01_f000-050
    images: kitti01_f000-050_gray
    calib: kitti01_f000-050_gray/calib_P0P1.txt
    gt: kitti01_f000-050_gray/poses.txt
  - name: kitti03_f301-800
    video: kitti03_f301-800_video/kitti03_f301-800.mp4
    calib: kitti03_f301-800_video/K.txt
    gt: kitti03_f301-800_video/poses.txt
  - name: synthetic_heldout_120
    synthetic: {seed: 2024, num_frames: 120}
