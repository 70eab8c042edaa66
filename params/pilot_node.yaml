# pilot_node parameters (docs/nodes.md). Load with:
#   ros2 run sim_nodes pilot_node --ros-args --params-file params/pilot_node.yaml
pilot_node:
  ros__parameters:
    profile: "step"                 # step | doublet | ramp | multisine | csv
    amplitude: 0.08726646259971647  # rad/s (5 deg/s)
    start_s: 1.0                    # s
    width_s: 1.0                    # doublet half period / ramp rise / multisine duration, s
    frequencies_hz: [0.2, 0.5, 1.0, 2.0]
    csv_file: ""
    mode: "timer"                   # timer | clock (one command per /clock message)
    rate_hz: 100.0
    topic: "/pilot/pitch_rate_cmd"
    excitation_topic: "/pilot/excitation"   # periodic multisine described here (JSON, latched)
