# F-16 pitch-rate weights for ONE controller on the FULL envelope with rate-bounded K-steps
# (problem f16-envelope: lpv-design dkd --problem f16-envelope; docs/dkd.md "Rate-bounded
# D-K-D" and "Choosing the weights"). As params/f16_weights_dkd.yaml except Wp and Wn.
format: lpv-design-weights/1

# the paper's reference model (Level 1 itself: t1 0.095 s, dq2/dq1 0.16, dt 0.46 s)
reference_model: {num: [16.0], den: [1.0, 4.0, 16.0]}

# the paper's first-order servo
actuator: {num: [20.2], den: [1.0, 20.2]}

# Wu = (0.5 s + 2)/(s + 20): 10 % at low frequency, 50 % above ~20 rad/s
uncertainty_weight: {num: [0.5, 2.0], den: [1.0, 20.0]}

# Wp = (4 s + 16)/(s + 0.05): DC gain 320, so with command_gain 0.2 mu < 1 bounds the steady
# pitch-rate error by 1/(0.2 * 320) = 1.6 % of the command; |Wp| = 16.5 at 1 rad/s and 4 at
# high frequency: 0.2 |Wp| >= 3 up to 1 rad/s is what makes the loops follow the reference
# model, and the pole at 0.05 rad/s (not lower) keeps the 0.1-1 rad/s band weighted, so no
# slow creep towards the final value is allowed (docs/dkd.md, "Choosing the weights").
performance_weight: {num: [4.0, 16.0], den: [1.0, 0.05]}

# Wn = 0.01 (s + 0.05)/(s + 1): 5 % of the 0.2 rad/s command above 1 rad/s, 0.05 % at DC.
# A constant Wn would put the floor Wp(0) * Wn(0) = 3.2 on mu at DC (noise and pitch rate
# cannot be told apart there); shaped, the floor is 0.16.
noise_weight: {num: [0.01, 0.0005], den: [1.0, 1.0]}

command_gain: 0.2
rate_limit_deg_s: 70.0
