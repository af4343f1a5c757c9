# A reload params file: the thesis's formula fitted to a detector.
# Use it with -e @THIS_FILE (reload evaluate, train, play, record) or --world @THIS_FILE.
format: reload-params
format_version: 1
description: the formula fitted to detector 'formula' (reload detector calibrate)
params:
  detector: formula
  distance_weight: 3.9997387550661623
  orientation_weight: 1.0002612449338377
  distance_falloff: 2.988616231612235
  noise_std: 0.09957051963804513
provenance:
  detector: formula
  weights: null
  scenes: 10000
  seed: 0
  distance_range:
  - 25.0
  - 623.668181006535
  bins:
    distance: 10
    angle: 6
  fit:
    distance_share: 0.7999477510132325
    se:
      share: 0.0021695903055913507
      distance_falloff: 0.011084269645283994
      noise_std: 0.0008609870705734007
    rms: 0.005983991007720764
    bins: 60
    detections: 10000
  detection_rate: 1.0
  detection_rate_by_distance:
  - 1.0
  - 1.0
  - 1.0
  - 1.0
  - 1.0
  - 1.0
  - 1.0
  - 1.0
  - 1.0
  - 1.0
  command: reload detector calibrate --detector formula --scenes 10000 --seed 0 --out
    docs/figures/calibration/formula
  versions:
    reload: 0.3.0
    jax: 0.10.2
    jaxlib: 0.10.2
    numpy: 2.4.6
    gymnasium: 1.4.0
  machine: Linux-6.18.44-fc-v4990-x86_64-with-glibc2.36, x86_64, 2 CPU cores
  created: '2026-12-21T14:41:11+00:00'
