# Frame sources (vo_core/sources): ground-truth association tolerances, in seconds.
# Mirrors vo_core.sources.association.AssociationConfig; `vo-run --source-config FILE` reads another.
association:
  # TUM RGB-D: associate.py's default --max_difference (GT at 100 Hz, images at 30 Hz).
  tum_max_dt_s: 0.02
  # EuRoC: evo's default association tolerance (GT at 200 Hz, images at 20 Hz).
  euroc_max_dt_s: 0.01
