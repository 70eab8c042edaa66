# validator_node parameters (docs/validation.md, "Live validator"). Load with:
#   ros2 run lpv_ros validator_node --ros-args --params-file params/validator_node.yaml
# The pilot must fly a periodic excitation: e.g. pilot_node profile "multisine" with
# frequencies_hz multiples of 1/period_s (0.2 .. 5 Hz for period_s 5) and a long width_s; its
# /pilot/excitation message then gives the period and the lines.
# The hypothesis is in the model file: every uncertainty block needs a `bound` (or give
# weights_file); without one the node refuses to start. No bound is assumed.
validator_node:
  ros__parameters:
    model_file: "plant_with_uncertainty.yaml"   # lpv-lft/1 plant, blocks with `bound` (required)
    weights_file: ""                # lpv-weights/1 (empty: the model file's block bounds)
    model_output: ""                # model output compared with the pitch rate (empty: the only one)
    mach_topic: "/flight/mach"
    altitude_topic: "/flight/altitude"
    pitch_rate_topic: "/flight/pitch_rate"
    elevator_cmd_topic: "/control/elevator_cmd"
    gamma_topic: "/validation/gamma"
    excitation_topic: "/pilot/excitation"   # pilot's excitation description (period, lines)
    dt: 0.01                        # s, sample time of the flight topics
    window_s: 30.0                  # s, sliding window (whole periods used)
    period_s: 5.0                   # s, period until an excitation message arrives (0 = detect)
    transient_periods: 1            # leading periods of the window discarded
    evaluate_every_s: 5.0           # s (node clock; sim time with use_sim_time)
    mach_tol: 0.0                   # steady: max |Mach - mean| (- operating point); 0 = model file's
    altitude_tol: 0.0               # m, same for altitude; 0 = the model file's (else 0.01 / 30 m)
    min_input_rms: 0.0001           # rad, excitation: min RMS of the command deviation
    min_frequencies: 5              # excitation: min excited bins
    noise_source: "auto"            # spec (model/weights file) | data (model-free) | auto
    noise_gain: 1.0                 # noise bound = gain x coverage x noise std
    alpha: 0.001                    # coverage: false-invalidation probability over all bins
    structure: "auto"               # auto (real blocks as real) | full | structured
    warn_level: 0.9                 # WARN when gamma_max exceeds this (ERROR above 1)
    record_dir: ""                  # write evaluated windows as rosbag2 here (empty: never)
    record: "on_error"              # never | always | on_error
