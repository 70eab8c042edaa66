# HL-20 pitch-rate problem along the approach glide (M 0.3-0.6) with the physical uncertainty
# kept: the eight parameters (xcg, ycg, zcg, Iyy, mass, CL, CD, Cm; ycg has no longitudinal
# effect and is removed by the model's reduction) as real parametric Delta blocks, plus the
# weights' input multiplicative (actuator) uncertainty. Short-period design model (states q,
# alpha). model.options.fit_order selects the Mach fit order (docs/hl20.md, "Robust design").
# lpv-problem/1 (docs/problems.md).
format: lpv-problem/1
name: hl20-robust
description: >
  HL-20 lifting body, pitch-rate command along the reference glide h = 2000 m + 25000 m (M - 0.3),
  Mach-scheduled LFT-LPV model with the physical uncertainty blocks as real Delta,
  phugoid and range states truncated for the design model.
model:
  generator: hl20
  options: {fit_order: 3, uncertainty: true, states: [q, alpha], outputs: [q]}
signals: {control: delta_ele, measured: q}
scheduling:
  mach: {units: "1", topic: /flight/mach}
weights: ../hl20_weights.yaml
analysis:
  grid: {mach: [0.3, 0.35, 0.4, 0.45, 0.5, 0.55, 0.6]}
handling:
  airspeed: {mach: mach, altitude: {mach: [0.3, 0.6], altitude_m: [2000.0, 9500.0]}}
