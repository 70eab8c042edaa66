# F-16 pitch-rate weights for the D-K-D runs (issue 5 acceptance exploration, docs/dkd.md).
# Same format and meaning as params/f16_weights.yaml (owned by the synthesis helper); only the
# choices below differ, each because the measured LPV gamma / mu says so (numbers in docs/dkd.md).
format: f16-weights/1

# unchanged: the paper's reference model (Level 1 over the envelope)
reference_model: {num: [16.0], den: [1.0, 4.0, 16.0]}

# unchanged: the paper's first-order servo
actuator: {num: [20.2], den: [1.0, 20.2]}

# Wu = (0.5 s + 2)/(s + 20): 10 % at low frequency, |Wu| = 0.5 above ~20 rad/s (was 20 % / 200 %).
# With 200 % high-frequency uncertainty the LPV certificate over the fast-varying envelope cannot
# go below gamma 2.5 for any constant D (robust stability alone: gamma 1.56 > 1); with 50 % it can.
uncertainty_weight: {num: [0.5, 2.0], den: [1.0, 20.0]}

# Wp = (0.1 s + 0.06)/(s + 0.02): DC gain 3 (steady model-matching error <= 33 % of the
# normalised command in the worst case), 0.1 at high frequency (was DC 10). With DC 10 the
# envelope-wide LPV gamma stays >= 1.7 even with the softer Wu.
performance_weight: {num: [0.1, 0.06], den: [1.0, 0.02]}

# unchanged: 0.2 rad/s normalised pilot command
command_gain: 0.2

# Wn = 0.005 rad/s: 2.5 % of the design command (was 5 %); the noise -> elevator-rate path is
# what the scheduling-loop stabilisation amplifies (gamma 1.49 -> 1.37 from 0.01 -> 0.005 at E1).
noise_gain: 0.005

# unchanged: 70 deg/s servo rate limit (paper)
rate_limit_deg_s: 70.0
