"""``validator_node``: live data-based model (in)validation (thin shell over
:class:`lpv_design.validation.live.LiveValidator`).

The hypothesis is the model file's: its uncertainty blocks' ``bound`` (or
``weights_file``), its noise spec or the model-free estimate, a frozen
model's operating point; a model file without a bound stops the node at
start-up with the reason. Subscribes ``/flight/mach``, ``/flight/altitude``,
``/flight/pitch_rate`` and ``/control/elevator_cmd`` (std_msgs/Float64;
names are parameters) and the pilot's ``/pilot/excitation`` (period and
lines of the multisine, used instead of ``period_s`` once received), keeps a
sliding window of ``window_s`` (samples paired by arrival order, sample
``k`` at ``k dt``: one command per measurement as in lockstep), and every
``evaluate_every_s`` (node clock; sim time with ``use_sim_time``) hands a
snapshot to the frequency-domain test **on a worker thread** (the executor
stays responsive; one evaluation at a time, a tick while one runs is
counted as skipped; the worker is a daemon thread, so Ctrl-C ends the node at
once, abandoning an evaluation in flight). A timer on the executor thread
publishes each finished verdict:

* ``/diagnostics`` (diagnostic_msgs/DiagnosticArray, 1 Hz and on every
  verdict): ``OK`` (gamma_max <= warn_level), ``WARN`` (near 1), ``ERROR``
  (invalidated), ``STALE`` (not evaluated: window filling, unsteady flight,
  weak excitation -- the message says which);
* ``/validation/gamma`` (std_msgs/Float64): gamma_max of each evaluation.

With ``record_dir`` set, evaluated windows are written as rosbag2 (MCAP)
directories ``<record_dir>/window_<n>_<LEVEL>`` for offline analysis
(``record``: ``always`` or ``on_error``).
"""

from __future__ import annotations

import math
import threading
from concurrent.futures import Future
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64, String

from lpv_design.errors import DataError, LPVError
from lpv_design.io import read_lft
from lpv_design.validation.data import uniform_signals, write_bag
from lpv_design.validation.excitation import from_json
from lpv_design.validation.live import LiveConfig, LiveValidator, SampleWindow
from lpv_ros.ros_common import DATA_QOS, check_choices, declare, kv, run_node

STRUCTURES = ("auto", "full", "structured")
NOISE_SOURCES = ("auto", "spec", "data")
RECORD = ("never", "always", "on_error")
_LEVEL = {"OK": DiagnosticStatus.OK, "WARN": DiagnosticStatus.WARN,
          "ERROR": DiagnosticStatus.ERROR, "STALE": DiagnosticStatus.STALE}


class ValidatorNode(Node):
    """Live validator (see module docstring)."""

    def __init__(self, node_name="validator_node", **kwargs):
        super().__init__(node_name, **kwargs)
        P = self.p = {}
        ro = dict(read_only=True)
        P["model_file"] = declare(self, "model_file", "", "lpv-lft/1 plant with uncertainty "
                                  "blocks (scheduling blocks frozen at the window means)", **ro)
        P["weights_file"] = declare(self, "weights_file", "", "lpv-weights/1 file (empty: the "
                                    "model file's block bounds)", **ro)
        P["model_output"] = declare(self, "model_output", "", "model output compared with the "
                                    "pitch rate (empty: the only one)", **ro)
        for role, topic in (("mach", "/flight/mach"), ("altitude", "/flight/altitude"),
                            ("pitch_rate", "/flight/pitch_rate"),
                            ("elevator_cmd", "/control/elevator_cmd")):
            P[f"{role}_topic"] = declare(self, f"{role}_topic", topic, f"{role} topic "
                                         "(std_msgs/Float64)", **ro)
        P["gamma_topic"] = declare(self, "gamma_topic", "/validation/gamma",
                                   "gamma_max output topic", **ro)
        P["excitation_topic"] = declare(self, "excitation_topic", "/pilot/excitation",
                                        "pilot's lpv-excitation/1 message (std_msgs/String)",
                                        **ro)
        P["dt"] = declare(self, "dt", 0.01, "sample time of the flight topics, s",
                          float_range=(1e-4, 10.0), **ro)
        P["window_s"] = declare(self, "window_s", 30.0, "sliding window, s",
                                float_range=(0.1, 3600.0), **ro)
        P["period_s"] = declare(self, "period_s", 5.0, "excitation (multisine) period until an "
                                "excitation message arrives, s; 0 = detect",
                                float_range=(0.0, 600.0), **ro)
        P["transient_periods"] = declare(self, "transient_periods", 1, "leading periods of the "
                                         "window discarded", int_range=(0, 100), **ro)
        P["evaluate_every_s"] = declare(self, "evaluate_every_s", 5.0, "evaluation interval "
                                        "(node clock), s", float_range=(0.01, 3600.0), **ro)
        P["mach_tol"] = declare(self, "mach_tol", 0.0, "steadiness: max |Mach - mean| (or - "
                                "operating point); 0 = the model file's tolerance, else 0.01",
                                float_range=(0.0, 1.0))
        P["altitude_tol"] = declare(self, "altitude_tol", 0.0, "steadiness: max |h - mean| (or "
                                    "- operating point), m; 0 = the model file's, else 30",
                                    float_range=(0.0, 1e5))
        P["min_input_rms"] = declare(self, "min_input_rms", 1e-4, "excitation: min RMS of the "
                                     "command deviation, rad", float_range=(0.0, 1.0))
        P["min_frequencies"] = declare(self, "min_frequencies", 5, "excitation: min excited "
                                       "bins", int_range=(1, 100000))
        P["noise_source"] = declare(self, "noise_source", "auto", "noise bound: sensor spec "
                                    "(model/weights file), model-free from the data, or auto",
                                    choices=NOISE_SOURCES)
        P["noise_gain"] = declare(self, "noise_gain", 1.0, "noise bound gain",
                                  float_range=(1e-6, 1e6))
        P["alpha"] = declare(self, "alpha", 1e-3, "noise coverage false-alarm probability",
                             float_range=(1e-12, 0.5))
        P["structure"] = declare(self, "structure", "auto", "uncertainty structure (auto: "
                                 "real blocks tested as real)", choices=STRUCTURES)
        P["warn_level"] = declare(self, "warn_level", 0.9, "WARN when gamma_max exceeds this",
                                  float_range=(1e-3, 1.0))
        P["record_dir"] = declare(self, "record_dir", "", "directory for window bags (empty: "
                                  "none)", **ro)
        P["record"] = declare(self, "record", "on_error", "which windows to record",
                              choices=RECORD)
        self.add_on_set_parameters_callback(self._on_set_parameters)

        if not P["model_file"]:
            raise LPVError("validator_node: parameter model_file is required")
        self.model_file = read_lft(P["model_file"])
        self.excitation = None            # the pilot's, once received
        self.window = SampleWindow(int(round(P["window_s"] / P["dt"])))
        self._validator()                 # fail early on a bad model/config
        self.counters = {"evaluations": 0, "skipped": 0, "recorded": 0}
        self.last = None                  # latest Verdict
        self._pending = None
        self._lock = threading.Lock()
        group = MutuallyExclusiveCallbackGroup()
        for role in ("mach", "altitude", "pitch_rate", "elevator_cmd"):
            self.create_subscription(Float64, P[f"{role}_topic"],
                                     lambda m, r=role: self.window.add(r, m.data), DATA_QOS,
                                     callback_group=group)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.create_subscription(String, P["excitation_topic"], self._on_excitation, latched,
                                 callback_group=group)
        self._gamma_pub = self.create_publisher(Float64, P["gamma_topic"], 10)
        self._diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self._eval_timer = self.create_timer(P["evaluate_every_s"], self._on_evaluate)
        self._poll_timer = self.create_timer(0.05, self._on_poll)
        self._diag_timer = self.create_timer(1.0, self.publish_diagnostics)

    # ------------------------------------------------------------ config
    def _validator(self):
        P = self.p
        cfg = LiveConfig(window_s=P["window_s"], dt=P["dt"], period_s=P["period_s"],
                         n_transient=P["transient_periods"], mach_tol=P["mach_tol"] or None,
                         altitude_tol=P["altitude_tol"] or None,
                         min_input_rms=P["min_input_rms"], min_frequencies=P["min_frequencies"],
                         noise_source=P["noise_source"], noise_gain=P["noise_gain"],
                         alpha=P["alpha"], structure=P["structure"],
                         warn_level=P["warn_level"])
        return LiveValidator(self.model_file, cfg, P["weights_file"] or None,
                             P["model_output"] or None)

    def _on_excitation(self, msg):
        try:
            self.excitation = from_json(msg.data, self.p["excitation_topic"])
        except DataError as exc:
            self.get_logger().warn(f"ignoring excitation message: {exc}")

    def _on_set_parameters(self, params):
        res = check_choices(params, {"structure": STRUCTURES, "record": RECORD,
                                     "noise_source": NOISE_SOURCES})
        if res.successful:
            for prm in params:
                if prm.name in self.p:
                    self.p[prm.name] = prm.value
        return res

    # ------------------------------------------------------------ evaluation
    def _on_evaluate(self):
        with self._lock:
            if self._pending is not None:
                self.counters["skipped"] += 1
                return
            snap = self.window.snapshot(self.p["dt"])
            validator = self._validator()
            self._pending = in_daemon_thread(validator.evaluate, snap, self.excitation)

    def _on_poll(self):
        with self._lock:
            fut = self._pending
            if fut is None or not fut.done():
                return
            self._pending = None
        try:
            verdict = fut.result()
        except Exception as exc:  # noqa: BLE001 - reported, node keeps running
            from lpv_design.validation.live import Verdict
            verdict = Verdict("STALE", f"evaluation error: {type(exc).__name__}: {exc}")
        self.last = verdict
        if verdict.evaluated:
            self.counters["evaluations"] += 1
            self._gamma_pub.publish(Float64(data=float(verdict.gamma_max)))
            self._maybe_record(verdict)
        log = self.get_logger()
        text = f"validation {verdict.level}: {verdict.message}"
        if verdict.level == "ERROR":
            log.error(text, throttle_duration_sec=1.0)
        else:
            log.info(text, throttle_duration_sec=1.0)
        self.publish_diagnostics()

    def _maybe_record(self, verdict):
        P = self.p
        if not P["record_dir"] or P["record"] == "never" or not verdict.window:
            return
        if P["record"] == "on_error" and verdict.level != "ERROR":
            return

        t, u, y, m, h = verdict.window
        n = self.counters["recorded"]
        path = Path(P["record_dir"]) / f"window_{n:04d}_{verdict.level}"
        try:
            Path(P["record_dir"]).mkdir(parents=True, exist_ok=True)
            write_bag(path, uniform_signals(t, mach=m, altitude=h, pitch_rate=y,
                                            elevator_cmd=u),
                      topics={"mach": P["mach_topic"], "altitude": P["altitude_topic"],
                              "pitch_rate": P["pitch_rate_topic"],
                              "elevator_cmd": P["elevator_cmd_topic"]})
            self.counters["recorded"] += 1
        except (OSError, LPVError, Exception) as exc:  # noqa: BLE001 - recording is optional
            self.get_logger().warn(f"could not record window to {path}: {exc}")

    # ------------------------------------------------------------ diagnostics
    def publish_diagnostics(self):
        v = self.last
        level = "STALE" if v is None else v.level
        msg = "no evaluation yet" if v is None else v.message
        st = DiagnosticStatus(name=f"{self.get_name()}: model validation",
                              hardware_id=self.get_fully_qualified_name(),
                              level=_LEVEL[level], message=msg)
        g = float("nan") if v is None else v.gamma_max
        st.values = [kv("verdict", level), kv("gamma_max", g if math.isfinite(g) else "nan"),
                     kv("invalidated", False if v is None else v.invalidated),
                     kv("n_frequencies", 0 if v is None else v.n_frequencies),
                     kv("schedule", {} if v is None else v.schedule),
                     kv("solve_time_s", 0.0 if v is None else round(v.solve_time_s, 4)),
                     kv("samples", min(self.window.counts().values())),
                     kv("evaluations", self.counters["evaluations"]),
                     kv("skipped", self.counters["skipped"]),
                     kv("model_file", self.p["model_file"]),
                     kv("excitation", "none received" if self.excitation is None else
                        f"{self.excitation.period_s:g} s, "
                        f"{len(self.excitation.frequencies_hz)} lines")]
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status = [st]
        self._diag_pub.publish(arr)



def in_daemon_thread(fn, *args):
    """Run ``fn(*args)`` on a new daemon thread; its :class:`~concurrent.futures.Future`.

    Unlike a ``ThreadPoolExecutor`` worker (joined at interpreter exit), a daemon
    thread does not hold up the process's exit: a node stopped during a long
    evaluation exits at once (an evaluation under load can outlast ``ros2 run``'s
    patience with Ctrl-C).
    """
    fut = Future()

    def run():
        try:
            fut.set_result(fn(*args))
        except BaseException as exc:  # noqa: BLE001 - handed to the caller via the future
            fut.set_exception(exc)

    threading.Thread(target=run, name="validator-evaluation", daemon=True).start()
    return fut


def main(args=None):
    """Entry point (``ros2 run`` and the console script)."""
    return run_node(ValidatorNode, args)


if __name__ == "__main__":
    import sys

    sys.exit(main())
