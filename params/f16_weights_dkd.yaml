# F-16 pitch-rate weights used for the D-K-D exploration (issue 5, docs/dkd.md "F-16 results").
# Same format as params/f16_weights.yaml (owned by the synthesis helper); Wu and Wp differ.
# Measured: on the FULL design envelope no weight set that still forces pitch-rate tracking gave
# mu < 1 (the envelope-wide LPV certificate for arbitrarily fast (M, h) is the bottleneck). With
# these weights on HALF the envelope (M 0.5..0.7, h 10000..20000 ft, dkd --envelope-fraction 0.5)
# D-K-D gives mu 5.40 -> 0.351 -> 0.350 (gamma 0.386), 9 states; truncated to 7 states mu 0.346;
# Level 1 at 4 of 25 points, the others Level 2 with dt too long by <= 0.10 s (docs/dkd.md).
format: f16-weights/1

# unchanged: the paper's reference model (Level 1 itself: t1 0.095 s, dq2/dq1 0.16, dt 0.46 s)
reference_model: {num: [16.0], den: [1.0, 4.0, 16.0]}

# unchanged: the paper's first-order servo
actuator: {num: [20.2], den: [1.0, 20.2]}

# Wu = (0.5 s + 2)/(s + 20): 10 % at low frequency, 50 % above ~20 rad/s (was 20 % / 200 %).
# The 200 % high-frequency uncertainty limits the robust bandwidth: with it every mu < 1 design
# answered 2-3x slower than the reference model (dt over by 0.15..0.34 s); with 50 %: <= 0.10 s.
uncertainty_weight: {num: [0.5, 2.0], den: [1.0, 20.0]}

# Wp = (0.5 s + 3)/(s + 0.3): DC gain 10 as before, but |Wp| = 1.56 at 2 rad/s and 0.5 at high
# frequency (was 1 at 0.2 rad/s, 0.1 above 2 rad/s): the model-matching error is penalised in the
# 1..4 rad/s band where the handling-quality criteria live. With the original Wp the mu < 1
# controllers track in steady state but respond slowly (dt 1.6..2.2 s vs <= 0.66..0.96 s).
performance_weight: {num: [0.5, 3.0], den: [1.0, 0.3]}

# unchanged
command_gain: 0.2
noise_gain: 0.01
rate_limit_deg_s: 70.0
