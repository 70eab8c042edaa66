"""``loop_probe``: the closed loop as seen from one host, as raw events in a text file.

Subscribes (callbacks with message info: DDS source and reception timestamps,
integer ns of ``CLOCK_REALTIME`` of the writing and the receiving host)
``/flight/pitch_rate``, ``/control/elevator_cmd``, the scheduler's
``input_stamp_topic`` (std_msgs/Header: stamp = source time of the pitch-rate
sample a command was computed from) and ``/diagnostics`` (parameter ``record``:
a subset), and appends one line per message to ``out_file`` (flushed every
0.2 s)::

    q <source_ns> <received_ns> <value>
    e <source_ns> <received_ns> <value>
    s <stamp_ns> <received_ns>
    d <received_ns> <level> <json [name, message, {key: value}]>

On the plant's host, ``s`` lines give the loop latency of every plant sample
(``received - stamp``) and the samples that never produced a command. The
flight topics use ``qos_reliability`` (best effort, as the plant's command
subscription in a distributed run); diagnostics are reliable.
"""

from __future__ import annotations

import json

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from std_msgs.msg import Float64, Header

from lpv_ros.ros_common import RELIABILITIES, data_qos, declare, run_node, time_to_ns

RECORD = ("pitch_rate", "elevator_cmd", "input_stamp", "diagnostics")


class LoopProbe(Node):
    """Event recorder (see module docstring)."""

    def __init__(self, node_name="loop_probe", **kwargs):
        super().__init__(node_name, **kwargs)
        ro = dict(read_only=True)
        out = declare(self, "out_file", "", "event file (appended)", **ro)
        rel = declare(self, "qos_reliability", "best_effort", "flight-topic subscriptions",
                      choices=RELIABILITIES, **ro)
        stamp = declare(self, "input_stamp_topic", "/control/input_stamp",
                        "the scheduler's input stamp topic", **ro)
        topics = declare(self, "record", list(RECORD), "what to record", **ro)
        bad = set(topics) - set(RECORD)
        if bad:
            raise ValueError(f"loop_probe: record {sorted(bad)} not in {list(RECORD)}")
        if not out:
            raise ValueError("loop_probe: parameter out_file is required")
        self._f = open(out, "a", buffering=1 << 16)
        qos = data_qos(rel)
        if "pitch_rate" in topics:
            self.create_subscription(Float64, "/flight/pitch_rate",
                                     lambda m, i: self._float("q", m, i), qos)
        if "elevator_cmd" in topics:
            self.create_subscription(Float64, "/control/elevator_cmd",
                                     lambda m, i: self._float("e", m, i), qos)
        if "input_stamp" in topics:
            self.create_subscription(Header, stamp, self._stamp, qos)
        if "diagnostics" in topics:
            self.create_subscription(DiagnosticArray, "/diagnostics", self._diag, 50)
        self.create_timer(0.2, self._f.flush)

    def _float(self, tag, msg, info):
        self._f.write(f"{tag} {info['source_timestamp']} {info['received_timestamp']} "
                      f"{float(msg.data)!r}\n")

    def _stamp(self, msg, info):
        self._f.write(f"s {time_to_ns(msg.stamp)} {info['received_timestamp']}\n")

    def _diag(self, msg, info):
        for st in msg.status:
            level = int.from_bytes(st.level, "little") if isinstance(st.level, bytes) \
                else int(st.level)
            rec = [st.name, st.message, {v.key: v.value for v in st.values}]
            self._f.write(f"d {info['received_timestamp']} {level} {json.dumps(rec)}\n")

    def destroy_node(self):
        self._f.close()
        return super().destroy_node()


def main(args=None):
    """Entry point (``python -m sim_nodes.loop_probe --ros-args -p out_file:=...``)."""
    return run_node(LoopProbe, args)


if __name__ == "__main__":
    import sys

    sys.exit(main())
