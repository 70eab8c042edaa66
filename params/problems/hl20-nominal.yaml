# HL-20 pitch-rate problem along the approach glide (M 0.3-0.6), nominal model (no physical
# uncertainty), short-period design model. lpv-problem/1 (docs/problems.md).
format: lpv-problem/1
name: hl20-nominal
description: >
  HL-20 lifting body, pitch-rate command along the reference glide h = 2000 m + 25000 m (M - 0.3),
  Mach-scheduled LFT-LPV model (fit order 3), physical uncertainties at their nominal value,
  phugoid and range states truncated for the design model.
model:
  generator: hl20
  options: {fit_order: 3, uncertainty: false, states: [q, alpha]}
signals: {control: delta_ele, measured: q}
scheduling:
  mach: {units: "1", topic: /flight/mach}
weights: ../hl20_weights.yaml
analysis:
  grid: {mach: [0.3, 0.35, 0.4, 0.45, 0.5, 0.55, 0.6]}
handling:
  airspeed: {mach: mach, altitude: {mach: [0.3, 0.6], altitude_m: [2000.0, 9500.0]}}
