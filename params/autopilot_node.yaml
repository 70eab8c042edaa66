# autopilot_node parameters (docs/nodes.md, "autopilot_node"). Load with:
#   python -m sim_nodes.autopilot_node --ros-args --params-file params/autopilot_node.yaml
# Outer loop: holds the (Mach, altitude) profile below by a pitch-rate command to scheduler_node
# and a throttle command to plant_node; superimposes pitch-rate doublets for handling-quality
# ratings. SI units (m, s, rad). Defaults: the envelope-crossing climb of sim_nodes.envelope_flight.
autopilot_node:
  ros__parameters:
    # profile: (mach0, altitude0_m) -> (mach1, altitude1_m), from start_s for duration_s after
    # engagement, raised-cosine rate ramps of blend_s at both ends
    mach0: 0.45
    altitude0_m: 1828.8             # 6000 ft
    mach1: 0.75
    altitude1_m: 6705.6             # 22000 ft
    start_s: 5.0
    duration_s: 125.0
    blend_s: 15.0
    start_from_measurement: false   # true: the profile starts where the aircraft is at engagement
    # flight path -> pitch rate
    altitude_gain: 0.1              # k_h, 1/s
    climb_rate_correction_limit_m_s: 10.0
    flight_path_gain: 0.6           # k_gamma, 1/s
    flight_path_damping: 0.5        # k_d, s
    gamma_rate_filter_s: 0.2        # s
    flight_path_limit_rad: 0.5235987755982988     # 30 deg
    pitch_rate_limit_rad_s: 0.08726646259971647   # 5 deg/s
    # speed -> throttle
    mach_kp: 15.0                   # throttle per Mach
    mach_ki: 1.0                    # throttle per (Mach s)
    energy_feedforward: 1.4         # throttle per unit (climb angle + acceleration / g)
    throttle_min: 0.0
    throttle_max: 1.0
    throttle_initial: 0.5           # used only when /flight/state carries no throttle
    # superimposed doublets (every second one with the opposite sign)
    doublet_amplitude_rad_s: 0.03490658503988659  # 2 deg/s (0 = none)
    doublet_half_period_s: 3.0
    doublet_period_s: 12.0
    doublet_start_s: 21.0
    doublet_count: 8
    doublet_lead_s: 2.5             # flight-path loop faded out this long before each doublet
    hold_fade_s: 1.0                # fade out/in time of the flight-path loop, s
    # topics
    state_topic: "/flight/state"
    pitch_rate_cmd_topic: "/pilot/pitch_rate_cmd"
    throttle_cmd_topic: "/control/throttle_cmd"
