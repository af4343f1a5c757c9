# A reload params file: the thesis's formula fitted to a detector.
# Use it with -e @THIS_FILE (reload evaluate, train, play, record) or --world @THIS_FILE.
format: reload-params
format_version: 1
description: the formula fitted to detector 'learned' (reload detector calibrate)
params:
  detector: formula
  distance_weight: 4.999999999999999
  orientation_weight: 5.551115123125783e-16
  distance_falloff: 2.710128686820654
  noise_std: 0.26894681110933605
provenance:
  detector: learned
  weights:
    path: /work/wt/calib/src/reload/pretrained/learned-detector.msgpack
    sha256: 002ba2edeedaae79185048d60fe582f7f1ef21d7a7007138d31ee05f17b5ef51
  scenes: 10000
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
      share: 0.026101342299134894
      distance_falloff: 0.08354749248749099
      noise_std: 0.011874006937308192
    rms: 0.0559760661849733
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
  command: reload detector calibrate --detector learned --scenes 10000 --seed 0 --out
    docs/figures/calibration/learned
  versions:
    reload: 0.3.0
    jax: 0.10.2
    jaxlib: 0.10.2
    numpy: 2.4.6
    gymnasium: 1.4.0
  machine: Linux-6.18.44-fc-v4990-x86_64-with-glibc2.36, x86_64, 2 CPU cores
  created: '2026-12-21T14:40:13+00:00'
