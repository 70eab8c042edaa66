# HL-20 pitch-rate design weights (lpv-design-weights/1, docs/problems.md).
# Transfer functions are {num: [...], den: [...]} in descending powers of s (rad/s); SI signals.
format: lpv-design-weights/1

# Reference model 9/(s^2 + 4.2 s + 9): zeta = 0.7, wn = 3 rad/s (a gliding lifting body at
# M 0.3-0.6 responds more slowly than the F-16).
reference_model: {num: [9.0], den: [1.0, 4.2, 9.0]}

# Elevator servo: the simulator's second-order 30 rad/s, zeta 0.7 servo fitted by a first-order
# lag with the same low-frequency delay 2 zeta / wn = 0.047 s, i.e. 21.4/(s + 21.4). A
# second-order model gives the weighted elevator rate no feed-through from the command, a
# singular H-infinity problem the LMI solver does not converge on.
actuator: {num: [21.4], den: [1.0, 21.4]}

# Wu: input multiplicative uncertainty, 10 % at low frequency rising to 200 % (unmodelled servo
# second-order dynamics and the 5 ms delay).
uncertainty_weight: {num: [2.0, 2.0], den: [1.0, 20.0]}

# Wp on q - q_ref: DC gain 50 (2 % steady error), 1 at high frequency.
performance_weight: {num: [1.0, 10.0], den: [1.0, 0.2]}

# Normalised command: 0.1 rad/s (5.7 deg/s).
command_gain: 0.1

# Wn: 5 % of the design command as pitch-rate sensor error.
noise_gain: 0.005

# Wc = 1 / (servo rate limit): 60 deg/s.
rate_limit_deg_s: 60.0
