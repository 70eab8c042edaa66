# F-16 pitch-rate weights used for the D-K-D exploration (issue 5, docs/dkd.md "F-16 results").
# Same format as params/f16_weights.yaml (owned by the synthesis helper); Wu and Wp differ.
# Measured: on the FULL design envelope no weight set that still forces pitch-rate tracking gave
# mu < 1 (the envelope-wide LPV certificate for arbitrarily fast (M, h) is the bottleneck). These
# weights are for HALF the envelope (M 0.5..0.7, h 10000..20000 ft, --envelope-fraction 0.5);
# the demo and the closed-loop ROS tests design with them (numbers at Wp below, docs/dkd.md).
format: lpv-design-weights/1

# unchanged: the paper's reference model (Level 1 itself: t1 0.095 s, dq2/dq1 0.16, dt 0.46 s)
reference_model: {num: [16.0], den: [1.0, 4.0, 16.0]}

# unchanged: the paper's first-order servo
actuator: {num: [20.2], den: [1.0, 20.2]}

# Wu = (0.5 s + 2)/(s + 20): 10 % at low frequency, 50 % above ~20 rad/s (was 20 % / 200 %).
# The 200 % high-frequency uncertainty limits the robust bandwidth: with it every mu < 1 design
# answered 2-3x slower than the reference model (dt over by 0.15..0.34 s); with 50 %: <= 0.10 s.
uncertainty_weight: {num: [0.5, 2.0], den: [1.0, 20.0]}

# Wp = (1.5 s + 3)/(s + 0.3): DC gain 10 (steady error <= 10 % of the command), |Wp| = 1.9 at
# 2 rad/s and 1.5 at high frequency: the model-matching error is penalised in the 1..4 rad/s band
# where the handling-quality criteria live. Measured (D-K-D, 3 iterations, half envelope, reduced
# to 7 states): mu 0.387; nonlinear F-16 over DDS at M 0.6 / 15000 ft: t1 0.092 s, dq2/dq1 0,
# dt 0.746 s -> Level 1. Weaker mid-band gains were too slow: (0.5 s + 3)/(s + 0.3) gave
# dt 0.822 s (Level 1 needs <= 0.788 s), (1.0 s + 3)/(s + 0.3) dt 0.791 s; (0.8 s + 4)/(s + 0.4)
# and (1.0 s + 5)/(s + 0.5) made the nonlinear response oscillate (dq2/dq1 1.2 and 3.0).
# With the original Wp (|Wp| = 1 at 0.2 rad/s) the mu < 1 controllers track in steady state but
# respond slowly (dt 1.6..2.2 s).
performance_weight: {num: [1.5, 3.0], den: [1.0, 0.3]}

# unchanged
command_gain: 0.2
noise_gain: 0.01
rate_limit_deg_s: 70.0
