"""``pilot_node``: pitch-rate command profiles on ``/pilot/pitch_rate_cmd`` [rad/s].

The profile math is :mod:`sim_nodes.profiles` (ROS-free). Modes:

``timer``  publish at ``rate_hz`` with ``t`` = node-clock time since the first
           tick (sim time when ``use_sim_time`` is true).
``clock``  publish once per ``/clock`` message with ``t`` = that clock time
           (lockstep simulation: one command per plant sample, deterministic).

A periodic multisine is also described on ``excitation_topic``
(``/pilot/excitation``, std_msgs/String, one ``lpv-excitation/1`` JSON object,
transient-local so late subscribers and bag recorders get it), published
when the profile starts: period, frequencies and amplitude travel with a
recorded flight (docs/validation.md).
"""

from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64, String

from lpv_ros.ros_common import (RELIABILITIES, check_choices, declare, declare_qos, kv,
                                run_node, time_to_ns)
from sim_nodes.profiles import KINDS, make_profile

MODES = ("timer", "clock")


class PilotNode(Node):
    """Publishes a pitch-rate command profile (see module docstring)."""

    def __init__(self, node_name="pilot_node", **kwargs):
        super().__init__(node_name, **kwargs)
        P = self.p = {}
        ro = dict(read_only=True)
        P["profile"] = declare(self, "profile", "step", "command profile", choices=KINDS, **ro)
        P["amplitude"] = declare(self, "amplitude", 0.1, "amplitude, rad/s",
                                 float_range=(-2.0, 2.0), **ro)
        P["start_s"] = declare(self, "start_s", 1.0, "profile start time, s",
                               float_range=(0.0, 1e6), **ro)
        P["width_s"] = declare(self, "width_s", 1.0, "doublet half period / ramp rise time / "
                               "multisine duration, s", float_range=(1e-3, 1e6), **ro)
        P["frequencies_hz"] = declare(self, "frequencies_hz", [0.2, 0.5, 1.0, 2.0],
                                      "multisine frequencies, Hz",
                                      float_range=(1e-3, 1e3), **ro)
        P["csv_file"] = declare(self, "csv_file", "", "csv profile: file with 't, value' rows",
                                **ro)
        P["mode"] = declare(self, "mode", "timer", "timer or clock", choices=MODES, **ro)
        P["rate_hz"] = declare(self, "rate_hz", 100.0, "timer mode publish rate, Hz",
                               float_range=(0.1, 10000.0), **ro)
        P["topic"] = declare(self, "topic", "/pilot/pitch_rate_cmd", "output topic", **ro)
        P["excitation_topic"] = declare(self, "excitation_topic", "/pilot/excitation",
                                        "lpv-excitation/1 description of a periodic multisine "
                                        "(std_msgs/String JSON, transient local)", **ro)
        pub_qos, sub_qos = declare_qos(self, P)
        self.add_on_set_parameters_callback(
            lambda params: check_choices(params, {"profile": KINDS, "mode": MODES,
                                                  "qos_reliability": RELIABILITIES}))
        self.profile = make_profile(P["profile"], P["amplitude"], P["start_s"], P["width_s"],
                                    tuple(P["frequencies_hz"]), P["csv_file"])
        self.published = 0
        self._t0 = None
        self._pub = self.create_publisher(Float64, P["topic"], pub_qos)
        self.excitation = self.profile.excitation(P["topic"])
        self._exc_pub, self.excitation_sent = None, False
        if self.excitation is not None:
            latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                 durability=DurabilityPolicy.TRANSIENT_LOCAL)
            self._exc_pub = self.create_publisher(String, P["excitation_topic"], latched)
        if P["mode"] == "clock":
            self._sub = self.create_subscription(Clock, "/clock", self._on_clock, sub_qos,
                                                 callback_group=MutuallyExclusiveCallbackGroup())
        else:
            self._timer = self.create_timer(1.0 / P["rate_hz"], self._on_timer)
        self._diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self._diag_timer = self.create_timer(1.0, self.publish_diagnostics)

    def _publish(self, t):
        if self._exc_pub is not None and not self.excitation_sent and \
                t >= self.excitation.start_s:
            self._exc_pub.publish(String(data=self.excitation.to_json()))
            self.excitation_sent = True          # once, when the excitation starts
        self._pub.publish(Float64(data=float(self.profile(t))))
        self.published += 1
        self.last_t = t

    def _on_clock(self, msg):
        self._publish(time_to_ns(msg.clock) / 1e9)

    def _on_timer(self):
        now = self.get_clock().now().nanoseconds
        if self._t0 is None:
            self._t0 = now
        self._publish((now - self._t0) / 1e9)

    def publish_diagnostics(self):
        st = DiagnosticStatus(name=f"{self.get_name()}: pilot {self.p['profile']}",
                              hardware_id=self.get_fully_qualified_name(),
                              level=DiagnosticStatus.OK, message=self.p["mode"])
        st.values = [kv("profile", self.p["profile"]), kv("published", self.published)]
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status = [st]
        self._diag_pub.publish(arr)


def main(args=None):
    """Entry point (``ros2 run`` and the console script)."""
    return run_node(PilotNode, args)


if __name__ == "__main__":
    import sys

    sys.exit(main())
