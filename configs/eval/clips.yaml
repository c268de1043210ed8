# A non-KITTI-layout suite: every method on short clips with ground truth, through any source vo-run reads.
#   vo-eval --suite configs/eval/clips.yaml --out runs/eval_clips [--data-root DIR]
# Sequence keys other than `name` are vo_core.sources.factory.open_source keywords (images, video, kitti +
# seq, kitti_raw, euroc, tum, times, gt, calib, cam, fov, stride, max_frames, resize); a sequence with no
# input keyword is the embedded synthetic drive. Relative paths are resolved against data_root.
name: clips
# Relative to this file: the shared data folder laid beside the checkout (../shared/data).
data_root: ../../../shared/data
methods: [orb, klt]
backends: [none]
# Optional overrides of configs/eval/metrics.yaml (a metrics YAML path relative to this file, and/or align).
metrics: metrics.yaml
align: 7dof
sequences:
  - name: kitti00_f000-150
    images: kitti00_f000-150_gray
    calib: kitti00_f000-150_gray/calib_P0P1.txt
    times: kitti00_f000-150_gray/times.txt
    gt: kitti00_f000-150_gray/poses.txt
  # ~1 m/frame: 120 frames give a little more than the 100 m of the shortest devkit segment.
  - name: synthetic_120
    max_frames: 120
