# F-16 pitch-rate design problem with the paper's polynomial short-period model.
# lpv-problem/1 (docs/problems.md); paths are relative to this file.
# Used by `lpv-design synth|dkd|bank --problem f16-paper` and, through a controller's record,
# by `reduce` and `analyze`.
format: lpv-problem/1
name: f16-paper
description: >
  F-16 VISTA pitch-rate command system over M 0.4-0.8 x 5000-25000 ft, scheduled on Mach and
  altitude; the paper's polynomial LPV short-period model; arbitrarily fast parameter variation.
model: {generator: f16-paper}
signals: {control: elevator, measured: q}      # model input [rad], output [rad/s]
scheduling:
  mach: {units: "1", topic: /flight/mach}
  altitude: {units: m, topic: /flight/altitude}
weights: ../f16_weights.yaml
analysis:
  # the handling-quality / mu grid of `analyze`: 5000..25000 ft in 5000 ft steps, in metres
  grid:
    mach: [0.4, 0.5, 0.6, 0.7, 0.8]
    altitude: [1524.0, 3048.0, 4572.0, 6096.0, 7620.0]
handling: {airspeed: {mach: mach, altitude: altitude}}   # VT from Mach and altitude (ISA)
