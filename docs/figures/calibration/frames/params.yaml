# A reload params file: the thesis's formula fitted to a detector.
# Use it with -e @THIS_FILE (reload evaluate, train, play, record) or --world @THIS_FILE.
format: reload-params
format_version: 1
description: the formula fitted to detector 'frames' (reload detector calibrate)
params:
  detector: formula
  distance_weight: 4.999999999999999
  orientation_weight: 5.551115123125783e-16
  distance_falloff: 1.0246381815659344
  noise_std: 0.28865235361142977
provenance:
  detector: frames
  weights:
    path: /work/wt/loop/src/reload/pretrained/frames-detector.msgpack
    sha256: 84c971890e3c94e953fc943b6069cb821eff400a4bf0b9209df14e898ad66d45
  scenes: 5000
  seed: 0
  distance_range:
  - 25.0
  - 623.668181006535
  bins:
    distance: 10
    angle: 6
  fit:
    distance_share: 0.9999999999999999
    se:
      share: 0.06041576623399427
      distance_falloff: 0.07157785913252794
      noise_std: 0.0270263221219384
    rms: 0.12960761630548434
    bins: 60
    detections: 5000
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
  command: reload detector calibrate --detector frames --scenes 5000 --seed 0
  versions:
    reload: 0.3.0
    jax: 0.10.2
    jaxlib: 0.10.2
    numpy: 2.4.6
    gymnasium: 1.4.0
  machine: Linux-6.18.44-fc-v4990-x86_64-with-glibc2.36, x86_64, 2 CPU cores
  created: '2026-12-21T18:37:09+00:00'
