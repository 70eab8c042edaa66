# F-16 pitch-rate problem for one controller over the whole envelope with bounded rates:
# the tracking weights (Wp DC gain 320, shaped sensor noise) and |dM/dt| <= 0.1 /s, |dh/dt| <= 250 m/s.
# lpv-problem/1 (docs/problems.md); paths are relative to this file.
format: lpv-problem/1
name: f16-envelope
description: >
  F-16 VISTA pitch-rate command system over M 0.4-0.8 x 5000-25000 ft with tracking weights
  and rate bounds (rate-bounded synthesis and D-K-D, docs/dkd.md).
model: {generator: f16-paper}
signals: {control: elevator, measured: q}
scheduling:
  mach: {units: "1", topic: /flight/mach}
  altitude: {units: m, topic: /flight/altitude}
weights: ../f16_weights_envelope.yaml
rate_bounds: {mach: 0.1, altitude: 250.0}      # per second, in the parameters' units
analysis:
  grid:
    mach: [0.4, 0.5, 0.6, 0.7, 0.8]
    altitude: [1524.0, 3048.0, 4572.0, 6096.0, 7620.0]
handling: {airspeed: {mach: mach, altitude: altitude}}
