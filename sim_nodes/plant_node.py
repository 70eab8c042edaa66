"""``plant_node``: the simulated aircraft (thin shell over :mod:`sim_nodes.plant_sim`).

Publishes ``/clock`` (rosgraph_msgs/Clock, sim time ``t_k = k dt``), one
std_msgs/Float64 per scheduling parameter (SI; the built-in models:
``/flight/mach``, ``/flight/altitude`` [m], the nonlinear ``f16`` and ``hl20`` also
``/flight/dynamic_pressure`` [Pa]; ``model: lpv_file``: each scheduling
block ``NAME`` of ``model_file`` on its ``scheduling_topics`` item, else the
file's ``meta.scheduling.NAME.topic``, else ``/flight/NAME``),
``/flight/pitch_rate`` [rad/s, sensor output], ``/flight/state``
(std_msgs/Float64MultiArray, layout :data:`sim_nodes.plant_sim.STATE_LAYOUT`,
labelled in ``layout.dim[0].label``) and ``/flight/measurement``
(``measurement_topic``; std_msgs/Float64MultiArray: every scheduling value and
``pitch_rate`` of the sample, SI, named in ``layout.dim[0].label``, e.g.
``"mach,altitude,pitch_rate"``: what scheduler_node's ``measurement_topic``
reads in one message); subscribes ``/control/elevator_cmd``
[rad, total deflection] and ``/control/throttle_cmd`` [throttle 0..1, f16
only; applied from the next step on, in lockstep too; out-of-range or
non-finite commands are rejected, counted and WARNed].

Modes (``mode``):

``realtime``  a wall-clock timer at ``rate_hz`` steps the plant with the
              latest command (trim until the first one arrives).
``lockstep``  one step per received command (or per ``~/step`` std_srvs/Trigger
              call, which uses the latest command): deterministic. The first
              sample (k = 0) is published by ``~/start`` or automatically once
              ``/flight/pitch_rate`` and ``/flight/measurement`` have
              ``lockstep_min_subscribers`` subscribers together
              and ``/control/elevator_cmd`` a publisher, after
              ``lockstep_start_delay_s``. Commands before the start are ignored.

``max_steps > 0`` stops stepping after that many steps (soak runs, tests).
"""

from __future__ import annotations

import math
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64, Float64MultiArray, MultiArrayDimension
from std_srvs.srv import Trigger

from lpv_design.errors import LPVError
from rclpy.parameter import Parameter

from lpv_ros.ros_common import (RELIABILITIES, ParameterValueError, check_choices, data_qos,
                                declare, declare_qos, kv, run_node)
from lpv_ros.scheduling_topics import parse_value_items, resolve_topics
from sim_nodes.plant_sim import LPV_TRIMS, MODELS, STATE_LAYOUT, PlantConfig, PlantSim

MODES = ("realtime", "lockstep")


class PlantNode(Node):
    """Plant simulation node (see module docstring)."""

    def __init__(self, node_name="plant_node", **kwargs):
        super().__init__(node_name, **kwargs)
        P = self.p = {}
        ro = dict(read_only=True)
        P["model"] = declare(self, "model", "f16", "plant model (lpv_file: the model_file)",
                             choices=MODELS, **ro)
        P["model_file"] = declare(self, "model_file", "", "model lpv_file: lpv-lft/1 model "
                                  "file (kind model or plant, frozen or scheduled)", **ro)
        P["control_input"] = declare(self, "control_input", "elevator", "model lpv_file: the "
                                     "model input driven by the actuator (rad)", **ro)
        P["measured_output"] = declare(self, "measured_output", "q", "model lpv_file: the "
                                       "model output measured by the pitch-rate sensor", **ro)
        for key, text in (("scheduling_values", "NAME=VALUE: initial SI value per scheduling "
                                                "block (default: its centre)"),
                          ("scheduling_rates", "NAME=RATE: prescribed SI rate per scheduling "
                                               "block, 1/s (default 0)"),
                          ("uncertainty_values", "NAME=VALUE: normalised value (-1..1) per "
                                                 "uncertainty block (default 0: nominal)"),
                          ("scheduling_topics", "NAME=TOPIC per scheduling parameter (default "
                                                "meta.scheduling.NAME.topic, else "
                                                "/flight/NAME)")):
            P[key] = declare(self, key, Parameter.Type.STRING_ARRAY, ("" if key ==
                             "scheduling_topics" else "model lpv_file: ") + text, **ro) or []
        P["mach"] = declare(self, "mach", 0.6, "initial trim Mach", float_range=(0.1, 2.0), **ro)
        P["altitude_m"] = declare(self, "altitude_m", 4572.0, "initial trim altitude, m",
                                  float_range=(0.0, 20000.0), **ro)
        P["xcg"] = declare(self, "xcg", 0.30, "centre of gravity, fraction of the mean chord",
                           float_range=(0.05, 0.95), **ro)
        P["rate_hz"] = declare(self, "rate_hz", 100.0, "step rate, Hz (dt = 1/rate_hz, whole "
                               "ns)", float_range=(1.0, 10000.0), **ro)
        P["mode"] = declare(self, "mode", "realtime", "realtime timer or lockstep",
                            choices=MODES, **ro)
        P["noise_std"] = declare(self, "noise_std", 0.0, "pitch-rate sensor white noise, rad/s",
                                 float_range=(0.0, 1.0), **ro)
        P["seed"] = declare(self, "seed", 0, "sensor noise seed", int_range=(0, 2**31 - 1),
                            **ro)
        P["sensor_corner"] = declare(self, "sensor_corner", 100.0, "gyro filter corner, rad/s",
                                     float_range=(0.1, 1e6), **ro)
        P["throttle"] = declare(self, "throttle", -1.0, "f16 throttle 0..1; -1 = trim value",
                                float_range=(-1.0, 1.0), **ro)
        P["lpv_trim"] = declare(self, "lpv_trim", "f16", "trim elevator of the f16_paper_lpv "
                                "plant", choices=LPV_TRIMS, **ro)
        P["mach_rate"] = declare(self, "mach_rate", 0.0, "f16_paper_lpv: prescribed dMach/dt, "
                                 "1/s", float_range=(-1.0, 1.0), **ro)
        P["climb_rate"] = declare(self, "climb_rate", 0.0, "f16_paper_lpv: prescribed dh/dt, "
                                  "m/s", float_range=(-500.0, 500.0), **ro)
        P["publish_clock"] = declare(self, "publish_clock", True, "publish /clock", **ro)
        P["lockstep_autostart"] = declare(self, "lockstep_autostart", True, "lockstep: publish "
                                          "the first sample once subscribers are matched", **ro)
        P["lockstep_min_subscribers"] = declare(self, "lockstep_min_subscribers", 1,
                                                "lockstep autostart: subscribers needed on "
                                                "the pitch-rate and measurement topics "
                                                "together", int_range=(0, 100), **ro)
        P["lockstep_start_delay_s"] = declare(self, "lockstep_start_delay_s", 0.5,
                                              "lockstep autostart: wait after matching, s",
                                              float_range=(0.0, 60.0), **ro)
        P["max_steps"] = declare(self, "max_steps", 0, "stop after this many steps (0 = never)",
                                 int_range=(0, 2**62))
        for key, default in (("pitch_rate_topic", "/flight/pitch_rate"),
                             ("state_topic", "/flight/state"),
                             ("measurement_topic", "/flight/measurement"),
                             ("elevator_cmd_topic", "/control/elevator_cmd"),
                             ("throttle_cmd_topic", "/control/throttle_cmd")):
            P[key] = declare(self, key, default, f"topic name ({key[:-6]})", **ro)
        pub_qos, sub_qos = declare_qos(self, P)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        if self.get_parameter("use_sim_time").value:
            raise ValueError("plant_node publishes /clock itself: use_sim_time must be false")

        dt_ns = round(1e9 / P["rate_hz"])
        try:
            file_opts = {} if P["model"] != "lpv_file" else dict(
                model_file=P["model_file"], control_input=P["control_input"],
                measured_output=P["measured_output"],
                scheduling_values=parse_value_items(P["scheduling_values"],
                                                    "scheduling_values"),
                scheduling_rates=parse_value_items(P["scheduling_rates"], "scheduling_rates"),
                uncertainty_values=parse_value_items(P["uncertainty_values"],
                                                     "uncertainty_values"))
            cfg = PlantConfig(model=P["model"], mach=P["mach"], altitude_m=P["altitude_m"],
                              xcg=P["xcg"], dt=dt_ns / 1e9, noise_std=P["noise_std"],
                              seed=P["seed"], sensor_corner=P["sensor_corner"],
                              throttle=None if P["throttle"] < 0 else P["throttle"],
                              lpv_trim=P["lpv_trim"], mach_rate=P["mach_rate"],
                              climb_rate=P["climb_rate"], **file_opts)
            self.sim = PlantSim(cfg)
            first = self.sim.output()
            lf = getattr(self.sim, "lpv", None)
            topics, _, unused = resolve_topics(tuple(first.scheduling), P["scheduling_topics"],
                                               self.sim.model_meta, P["model_file"] or P["model"],
                                               None if lf is None else lf.units)
        except LPVError as exc:
            self.get_logger().error(f"plant not started: {exc}")
            raise
        except ValueError as exc:
            self.get_logger().error(f"plant not started: {exc}")
            raise ParameterValueError(str(exc)) from None
        if unused:
            self.get_logger().warn(f"scheduling_topics: {unused} are not scheduling parameters "
                                   f"of the plant {list(topics)}: ignored")
        if lf is not None and P["model"] == "lpv_file":
            self.get_logger().info(f"model file {P['model_file']}: scheduling "
                                   f"{ {n: (lf.units[n], topics[n]) for n in topics} } (units, "
                                   f"topic), input {cfg.control_input!r}, measured "
                                   f"{cfg.measured_output!r}, uncertainty {lf.uncertainty or 0}")
        self._lock = threading.Lock()
        self.command = self.sim.trim_elevator
        self.throttle_cmd = None           # None: keep the plant's throttle
        self.started = P["mode"] == "realtime"
        self.counters = {"steps": 0, "commands": 0, "ignored_commands": 0,
                         "rejected_commands": 0, "command_deadline_missed": 0,
                         "command_liveliness_lost": 0, "throttle_commands": 0,
                         "rejected_throttle_commands": 0}
        self.command_event = ""       # last DDS event on the command topic, cleared by a command
        self.scheduling_topics = topics
        self._sched_pubs = {n: self.create_publisher(Float64, t, pub_qos)
                            for n, t in topics.items()}
        self._pubs = {"pitch_rate": self.create_publisher(Float64, P["pitch_rate_topic"],
                                                          pub_qos)}
        self._state_pub = self.create_publisher(Float64MultiArray, P["state_topic"], pub_qos)
        self._measurement_pub = self.create_publisher(
            Float64MultiArray, P["measurement_topic"], pub_qos) if P["measurement_topic"] \
            else None
        self._clock_pub = self.create_publisher(Clock, "/clock", pub_qos) \
            if P["publish_clock"] else None
        self._sub = self.create_subscription(
            Float64, P["elevator_cmd_topic"], self._on_cmd, sub_qos,
            callback_group=MutuallyExclusiveCallbackGroup(),
            event_callbacks=SubscriptionEventCallbacks(deadline=self._on_cmd_deadline,
                                                       liveliness=self._on_cmd_liveliness))
        # the throttle is an outer-loop command: the node's reliability and depth, no
        # deadline or liveliness lease requested (its staleness is not monitored)
        self._throttle_sub = self.create_subscription(
            Float64, P["throttle_cmd_topic"], self._on_throttle,
            data_qos(P["qos_reliability"], depth=P["qos_depth"]),
            callback_group=MutuallyExclusiveCallbackGroup())
        self._step_srv = self.create_service(Trigger, "~/step", self._on_step_srv)
        self._start_srv = self.create_service(Trigger, "~/start", self._on_start_srv)
        self._diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self._diag_timer = self.create_timer(1.0, self.publish_diagnostics)
        self._matched_since = None
        if P["mode"] == "realtime":
            self.publish_output(self.sim.output())
            self._timer = self.create_timer(dt_ns / 1e9, self._on_timer)
        elif P["lockstep_autostart"]:
            self._timer = self.create_timer(0.05, self._autostart_check)
        else:
            self._timer = None
        self.get_logger().info(f"plant {cfg.model} at M {cfg.mach} / {cfg.altitude_m} m, "
                               f"{P['rate_hz']} Hz, {P['mode']}; trim elevator "
                               f"{self.sim.trim_elevator:.6f} rad")

    def _on_set_parameters(self, params):
        res = check_choices(params, {"model": MODELS, "mode": MODES, "lpv_trim": LPV_TRIMS,
                                     "qos_reliability": RELIABILITIES})
        if res.successful:
            for prm in params:
                if prm.name in self.p:
                    self.p[prm.name] = prm.value
        return res

    # ------------------------------------------------------------ publishing
    def publish_output(self, out):
        if self._clock_pub is not None:
            c = Clock()
            c.clock.sec, c.clock.nanosec = divmod(out.t_ns, 1_000_000_000)
            self._clock_pub.publish(c)
        for name, value in out.scheduling.items():
            self._sched_pubs[name].publish(Float64(data=float(value)))
        arr = Float64MultiArray()
        arr.layout.dim = [MultiArrayDimension(label=",".join(STATE_LAYOUT),
                                              size=len(STATE_LAYOUT), stride=len(STATE_LAYOUT))]
        arr.data = [float(v) for v in out.state]
        self._state_pub.publish(arr)
        if self._measurement_pub is not None:
            names = list(out.scheduling) + ["pitch_rate"]
            meas = Float64MultiArray()
            meas.layout.dim = [MultiArrayDimension(label=",".join(names), size=len(names),
                                                   stride=len(names))]
            meas.data = [float(v) for v in out.scheduling.values()] + [float(out.pitch_rate)]
            self._measurement_pub.publish(meas)
        self._pubs["pitch_rate"].publish(Float64(data=out.pitch_rate))

    def _advance(self):
        """One plant step with the current command (caller holds the lock)."""
        if self.p["max_steps"] and self.counters["steps"] >= self.p["max_steps"]:
            return False
        try:
            out = self.sim.step(self.command, self.throttle_cmd)
        except (LPVError, ValueError, ArithmeticError) as exc:
            self.get_logger().error(f"plant step failed: {exc}", throttle_duration_sec=1.0)
            return False
        self.counters["steps"] += 1
        self.publish_output(out)
        return True

    # ------------------------------------------------------------ callbacks
    def _on_cmd_deadline(self, info):
        with self._lock:
            self.counters["command_deadline_missed"] += 1
            self.command_event = (f"no command within the DDS deadline "
                                  f"{self.p['qos_deadline_s']} s: holding {self.command}")
        self.get_logger().warn(self.command_event, throttle_duration_sec=1.0)

    def _on_cmd_liveliness(self, info):
        if info.alive_count == 0 and info.not_alive_count_change > 0:
            with self._lock:
                self.counters["command_liveliness_lost"] += 1
                self.command_event = f"command publisher liveliness lost: holding {self.command}"
            self.get_logger().error(self.command_event)

    def _on_cmd(self, msg):
        with self._lock:
            value = float(msg.data)
            self.counters["commands"] += 1
            self.command_event = ""
            if not math.isfinite(value):
                self.counters["rejected_commands"] += 1
                self.get_logger().warn(f"rejected non-finite elevator command {value!r}; "
                                       f"holding {self.command}", throttle_duration_sec=1.0)
            else:
                self.command = value
            if self.p["mode"] == "lockstep":
                if not self.started:
                    self.counters["ignored_commands"] += 1
                    return
                self._advance()

    def _on_throttle(self, msg):
        with self._lock:
            value = float(msg.data)
            self.counters["throttle_commands"] += 1
            if not 0.0 <= value <= 1.0:          # also rejects NaN
                self.counters["rejected_throttle_commands"] += 1
                self.get_logger().warn(f"rejected throttle command {value!r} (valid: 0..1); "
                                       f"holding {self.throttle_cmd}", throttle_duration_sec=1.0)
            else:
                self.throttle_cmd = value

    def _on_timer(self):
        with self._lock:
            self._advance()

    def start(self):
        """Lockstep: publish the first sample (idempotent)."""
        with self._lock:
            if self.started:
                return False
            self.started = True
            self.publish_output(self.sim.output())
            return True

    def _autostart_check(self):
        n = self._pubs["pitch_rate"].get_subscription_count()
        if self._measurement_pub is not None:       # a reader of either carries the sample
            n += self._measurement_pub.get_subscription_count()
        m = self._sub.get_publisher_count() if hasattr(self._sub, "get_publisher_count") else \
            self.count_publishers(self.p["elevator_cmd_topic"])
        ok = n >= self.p["lockstep_min_subscribers"] and m >= 1
        now = time.monotonic()
        if not ok:
            self._matched_since = None
            return
        if self._matched_since is None:
            self._matched_since = now
        if now - self._matched_since >= self.p["lockstep_start_delay_s"]:
            self.destroy_timer(self._timer)
            self._timer = None
            if self.start():
                self.get_logger().info(f"lockstep started ({n} pitch-rate and measurement "
                                       f"subscribers)")

    def _on_step_srv(self, request, response):
        if self.p["mode"] != "lockstep":
            response.success, response.message = False, "step service works in lockstep mode"
            return response
        if not self.started:
            self.start()
            response.success, response.message = True, "started (published k=0)"
            return response
        with self._lock:
            response.success = self._advance()
            response.message = f"k={self.sim.k}"
        return response

    def _on_start_srv(self, request, response):
        response.success = self.start()
        response.message = "started" if response.success else "already started"
        return response

    def publish_diagnostics(self):
        st = DiagnosticStatus(name=f"{self.get_name()}: plant {self.p['model']}",
                              hardware_id=self.get_fully_qualified_name(),
                              level=DiagnosticStatus.OK)
        with self._lock:
            out = self.sim.output()
            st.message = f"{self.p['mode']}, k={out.k}, t={out.t:.3f} s"
            rejected = self.counters["rejected_commands"] + \
                self.counters["rejected_throttle_commands"]
            if rejected:
                st.level = DiagnosticStatus.WARN
                st.message += f", {rejected} rejected commands"
            if self.command_event:
                st.level = DiagnosticStatus.WARN
                st.message += f", {self.command_event}"
            st.values = [kv("mode", self.p["mode"]), kv("started", self.started),
                         kv("sim_time_s", repr(out.t)), kv("mach", repr(out.mach)),
                         kv("altitude_m", repr(out.altitude_m)),
                         *[kv(f"{n}_si", repr(v)) for n, v in out.scheduling.items()],
                         kv("throttle", repr(out.state[-1]))] + \
                        [kv(k, v) for k, v in self.counters.items()]
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status = [st]
        self._diag_pub.publish(arr)


def main(args=None):
    """Entry point (``ros2 run`` and the console script)."""
    return run_node(PlantNode, args)


if __name__ == "__main__":
    import sys

    sys.exit(main())
