# scheduler_node parameters (docs/nodes.md). Load with:
#   ros2 run lpv_ros scheduler_node --ros-args --params-file params/scheduler_node.yaml
scheduler_node:
  ros__parameters:
    # lpv-lft/1 controller (kind: controller, e.g. lpv-design synth/dkd + reduce) or an
    # lpv-bank/1 bank of patch controllers (lpv-design bank: switched with hysteresis by the
    # patch overlaps, bumpless; /diagnostics shows active_patch and patch_switches)
    controller_file: "build/demo/controller.yaml"  # written by lpv-design demo
    rate_hz: 100.0                  # control rate, Hz (read-only)
    trigger: "timer"                # timer | inputs (lockstep)
    stale_timeout_s: 0.1            # input silent longer -> hold-trim fail-safe
    elevator_limit_rad: 0.4363323129985824       # 25 deg, total deflection
    elevator_rate_limit_rad_s: 1.0471975511965976  # 60 deg/s
    theta_tolerance: 0.0            # 0 = exact frozen discretisation every sample
    antiwindup: true
    autostart: true                 # configure + activate at start (no lifecycle manager)
    diagnostics_period_s: 1.0
    rate_filter_s: 1.0              # s, filtered scheduling rates checked against meta.rate_bounds
    # NAME=TOPIC per scheduling block of the controller file (SI values on the topics; the
    # node converts them into the block's units). A block not listed here subscribes the
    # file's meta.scheduling.NAME.topic, else /flight/NAME.
    scheduling_topics: ["mach=/flight/mach", "altitude=/flight/altitude"]
    pitch_rate_topic: "/flight/pitch_rate"
    # "/flight/measurement": read the scheduling values and the pitch rate from plant_node's
    # one combined message per sample instead of the topics above (one callback per sample)
    measurement_topic: ""
    pitch_rate_cmd_topic: "/pilot/pitch_rate_cmd"
    elevator_cmd_topic: "/control/elevator_cmd"
