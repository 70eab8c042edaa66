# plant_node parameters (docs/nodes.md). Load with:
#   ros2 run sim_nodes plant_node --ros-args --params-file params/plant_node.yaml
plant_node:
  ros__parameters:
    model: "f16"                    # f16 | f16_paper_lpv | hl20 (HL-20 glide at mach; altitude from its trajectory) | lpv_file
    # model: lpv_file flies model_file (lpv-lft/1, kind model/plant; docs/nodes.md), e.g.
    # model_file: "my_aircraft.yaml"
    # control_input: "elevator"      # model input driven by the actuator, rad
    # measured_output: "q"           # model output measured by the pitch-rate sensor
    # scheduling_values: ["M=0.5", "h=3000.0"]   # SI (h in m even if the block is in ft)
    # scheduling_rates: ["h=10.0"]               # SI per second
    # uncertainty_values: ["dCma=0.5"]           # normalised -1..1; default 0 (nominal)
    mach: 0.6                       # initial trim Mach
    altitude_m: 4572.0              # initial trim altitude, m (15000 ft)
    xcg: 0.30                       # centre of gravity, chord fraction
    rate_hz: 100.0                  # step rate, Hz
    mode: "realtime"                # realtime | lockstep
    noise_std: 0.0                  # pitch-rate sensor noise, rad/s
    seed: 0
    sensor_corner: 100.0            # gyro filter corner, rad/s
    throttle: -1.0                  # initial throttle; -1 = trim throttle
    lpv_trim: "f16"                 # f16_paper_lpv trim elevator: f16 | zero
    mach_rate: 0.0                  # f16_paper_lpv prescribed dMach/dt, 1/s
    climb_rate: 0.0                 # f16_paper_lpv prescribed dh/dt, m/s
    publish_clock: true
    lockstep_autostart: true
    lockstep_min_subscribers: 1
    lockstep_start_delay_s: 0.5
    max_steps: 0                    # 0 = run forever
    # NAME=TOPIC per scheduling parameter (SI); unlisted: the model file's
    # meta.scheduling.NAME.topic, else /flight/NAME (the built-in models: mach, altitude)
    scheduling_topics: ["mach=/flight/mach", "altitude=/flight/altitude"]
    pitch_rate_topic: "/flight/pitch_rate"
    state_topic: "/flight/state"
    # every scheduling value and pitch_rate of a sample in one Float64MultiArray (SI, named in
    # layout.dim[0].label), for scheduler_node's measurement_topic; "" = not published
    measurement_topic: "/flight/measurement"
    elevator_cmd_topic: "/control/elevator_cmd"
    throttle_cmd_topic: "/control/throttle_cmd"   # f16 throttle 0..1 (0.77 military, 1 full afterburner)
