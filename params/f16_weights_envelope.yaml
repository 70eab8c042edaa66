# F-16 pitch-rate weights for ONE controller on the FULL envelope with rate-bounded K-steps
# (lpv-design dkd --rate-bounds mach=0.1,altitude=250; docs/dkd.md "Rate-bounded D-K-D").
# As params/f16_weights_dkd.yaml except Wp, whose DC gain is 50 (see below).
format: lpv-design-weights/1

# the paper's reference model (Level 1 itself: t1 0.095 s, dq2/dq1 0.16, dt 0.46 s)
reference_model: {num: [16.0], den: [1.0, 4.0, 16.0]}

# the paper's first-order servo
actuator: {num: [20.2], den: [1.0, 20.2]}

# Wu = (0.5 s + 2)/(s + 20): 10 % at low frequency, 50 % above ~20 rad/s
uncertainty_weight: {num: [0.5, 2.0], den: [1.0, 20.0]}

# Wp = (1.5 s + 3)/(s + 0.06): DC gain 50; with command_gain 0.2, mu < 1 bounds the steady
# pitch-rate error by 1/(0.2 * 50) = 10 % of the command (measured: <= 0.18 %, README);
# |Wp| = 2.1 at 2 rad/s and 1.5 at high frequency (the model-matching band of
# params/f16_weights_dkd.yaml). Wp(0) * noise_gain = 0.5 is a floor on mu at DC (there the
# sensor noise and the pitch rate are indistinguishable): a larger Wp(0) only lifts mu to that
# floor unless the noise is shaped (noise_weight, docs/problems.md).
performance_weight: {num: [1.5, 3.0], den: [1.0, 0.06]}

command_gain: 0.2
noise_gain: 0.01
rate_limit_deg_s: 70.0
