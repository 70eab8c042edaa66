"""``autopilot_node``: the outer loop of :mod:`sim_nodes.autopilot` on ROS topics.

Subscribes ``/flight/state`` (std_msgs/Float64MultiArray, labelled layout
:data:`sim_nodes.plant_sim.STATE_LAYOUT`); for every message publishes the
throttle command on ``/control/throttle_cmd`` [0..1] (to ``plant_node``) and
then the pitch-rate command on ``/pilot/pitch_rate_cmd`` [rad/s] (to
``scheduler_node``, in place of ``pilot_node``), computed from that
measurement: one command pair per plant sample, so a lockstep simulation stays
deterministic. Times count from the first message (engagement).

A state sample it cannot use (non-finite value, missing label) is rejected,
counted and WARNed, and the previous commands are published again (the loop
keeps running). ``/diagnostics`` (1 Hz): references, errors, commands and
counters; WARN for rejected samples or commands at their limits in the period.
Parameters: docs/nodes.md.
"""

from __future__ import annotations

import math

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from std_msgs.msg import Float64, Float64MultiArray

from lpv_ros.ros_common import DATA_QOS, declare, kv, run_node
from sim_nodes.autopilot import (Autopilot, AutopilotGains, ClimbProfile, DoubletTrain,
                                 state_inputs)

from lpv_design.units import FT

#: parameter -> (default, description, range); the profile, gains and doublets
PARAMETERS = {
    # profile (sim_nodes.autopilot.ClimbProfile)
    "mach0": (0.45, "profile start Mach", (0.05, 3.0)),
    "altitude0_m": (6000 * FT, "profile start altitude, m", (-500.0, 30000.0)),
    "mach1": (0.75, "profile end Mach", (0.05, 3.0)),
    "altitude1_m": (22000 * FT, "profile end altitude, m", (-500.0, 30000.0)),
    "start_s": (5.0, "transition start after engagement, s", (0.0, 1e6)),
    "duration_s": (125.0, "transition duration, s", (0.1, 1e6)),
    "blend_s": (15.0, "raised-cosine rate ramps at both ends, s (<= duration_s / 2)",
                (0.0, 1e6)),
    # gains (AutopilotGains)
    "altitude_gain": (0.1, "k_h: climb-rate correction per altitude error, 1/s", (0.0, 10.0)),
    "flight_path_gain": (0.6, "k_gamma: pitch-rate command per flight-path error, 1/s",
                         (0.0, 20.0)),
    "flight_path_damping": (0.5, "k_d: pitch-rate command per flight-path rate, s",
                            (0.0, 20.0)),
    "gamma_rate_filter_s": (0.2, "flight-path rate filter time constant, s", (0.001, 10.0)),
    "climb_rate_correction_limit_m_s": (10.0, "c_max: limit of the altitude loop's climb-rate "
                                        "correction, m/s", (0.01, 500.0)),
    "flight_path_limit_rad": (math.radians(30.0), "flight-path command limit, rad",
                              (0.01, 1.5)),
    "pitch_rate_limit_rad_s": (math.radians(5.0), "outer-loop pitch-rate command limit, rad/s",
                               (0.001, 2.0)),
    "mach_kp": (15.0, "throttle per Mach error", (0.0, 1000.0)),
    "mach_ki": (1.0, "throttle per (Mach error x s)", (0.0, 1000.0)),
    "energy_feedforward": (1.4, "k_e: throttle per unit of (climb angle + acceleration / g)",
                           (0.0, 100.0)),
    "throttle_min": (0.0, "throttle command lower limit", (0.0, 1.0)),
    "throttle_max": (1.0, "throttle command upper limit", (0.0, 1.0)),
    "hold_fade_s": (1.0, "fade of the flight-path loop out before and back in after a "
                    "doublet, s (<= doublet_lead_s)", (0.0, 60.0)),
    "throttle_initial": (0.5, "throttle assumed at engagement when the state has none",
                         (0.0, 1.0)),
    # doublets (DoubletTrain)
    "doublet_amplitude_rad_s": (math.radians(2.0), "superimposed pitch-rate doublet amplitude "
                                "(0 = none), rad/s", (-1.0, 1.0)),
    "doublet_half_period_s": (3.0, "doublet half period, s", (0.01, 1e3)),
    "doublet_period_s": (12.0, "doublet repetition period, s", (0.02, 1e4)),
    "doublet_start_s": (21.0, "first doublet after engagement, s", (0.0, 1e6)),
    "doublet_lead_s": (2.5, "the flight-path loop fades out this long before each doublet, s",
                       (0.0, 60.0)),
}
INT_PARAMETERS = {"doublet_count": (8, "number of doublets", (0, 100000))}


def build_autopilot(p):
    """:class:`~sim_nodes.autopilot.Autopilot` from a parameter dict (names as
    :data:`PARAMETERS`, plus ``doublet_count`` and ``start_from_measurement``).

    Raises
    ------
    ValueError
        Inconsistent values (e.g. ``blend_s > duration_s / 2``, overlapping doublets,
        ``throttle_min >= throttle_max``); the message names the field.
    """
    profile = ClimbProfile(p["mach0"], p["altitude0_m"], p["mach1"], p["altitude1_m"],
                           p["start_s"], p["duration_s"], p["blend_s"])
    gains = AutopilotGains(
        altitude_gain=p["altitude_gain"], flight_path_gain=p["flight_path_gain"],
        flight_path_damping=p["flight_path_damping"],
        gamma_rate_filter_s=p["gamma_rate_filter_s"],
        climb_rate_correction_limit=p["climb_rate_correction_limit_m_s"],
        flight_path_limit=p["flight_path_limit_rad"],
        pitch_rate_limit=p["pitch_rate_limit_rad_s"], mach_kp=p["mach_kp"],
        mach_ki=p["mach_ki"], energy_feedforward=p["energy_feedforward"],
        throttle_min=p["throttle_min"], throttle_max=p["throttle_max"],
        hold_fade_s=p["hold_fade_s"])
    doublets = DoubletTrain(p["doublet_amplitude_rad_s"], p["doublet_half_period_s"],
                            p["doublet_period_s"], p["doublet_start_s"], p["doublet_count"],
                            p["doublet_lead_s"])
    return Autopilot(profile, gains, doublets, p["throttle_initial"],
                     p["start_from_measurement"])


class AutopilotNode(Node):
    """Outer-loop autopilot node (see module docstring)."""

    def __init__(self, node_name="autopilot_node", **kwargs):
        super().__init__(node_name, **kwargs)
        P = self.p = {}
        ro = dict(read_only=True)
        for name, (default, desc, rng) in PARAMETERS.items():
            P[name] = declare(self, name, float(default), desc, float_range=rng, **ro)
        for name, (default, desc, rng) in INT_PARAMETERS.items():
            P[name] = declare(self, name, int(default), desc, int_range=rng, **ro)
        P["start_from_measurement"] = declare(self, "start_from_measurement", False,
                                              "profile starts at the (Mach, altitude) "
                                              "measured at engagement", **ro)
        for key, default in (("state_topic", "/flight/state"),
                             ("pitch_rate_cmd_topic", "/pilot/pitch_rate_cmd"),
                             ("throttle_cmd_topic", "/control/throttle_cmd")):
            P[key] = declare(self, key, default, f"topic name ({key[:-6]})", **ro)
        try:
            self.autopilot = build_autopilot(P)
        except ValueError as exc:
            from lpv_design.errors import LPVError

            raise LPVError(f"autopilot parameters: {exc}") from None
        self.counters = {"samples": 0, "rejected_samples": 0, "pitch_limited_samples": 0,
                         "throttle_limited_samples": 0}
        self.last = None
        self._labels = None
        self._period_flags = set()
        self._q_pub = self.create_publisher(Float64, P["pitch_rate_cmd_topic"], DATA_QOS)
        self._thr_pub = self.create_publisher(Float64, P["throttle_cmd_topic"], DATA_QOS)
        self._sub = self.create_subscription(Float64MultiArray, P["state_topic"], self._on_state,
                                             DATA_QOS,
                                             callback_group=MutuallyExclusiveCallbackGroup())
        self._diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self._diag_timer = self.create_timer(1.0, self.publish_diagnostics)

    def _on_state(self, msg):
        if self._labels is None:
            label = msg.layout.dim[0].label if msg.layout.dim else ""
            self._labels = label.split(",") if label else None
        try:
            out = self.autopilot.step(*state_inputs(list(msg.data), self._labels))
        except ValueError as exc:
            self.counters["rejected_samples"] += 1
            self._period_flags.add("rejected state samples")
            self.get_logger().warn(f"rejected state sample: {exc}; holding the last commands",
                                   throttle_duration_sec=1.0)
            if self.last is not None:
                self._publish(self.last.throttle, self.last.pitch_rate_cmd)
            return
        self.counters["samples"] += 1
        if out.pitch_limited:
            self.counters["pitch_limited_samples"] += 1
            self._period_flags.add("flight-path loop at its pitch-rate limit")
        if out.throttle_limited:
            self.counters["throttle_limited_samples"] += 1
            self._period_flags.add("throttle at its limit")
        self.last = out
        self._publish(out.throttle, out.pitch_rate_cmd)

    def _publish(self, throttle, pitch_rate_cmd):
        # throttle first: in lockstep the plant steps on the elevator command that the
        # pitch-rate command triggers, and must have this sample's throttle by then
        self._thr_pub.publish(Float64(data=float(throttle)))
        self._q_pub.publish(Float64(data=float(pitch_rate_cmd)))

    def diagnostics_status(self):
        """The current ``DiagnosticStatus``."""
        st = DiagnosticStatus(name=f"{self.get_name()}: autopilot",
                              hardware_id=self.get_fully_qualified_name())
        o = self.last
        if o is None:
            st.level, st.message = DiagnosticStatus.WARN, "waiting for /flight/state"
        elif self._period_flags:
            st.level, st.message = DiagnosticStatus.WARN, "; ".join(sorted(self._period_flags))
        else:
            st.level, st.message = DiagnosticStatus.OK, "engaged"
        vals = [kv(k, v) for k, v in self.counters.items()]
        if o is not None:
            vals += [kv("time_since_engage_s", repr(o.t_profile)),
                     kv("mach_ref", repr(o.mach_ref)), kv("mach_error", repr(o.mach_error)),
                     kv("altitude_ref_m", repr(o.altitude_ref_m)),
                     kv("altitude_error_m", repr(o.altitude_error_m)),
                     kv("gamma_cmd_rad", repr(o.gamma_cmd)), kv("gamma_rad", repr(o.gamma)),
                     kv("pitch_rate_cmd_rad_s", repr(o.pitch_rate_cmd)),
                     kv("doublet_rad_s", repr(o.excitation)), kv("holding", o.holding),
                     kv("throttle_cmd", repr(o.throttle))]
        st.values = vals
        self._period_flags = set()
        return st

    def publish_diagnostics(self):
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status = [self.diagnostics_status()]
        self._diag_pub.publish(arr)


def main(args=None):
    """Entry point (``python -m sim_nodes.autopilot_node``)."""
    return run_node(AutopilotNode, args)


if __name__ == "__main__":
    import sys

    sys.exit(main())
