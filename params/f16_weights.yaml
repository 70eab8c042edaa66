# F-16 VISTA pitch-rate design weights (docs/method.md §4, paper 1 §3.2, Figs. 3-4).
# Loaded by lpv_design.problems.f16_design.load_weights; every field is required.
# Transfer functions are {num: [...], den: [...]}: polynomial coefficients in
# descending powers of s, with s in rad/s. Signals are SI: rad, rad/s.
format: lpv-design-weights/1

# Reference (model-matching) model 16/(s^2 + 4 s + 16): zeta = 0.5, wn = 4 rad/s.
# The paper's choice (eq. 3.11); it meets Level 1 over the whole envelope, so one
# model serves every flight condition and the pitch-rate response speed is the same.
reference_model: {num: [16.0], den: [1.0, 4.0, 16.0]}

# Elevator servo: the paper's first-order approximation 20.2/(s + 20.2).
# Must be strictly proper: the elevator rate is taken from its state derivative.
actuator: {num: [20.2], den: [1.0, 20.2]}

# Wu, input multiplicative uncertainty (high-pass; the paper does not print its
# values). 0.2 (20 % gain/model error) at low frequency, |Wu| = 1 near 11 rad/s,
# 2 (200 %) at high frequency: unmodelled actuator/structural dynamics and the
# short-period fit error grow with frequency. Enters as the complex scalar block
# "input_unc" at the actuator input.
uncertainty_weight: {num: [2.0, 4.0], den: [1.0, 20.0]}

# Wp on the model-matching error q - q_ref (low-pass; values not printed in the
# paper, chosen here): (s + 20)/(s + 0.02). DC gain 1000 (near-integral action:
# steady error <= 0.1 % of the command), 10 at 2 rad/s, falls to 1 at high
# frequency (no demand above the reference model's 4 rad/s bandwidth).
# Checked: the frozen LTI design at Mach 0.6 / 15000 ft tracks the reference
# model within 0.05 (unit step); a weaker Wp (DC gain 10) let the optimiser
# trade tracking away entirely (q(5 s) = 0.07 for a unit step), DC gain 100
# left a 10-25 % steady error in the LPV design. Cost: Wp(0) * noise_gain = 10
# is a floor on gamma (at DC sensor noise and pitch rate are indistinguishable).
performance_weight: {num: [1.0, 20.0], den: [1.0, 0.02]}

# Pilot command scaling: the normalised command input (|r~| <= 1) is
# r = 0.2 rad/s (11.5 deg/s), a pitch-rate demand the 70 deg/s servo can follow.
command_gain: 0.2

# Wn: 5 % error expected in the pitch-rate measurement (paper). The normalised
# noise input (|n| <= 1) becomes 0.01 rad/s of sensor error, i.e. 5 % of the
# 0.2 rad/s design command.
noise_gain: 0.01

# Wc = 1 / (maximum elevator deflection rate): 70 deg/s (paper, VISTA servo).
# The weighted elevator rate reaches 1 at 70 deg/s = 1.2217 rad/s.
rate_limit_deg_s: 70.0
