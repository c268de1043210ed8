# COLMAP offline SfM reference (baselines.colmap_vo.ColmapFrontEnd, pycolmap 4.2.1).
# baselines.colmap_vo.ColmapConfig mirrors these values (a test checks). `vo-run --config FILE`
# reads a copy; a partial `options:` mapping overrides only what it names. The intrinsics are the
# source's (one shared PINHOLE camera, refined only when guessed from --fov); SIFT runs on the CPU.
frontend: colmap
options:
  # --- SIFT extraction ---
  max_num_features: 4096   # per image; COLMAP's 8192 makes brute-force matching 4x the work
                           # (60 full-size KITTI frames register with 4096: ATE 0.19 m over 55 m)
  first_octave: 0          # COLMAP's -1 doubles every image first (4x the pixels to filter)
  max_image_size: -1       # longest side COLMAP downsizes to (-1: keep the source's size)
  # --- sequential matching ---
  overlap: 10              # match each frame with the next 10
  quadratic_overlap: false # (true adds frames 2^k apart)
  loop_detection: false    # needs a vocabulary tree file; VO clips rarely revisit a place
  # --- mapping ---
  mapper: incremental      # incremental (pycolmap.incremental_mapping) | global (GLOMAP)
  min_num_matches: 15      # verified matches for a pair to count
  init_max_forward_motion: 1.0  # initial pair's share of forward motion; COLMAP's 0.95 rejects
                           # every pair of a forward-driving camera (KITTI 00 full size: no model)
  init_min_tri_angle: 4.0  # deg, initial pair; COLMAP's 16 is rare between nearby driving frames,
                           # the mapper then spends its time relaxing it
  num_threads: -1          # all cores
  seed: 0                  # RANSAC / mapper seed: the same frames give the same model
  # --- intrinsics ---
  refine_focal_length: guessed  # bundle adjustment refines the focal length: guessed (only a --fov guess) |
                           # always (COLMAP's own default) | never. On the real KITTI clips `always` lands at
                           # 0.972 / 0.977 / 0.976 x the published fx (KITTI 00 / 01 / 03) and ATE 0.383 ->
                           # 0.189 m, 0.347 -> 0.100 m, but 0.524 -> 0.693 m on the KITTI 03 video: guessed
