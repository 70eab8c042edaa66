"""``scheduler_node``: the gain-scheduled pitch-rate controller as a managed (lifecycle) node.

Thin shell over :class:`lpv_ros.runtime.ControllerRuntime` or, for an
``lpv-bank/1`` bank file, :class:`lpv_ros.bank_runtime.BankRuntime` (switched
patch controllers; see docs/nodes.md):

* *configure* loads and validates ``controller_file`` (a controller or a bank
  file, told apart by :func:`lpv_design.bank.is_bank_file`); a
  :class:`~lpv_design.errors.ModelFileError` is logged (its text) and the
  node stays *unconfigured*;
* *activate* starts the control timer at ``rate_hz`` (``trigger: timer``),
  steps once per new pitch-rate (feedback) sample with the latest other inputs
  (``trigger: feedback``, a plant on another host) or once per complete set of
  fresh inputs (``trigger: inputs``, used in
  lockstep simulation);
* subscribes one topic per scheduling block of the controller file (SI
  values, std_msgs/Float64; the topic of block ``NAME`` from the
  ``scheduling_topics`` item ``NAME=TOPIC``, else the file's
  ``meta.scheduling.NAME.topic``, else ``/flight/NAME``:
  :mod:`lpv_ros.scheduling_topics`; converted into the block's units by the
  runtime, a unit without a known conversion fails configure), plus
  ``/flight/pitch_rate`` [rad/s] and ``/pilot/pitch_rate_cmd`` [rad/s]; or, with
  ``measurement_topic`` set, one std_msgs/Float64MultiArray per sample carrying the
  scheduling values and the pitch rate by name (``layout.dim[0].label``, as
  plant_node's ``/flight/measurement``) in place of those topics: one message and one
  callback per sample instead of one per value;
  publishes ``/control/elevator_cmd`` [rad] = trim + controller output;
* fail-safes: stale input (any topic silent for ``stale_timeout_s``) -> hold
  trim + diagnostic ERROR, bumpless resume; NaN/inf sample -> rejected,
  counted, WARN; scheduling values outside the envelope -> clamped, WARN;
* hot reload: set ``controller_file`` (validated in the set-parameters
  callback: a bad file is rejected with the ModelFileError text and the old
  controller keeps running) or call ``~/reload`` (std_srvs/Trigger) to
  re-read the file; the swap is atomic and bumpless (also between a
  controller and a bank); a file with other scheduling blocks (names or
  units) than the configured one is refused (cleanup and configure again);
* QoS (``qos_*``, read-only): reliability and depth of the input subscriptions,
  DDS deadline and liveliness lease; a missed deadline or a lost publisher makes
  that input stale at once (docs/nodes.md "QoS across hosts");
  ``input_stamp_topic`` publishes the DDS source time of the pitch-rate sample
  behind every output (loop latency at the plant);
* ``/diagnostics`` (diagnostic_msgs/DiagnosticArray) every
  ``diagnostics_period_s`` with state and counters (banks: ``active_patch``,
  ``patch_switches``), per scheduling block ``NAME`` (value in the block's
  units), ``NAME_units``, ``NAME_topic``, ``NAME_rate_per_s`` (filtered rate).
"""

from __future__ import annotations

import math
import threading

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.msg import SetParametersResult
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.lifecycle import Node, TransitionCallbackReturn
from rclpy.parameter import Parameter
from std_msgs.msg import Float64, Float64MultiArray, Header
from std_srvs.srv import Trigger

from lpv_design.errors import LPVError, ModelFileError
from lpv_ros.ros_common import (RELIABILITIES, check_choices, declare, declare_qos, kv,
                                run_node)
from lpv_ros.bank_runtime import BankRuntime, continue_from, make_runtime
from lpv_ros.rate_monitor import RateMonitor, block_units, runtime_rate_bounds
from lpv_ros.runtime import DISCRETISATIONS, Limits
from lpv_ros.scheduling_topics import resolve_topics

#: the controller's feedback and command inputs (the scheduling inputs come from its file)
SIGNAL_KEYS = ("pitch_rate", "pitch_rate_cmd")
TRIGGERS = ("timer", "inputs", "feedback")
#: counters kept per input (``rejected_<input>`` ...)
PER_INPUT_COUNTERS = ("rejected", "deadline_missed", "liveliness_lost")


def runtime_meta(rt):
    """``meta`` of a runtime's file (a bank: the bank's, else its first patch's)."""
    bank = getattr(rt, "bank", None)
    if bank is None:
        return rt.ctrl.lft_file.meta
    return bank.meta if "scheduling" in bank.meta else bank.patches[0].meta


class SchedulerNode(Node):
    """Managed node running the scheduled controller (see module docstring)."""

    def __init__(self, node_name="scheduler_node", **kwargs):
        super().__init__(node_name, **kwargs)
        self.p = {}
        P = self.p
        P["controller_file"] = declare(self, "controller_file", "",
                                       "lpv-lft/1 controller file (kind: controller) or "
                                       "lpv-bank/1 bank of patch controllers; setting it while "
                                       "configured hot-reloads (validated first)")
        P["rate_hz"] = declare(self, "rate_hz", 100.0, "control rate, Hz (controller dt = "
                               "1/rate_hz)", read_only=True, float_range=(1.0, 2000.0))
        P["trigger"] = declare(self, "trigger", "timer", "'timer': sample at rate_hz; "
                               "'inputs': sample once every input has a new message "
                               "(lockstep); 'feedback': sample once per pitch-rate message "
                               "(latest other inputs)", read_only=True, choices=TRIGGERS)
        P["stale_timeout_s"] = declare(self, "stale_timeout_s", 0.1, "an input silent for "
                                       "longer is stale -> hold-trim fail-safe, s",
                                       float_range=(0.001, 60.0))
        P["elevator_limit_rad"] = declare(self, "elevator_limit_rad", math.radians(25.0),
                                          "magnitude limit of the total elevator command, rad",
                                          float_range=(1e-3, 1.0))
        P["elevator_rate_limit_rad_s"] = declare(self, "elevator_rate_limit_rad_s",
                                                 math.radians(60.0), "rate limit of the "
                                                 "elevator command, rad/s",
                                                 float_range=(1e-3, 100.0))
        P["theta_tolerance"] = declare(self, "theta_tolerance", 0.0, "reuse the frozen "
                                       "discretisation while |theta change| <= this "
                                       "(normalised); 0 = exact", float_range=(0.0, 0.5))
        P["antiwindup"] = declare(self, "antiwindup", True, "condition the controller state "
                                  "on the limited output (observer anti-windup)")
        P["discretisation"] = declare(self, "discretisation", "auto", "'auto': precomputed "
                                      "discrete LFT (fast path) when its load-time accuracy "
                                      "check passes, else exact zero-order hold per theta; "
                                      "'exact': always the exact hold", read_only=True,
                                      choices=DISCRETISATIONS)
        P["autostart"] = declare(self, "autostart", False, "configure and activate at start "
                                 "(for ros2 run without a lifecycle manager)", read_only=True)
        P["diagnostics_period_s"] = declare(self, "diagnostics_period_s", 1.0, "period of "
                                            "/diagnostics, s", read_only=True,
                                            float_range=(0.01, 60.0))
        P["scheduling_topics"] = declare(
            self, "scheduling_topics", Parameter.Type.STRING_ARRAY, "NAME=TOPIC per "
            "scheduling block of the controller (SI values); a block not listed uses the "
            "file's meta.scheduling.NAME.topic, else /flight/NAME", read_only=True) or []
        for key, default in (("pitch_rate_topic", "/flight/pitch_rate"),
                             ("pitch_rate_cmd_topic", "/pilot/pitch_rate_cmd"),
                             ("elevator_cmd_topic", "/control/elevator_cmd")):
            P[key] = declare(self, key, default, f"topic name ({key[:-6]})", read_only=True)
        P["rate_filter_s"] = declare(self, "rate_filter_s", 1.0, "time constant of the "
                                     "filtered scheduling-rate estimates checked against "
                                     "the controller's meta.rate_bounds, s", read_only=True,
                                     float_range=(0.01, 100.0))
        P["measurement_topic"] = declare(self, "measurement_topic", "", "std_msgs/"
                                         "Float64MultiArray with every scheduling value and "
                                         "pitch_rate (SI) named in layout.dim[0].label (comma "
                                         "separated), e.g. plant_node's /flight/measurement; "
                                         "replaces the scheduling and pitch-rate topics; "
                                         "empty = one Float64 topic per value", read_only=True)
        P["input_stamp_topic"] = declare(self, "input_stamp_topic", "", "std_msgs/Header per "
                                         "output sample, stamp = DDS source time of the "
                                         "pitch-rate sample it used (loop latency at the "
                                         "plant); empty = none", read_only=True)
        self._pub_qos, self._sub_qos = declare_qos(self, P)
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self._lock = threading.RLock()
        self.runtime = None
        self.rates = None             # RateMonitor of the configured controller
        self.state_label = "unconfigured"
        self.last_error = ""
        self._subs = []
        self._pub = None
        self._timer = None
        self.counters = {"samples": 0, "failsafe_samples": 0, "stale_events": 0,
                         "clamped_samples": 0, "limited_samples": 0, "reloads": 0,
                         "reload_failures": 0, "runtime_errors": 0, "rejected_measurement": 0}
        self._set_inputs((), {}, {})
        self._dds_stale = {}                           # key -> DDS event (deadline/liveliness)
        self._stamp_pub = None
        self.failsafe = True          # no data yet
        self._first_sample = True
        self.last_result = None
        self._period_flags = set()    # WARN reasons since the last diagnostics message
        self._diag_pub = self.create_publisher(
            DiagnosticArray, "/diagnostics", 10,
            event_callbacks=PublisherEventCallbacks(use_default_callbacks=False))
        self._diag_timer = self.create_timer(P["diagnostics_period_s"], self.publish_diagnostics)
        self._reload_srv = self.create_service(Trigger, "~/reload", self._on_reload)
        self._guard_change_state()
        if P["autostart"]:
            if self.trigger_configure() == TransitionCallbackReturn.SUCCESS:
                self.trigger_activate()

    def _guard_change_state(self):
        """Answer an invalid ``~/change_state`` request with ``success: false``.

        rclpy (Jazzy 7.1) lets the ``RCLError`` of a transition not valid in the
        current state (e.g. activate while unconfigured) escape from the
        service callback, which ends the executor's spin: any client could stop
        the controller. rclcpp answers false; so does this node (logged).
        """
        from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

        srv = next(s for s in self.services if s.srv_name.endswith("/change_state"))
        inner = srv.callback

        def guarded(request, response):
            try:
                return inner(request, response)
            except _rclpy.RCLError as exc:
                self.get_logger().warn(f"change_state {request.transition.id} "
                                       f"{request.transition.label!r} refused in state "
                                       f"{self.state_label}: {exc}")
                response.success = False
                return response

        srv.callback = guarded

    def _set_inputs(self, names, topics, units):
        """Inputs of the configured controller: its scheduling blocks ``names`` (topics,
        ``{name: (units, SI-to-units factor)}``) and :data:`SIGNAL_KEYS` (lock held)."""
        self.sched_names = tuple(names)
        self.input_keys = self.sched_names + SIGNAL_KEYS
        self._topics = {**topics, **{k: self.p[f"{k}_topic"] for k in SIGNAL_KEYS}}
        if self.p["measurement_topic"] and names:
            for k in self.sched_names + ("pitch_rate",):
                self._topics[k] = self.p["measurement_topic"]
        self._measured_index = {}                           # label -> indices or error text
        self._units = dict(units)
        self._values = dict.fromkeys(self.input_keys)       # last valid value (SI)
        self._stamps = dict.fromkeys(self.input_keys)       # node-clock ns of that value
        self._source_ns = dict.fromkeys(self.input_keys, 0)  # DDS source time of that value
        self._fresh = dict.fromkeys(self.input_keys, False)
        for c in PER_INPUT_COUNTERS:
            for k in self.input_keys:
                self.counters.setdefault(f"{c}_{k}", 0)
        self.stale_inputs = list(self.input_keys)

    @staticmethod
    def _scheduling_signature(rt):
        """``((name, units), ...)`` of a runtime's scheduling blocks."""
        return tuple(block_units(rt.ctrl.blocks).items())

    def _check_same_scheduling(self, fresh):
        """A reloaded controller must keep the configured scheduling inputs (subscribed)."""
        old, new = self._scheduling_signature(self.runtime), self._scheduling_signature(fresh)
        if old != new:
            raise ValueError(f"controller scheduling blocks {list(new)} differ from the "
                             f"configured {list(old)} (name, units): cleanup and configure to "
                             f"change the scheduling inputs")

    # ------------------------------------------------------------ parameters
    def _limits(self, P=None):
        P = P or self.p
        return Limits(P["elevator_limit_rad"], P["elevator_rate_limit_rad_s"])

    def _make_runtime(self, path, P=None):
        P = P or self.p
        return make_runtime(path, 1.0 / P["rate_hz"], limits=self._limits(P),
                            theta_tolerance=P["theta_tolerance"], antiwindup=P["antiwindup"],
                            discretisation=P["discretisation"])

    def _on_set_parameters(self, params):
        res = check_choices(params, {"trigger": TRIGGERS, "qos_reliability": RELIABILITIES})
        if not res.successful:
            return res
        new = dict(self.p)
        for prm in params:
            new[prm.name] = prm.value
        reload = new["controller_file"] != self.p["controller_file"]
        try:
            # load and check a new file before taking the lock: the control loop keeps running
            # meanwhile (the fast path's accuracy check takes tens of ms per controller)
            fresh = self._make_runtime(new["controller_file"], new) \
                if reload and self.runtime is not None else None
            with self._lock:
                if self.runtime is not None:
                    if reload:
                        self._swap(fresh or self._make_runtime(new["controller_file"], new),
                                   new["controller_file"])
                    else:
                        self.runtime.limits = self._limits(new)
                        self.runtime.theta_tolerance = new["theta_tolerance"]
                        self.runtime.antiwindup = new["antiwindup"]
                self.p.update(new)
        except (LPVError, ValueError, OSError) as exc:
            self.counters["reload_failures"] += 1
            self.get_logger().error(f"controller reload rejected: {exc}")
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _swap(self, fresh, path):
        """Atomic, bumpless replacement of the runtime by ``fresh`` (caller holds the lock)."""
        self._check_same_scheduling(fresh)
        old = self.runtime
        u = old.last_inputs
        new = continue_from(fresh, old, self._sched_values(), float(u[0]), float(u[1]))
        self.rates.bounds = runtime_rate_bounds(new)
        self.runtime = new
        self.counters["reloads"] += 1
        self.get_logger().info(f"controller reloaded from {path} ({self._describe(new)})")
        self._log_discretisation(new)

    def _log_discretisation(self, rt):
        """Say which discretisation runs (a warning when the fast path was refused)."""
        log = self.get_logger()
        text = f"discretisation {rt.discretisation}: {rt.discretisation_note}"
        if rt.discretisation != "fast" and rt.requested_discretisation == "auto":
            log.warn(text)
        else:
            log.info(text)

    @staticmethod
    def _describe(rt):
        if isinstance(rt, BankRuntime):
            return (f"bank of {len(rt.names)} patches {list(rt.names)}, active "
                    f"{rt.active_patch or rt.names[0]!r}")
        return f"{rt.ctrl.name}, {rt.ctrl.nstates} states"

    def _on_reload(self, request, response):
        path = self.p["controller_file"]
        try:
            # loaded and checked outside the lock, as for the parameter (control keeps running)
            fresh = self._make_runtime(path) if self.runtime is not None else None
            with self._lock:
                if self.runtime is None:
                    response.success = False
                    response.message = f"not configured (state {self.state_label})"
                    return response
                self._swap(fresh or self._make_runtime(path), path)
            response.success = True
            response.message = f"reloaded {path}"
        except (LPVError, ValueError, OSError) as exc:
            self.counters["reload_failures"] += 1
            self.get_logger().error(f"controller reload failed: {exc}")
            response.success = False
            response.message = str(exc)
        return response

    # ------------------------------------------------------------ lifecycle
    def on_configure(self, state):
        P = self.p
        log = self.get_logger()
        try:
            rt = self._make_runtime(P["controller_file"])
            units = block_units(rt.ctrl.blocks)
            rates = RateMonitor(runtime_rate_bounds(rt), P["rate_filter_s"], units)
            names = rt.scheduling_names
            clash = sorted(set(names) & set(SIGNAL_KEYS))
            if clash:
                raise ModelFileError(f"{P['controller_file']}: field 'blocks': scheduling "
                                     f"block name(s) {clash} clash with the controller "
                                     f"inputs {list(SIGNAL_KEYS)}")
            topics, origin, unused = resolve_topics(names, P["scheduling_topics"],
                                                    runtime_meta(rt), P["controller_file"],
                                                    units)
        except (ModelFileError, LPVError, ValueError) as exc:
            self.last_error = str(exc)
            log.error(f"configure failed: {exc}")
            return TransitionCallbackReturn.FAILURE
        for name in names:
            if origin[name] == "default":
                log.info(f"scheduling block {name!r}: not in scheduling_topics and no "
                         f"meta.scheduling.{name}.topic in the file: subscribing "
                         f"{topics[name]}")
        if unused:
            log.warn(f"scheduling_topics: {unused} are not scheduling blocks of the "
                     f"controller {list(names)}: ignored")
        ctrl = rt.ctrl
        with self._lock:
            self.runtime = rt
            self.rates = rates
            self.last_error = ""
            self._set_inputs(names, topics, {b.name: (b.units, f) for b, f in
                                             zip(ctrl.blocks, ctrl.si_factors)})
        # no DDS event handlers on the publishers (one wait-set entity each per wake-up):
        # an incompatible reader reports it on its side
        quiet = PublisherEventCallbacks(use_default_callbacks=False)
        self._pub = self.create_lifecycle_publisher(Float64, P["elevator_cmd_topic"],
                                                    self._pub_qos, event_callbacks=quiet)
        if P["input_stamp_topic"]:
            self._stamp_pub = self.create_lifecycle_publisher(Header, P["input_stamp_topic"],
                                                              self._pub_qos,
                                                              event_callbacks=quiet)
        by_topic = {}
        for key in self.input_keys:
            by_topic.setdefault(self._topics[key], []).append(key)
        for topic, keys in by_topic.items():
            keys = tuple(keys)
            if topic == P["measurement_topic"]:
                msg_type, callback = Float64MultiArray, \
                    lambda msg, info, k=keys: self._on_measurement(k, msg, info)
            else:
                msg_type, callback = Float64, \
                    lambda msg, info, k=keys: self._receive(k, (msg.data,), info)
            # one callback group per topic: topics are dispatched concurrently by a
            # MultiThreadedExecutor (no wait for the next wake-up), each topic stays in order
            self._subs.append(self.create_subscription(
                msg_type, topic, callback, self._sub_qos,
                callback_group=MutuallyExclusiveCallbackGroup(),
                event_callbacks=self._event_callbacks(keys)))
        self.state_label = "inactive"
        log.info(f"configured: {self._describe(rt)}, scheduling "
                 f"{ {n: (u, self._topics[n]) for n, (u, _) in self._units.items()} } "
                 f"(units, topic) at {P['rate_hz']} Hz")
        self._log_discretisation(rt)
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state):
        with self._lock:
            self._fresh = dict.fromkeys(self.input_keys, False)
            self.failsafe = True
            self._first_sample = True
            self.runtime.prime(self._sched_values())
        self._timer = self.create_timer(1.0 / self.p["rate_hz"], self._on_timer)
        self.state_label = "active"
        self.get_logger().info("activated")
        return super().on_activate(state)

    def on_deactivate(self, state):
        if self._timer is not None:
            self.destroy_timer(self._timer)
            self._timer = None
        self.state_label = "inactive"
        return super().on_deactivate(state)

    def on_cleanup(self, state):
        for s in self._subs:
            self.destroy_subscription(s)
        self._subs = []
        for pub in (self._pub, self._stamp_pub):
            if pub is not None:
                self.destroy_lifecycle_publisher(pub)
        self._pub = self._stamp_pub = None
        self._dds_stale = {}
        with self._lock:
            self.runtime = None
            self.rates = None
            self._set_inputs((), {}, {})
        self.state_label = "unconfigured"
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state):
        if self._timer is not None:
            self.destroy_timer(self._timer)
            self._timer = None
        self.state_label = "finalized"
        return TransitionCallbackReturn.SUCCESS

    # ------------------------------------------------------------ inputs
    def _event_callbacks(self, keys):
        """DDS event callbacks of the subscription carrying ``keys``: incompatible QoS
        always; deadline / liveliness only when ``qos_deadline_s`` /
        ``qos_liveliness_lease_s`` request them (without, neither can make an input stale),
        and not rclpy's default incompatible-type logger (a topic of another type delivers
        nothing: the input goes stale and says so). Each handler is one more entity that
        rclpy's executor adds to its wait set at every wake-up."""
        def on(kind):
            return lambda info: self._on_dds_event(keys, kind, info)

        return SubscriptionEventCallbacks(
            deadline=on("deadline") if self.p["qos_deadline_s"] > 0 else None,
            liveliness=on("liveliness") if self.p["qos_liveliness_lease_s"] > 0 else None,
            incompatible_qos=on("incompatible"), use_default_callbacks=False)

    def _on_dds_event(self, keys, kind, info):
        """DDS deadline missed / liveliness changed / incompatible QoS on the input topic
        carrying ``keys``.

        A missed deadline or a lost publisher (``alive_count`` 0) makes those inputs
        stale at once (cleared by their next valid sample); counted per input.
        """
        topic = self._topics[keys[0]]
        with self._lock:
            if kind == "incompatible":
                self.last_error = (f"incompatible QoS offered on {topic} (policy "
                                   f"{info.last_policy_kind}): no data from that publisher")
                self.get_logger().error(self.last_error)
                return
            if kind == "deadline":
                counter, reason = "deadline_missed", \
                    f"DDS deadline {self.p['qos_deadline_s']} s missed"
                self.get_logger().warn(f"{topic}: {reason} (total {info.total_count})",
                                       throttle_duration_sec=1.0)
            elif info.alive_count == 0 and info.not_alive_count_change > 0:
                counter, reason = "liveliness_lost", "publisher liveliness lost"
                self.get_logger().error(f"{topic}: publisher liveliness lost (lease "
                                        f"{self.p['qos_liveliness_lease_s']} s)")
            else:
                if info.alive_count_change > 0:
                    self.get_logger().info(f"{topic}: publisher alive ({info.alive_count})")
                return
            for key in keys:
                self.counters[f"{counter}_{key}"] += 1
                self._dds_stale[key] = reason

    def _on_measurement(self, keys, msg, info):
        """A combined measurement (``measurement_topic``): the values of ``keys`` picked by
        name from ``layout.dim[0].label``; a message without one of them is rejected and
        counted (``rejected_measurement``), WARN."""
        dims = msg.layout.dim
        label = dims[0].label if dims else ""
        index = self._measured_index.get(label)
        if index is None:
            names = [n.strip() for n in label.split(",")]
            missing = [k for k in keys if k not in names]
            index = (f"no {missing} in layout.dim[0].label {label!r}" if missing
                     else tuple(names.index(k) for k in keys))
            if len(self._measured_index) >= 16:      # a publisher changing labels: no growth
                self._measured_index.clear()
            self._measured_index[label] = index
        data = msg.data
        if isinstance(index, str) or len(data) <= max(index):
            with self._lock:
                self.counters["rejected_measurement"] += 1
                self._period_flags.add("rejected measurement")
                self.get_logger().warn(
                    f"rejected measurement on {self.p['measurement_topic']}: "
                    f"{index if isinstance(index, str) else f'{len(data)} values'}",
                    throttle_duration_sec=1.0)
            return
        self._receive(keys, [data[i] for i in index], info)

    def _receive(self, keys, values, info):
        """Store the input values of one message (SI) and run a control sample when it
        completes one (``trigger``); a non-finite value is rejected, counted, WARN."""
        with self._lock:
            now = self.get_clock().now().nanoseconds
            source = info["source_timestamp"]
            feedback = False
            for key, value in zip(keys, values):
                value = float(value)
                if not math.isfinite(value):
                    self.counters[f"rejected_{key}"] += 1
                    self._period_flags.add(f"rejected non-finite {key}")
                    self.get_logger().warn(f"rejected non-finite {key} sample {value!r} "
                                           f"(total {self.counters[f'rejected_{key}']})",
                                           throttle_duration_sec=1.0)
                    continue
                self._values[key] = value
                self._stamps[key] = now
                self._source_ns[key] = source
                self._fresh[key] = True
                if self._dds_stale:
                    self._dds_stale.pop(key, None)
                if key in self._units and self.rates is not None:
                    self._check_rate(key, value * self._units[key][1])
                feedback = feedback or key == "pitch_rate"
            if self.state_label != "active":
                return
            trig = self.p["trigger"]
            if ((trig == "inputs" and all(self._fresh.values()))
                    or (trig == "feedback" and feedback
                        and all(v is not None for v in self._values.values()))):
                self._control_sample(now)

    def _check_rate(self, key, value):
        """Update the filtered rate of ``key`` (``value`` in the block's units); WARN beyond
        the certified bound (lock held)."""
        warning = self.rates.update(key, self._stamps[key] / 1e9, value)
        if warning:
            self._period_flags.add(f"{key} rate beyond the certified bound")
            self.get_logger().warn(warning, throttle_duration_sec=1.0)

    def _on_timer(self):
        with self._lock:
            if self.p["trigger"] == "timer":
                self._control_sample()
            else:
                # watchdog only: fail-safe output when inputs stop (once data has flowed;
                # before the first complete set a lockstep plant must not be stepped)
                if all(t is not None for t in self._stamps.values()) and self._stale_list():
                    self._control_sample()

    def _sched_values(self):
        """``{block: SI value}``: the last valid values, else the envelope centre."""
        out = {}
        for b in self.runtime.ctrl.blocks:
            v = self._values[b.name]
            out[b.name] = b.center / self._units[b.name][1] if v is None else v
        return out

    def _stale_list(self, now=None):
        """Inputs without a valid message for ``stale_timeout_s`` at node-clock ``now`` [ns]
        (default: read the clock) or marked stale by a DDS event."""
        if now is None:
            now = self.get_clock().now().nanoseconds
        limit = self.p["stale_timeout_s"] * 1e9
        return [k for k in self.input_keys
                if self._stamps[k] is None or now - self._stamps[k] > limit
                or k in self._dds_stale]

    # ------------------------------------------------------------ control
    def _control_sample(self, now=None):
        """One output sample (caller holds the lock; ``now``: node-clock ns of the message
        that triggered it, default read the clock)."""
        rt = self.runtime
        if rt is None or self._pub is None:
            return
        stale = self._stale_list(now)
        sched = self._sched_values()
        v = self._values
        if stale:
            if not self.failsafe or stale != self.stale_inputs:
                self.counters["stale_events"] += 1
                self.get_logger().error(f"stale input(s) {stale} (no valid message for "
                                        f"{self.p['stale_timeout_s']} s): holding trim")
            self.failsafe = True
            self.stale_inputs = stale
            res = rt.hold_trim(sched)
            self.counters["failsafe_samples"] += 1
        else:
            try:
                if self.failsafe and self._first_sample:
                    # first data after activation: start from trim with zero controller
                    # state (exactly what the offline simulation does)
                    last = rt.last_elevator
                    rt.reset()
                    rt.prime(sched)
                    if self.counters["failsafe_samples"]:
                        rt.last_elevator = last     # hold-trim was applied: rate-limit from it
                    self._first_sample = False
                    self.get_logger().info("inputs complete: control started")
                    self.failsafe = False
                    self.stale_inputs = []
                elif self.failsafe:
                    # bumpless resume: controller output continues from what is applied now
                    _, _, point = rt.schedule(sched)
                    rt.align(sched, v["pitch_rate_cmd"], v["pitch_rate"],
                             rt.last_elevator - rt.trim_at(point))
                    self.get_logger().info("inputs fresh again: control resumed (bumpless)")
                    self.failsafe = False
                    self.stale_inputs = []
                switches = getattr(rt, "switches", 0)
                res = rt.step(sched, v["pitch_rate_cmd"], v["pitch_rate"])
                if getattr(rt, "switches", 0) != switches:
                    sw = rt.last_switch
                    self.get_logger().info(f"patch switch {sw['from']!r} -> {sw['to']!r} at "
                                           f"{self._describe_point(sw['point'])}")
            except (LPVError, ValueError, ArithmeticError) as exc:
                self.counters["runtime_errors"] += 1
                self.last_error = str(exc)
                self.get_logger().error(f"controller step failed: {exc}; holding trim",
                                        throttle_duration_sec=1.0)
                self.failsafe = True
                res = rt.hold_trim(sched)
                self.counters["failsafe_samples"] += 1
            if res.clamped:
                self.counters["clamped_samples"] += 1
                self._period_flags.add("scheduling clamped to the envelope")
                env = rt.envelope if isinstance(rt, BankRuntime) else rt.ctrl.envelope
                point = {n: sched[n] * f for n, (_, f) in self._units.items()}
                self.get_logger().warn(f"{self._describe_point(point)} outside the "
                                       f"controller envelope {env}: clamped",
                                       throttle_duration_sec=1.0)
            if res.limited:
                self.counters["limited_samples"] += 1
        self.counters["samples"] += 1
        self._fresh = dict.fromkeys(self.input_keys, False)
        self.last_result = res
        self._pub.publish(Float64(data=float(res.elevator)))
        if self._stamp_pub is not None:
            h = Header(frame_id=self.get_name())
            h.stamp.sec, h.stamp.nanosec = divmod(self._source_ns["pitch_rate"], 1_000_000_000)
            self._stamp_pub.publish(h)

    def _describe_point(self, point):
        """``"mach 0.65 1, altitude 4572 m"``: values in the blocks' units."""
        return ", ".join(f"{n} {point[n]:.6g} {u}" for n, (u, _) in self._units.items())

    # ------------------------------------------------------------ diagnostics
    def diagnostics_status(self):
        """The current ``DiagnosticStatus`` (also used by tests)."""
        with self._lock:
            st = DiagnosticStatus(name=f"{self.get_name()}: scheduled controller",
                                  hardware_id=self.get_fully_qualified_name())
            if self.runtime is None:
                st.level = DiagnosticStatus.ERROR if self.last_error else DiagnosticStatus.WARN
                st.message = (f"{self.state_label}: {self.last_error}" if self.last_error
                              else self.state_label)
            elif self.state_label == "active" and self.failsafe:
                st.level = DiagnosticStatus.ERROR
                st.message = f"fail-safe: holding trim (stale {self.stale_inputs})"
                dds = {k: self._dds_stale[k] for k in self.stale_inputs if k in self._dds_stale}
                if dds:
                    st.message += f"; {dds}"
            elif self._period_flags:
                st.level = DiagnosticStatus.WARN
                st.message = "; ".join(sorted(self._period_flags))
            else:
                st.level = DiagnosticStatus.OK
                st.message = self.state_label
            vals = [kv("state", self.state_label),
                    kv("mode", "failsafe" if self.failsafe else "control"),
                    kv("controller_file", self.p["controller_file"])]
            rt = self.runtime
            if rt is not None:
                bank = isinstance(rt, BankRuntime)
                vals += [kv("controller_kind", "bank" if bank else "controller"),
                         kv("controller_name", rt.ctrl.name),
                         kv("controller_states", rt.ctrl.nstates),
                         kv("active_patch", rt.active_patch if bank else ""),
                         kv("patch_switches", rt.switches if bank else 0),
                         kv("discretisation", rt.discretisation),
                         kv("discretisation_note", rt.discretisation_note)]
                if bank:
                    vals.append(kv("patches", list(rt.names)))
            vals += [kv(k, v) for k, v in self.counters.items()]
            r = self.last_result
            if r is not None:
                vals += [kv("elevator_cmd_rad", repr(r.elevator)), kv("trim_rad", repr(r.trim)),
                         kv("theta", list(r.theta)), kv("clamped", r.clamped)]
            for name, (units, f) in self._units.items():
                v = self._values[name]
                vals += [kv(name, "none" if v is None else repr(v * f)),
                         kv(f"{name}_units", units), kv(f"{name}_topic", self._topics[name])]
            if self.rates is not None:
                vals += [kv(k, v) for k, v in self.rates.values()]
            if self.last_error:
                vals.append(kv("last_error", self.last_error))
            st.values = vals
            self._period_flags = set()
            return st

    def publish_diagnostics(self):
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status = [self.diagnostics_status()]
        self._diag_pub.publish(arr)


def main(args=None):
    """Entry point (``ros2 run`` and the console script)."""
    return run_node(SchedulerNode, args)


if __name__ == "__main__":
    import sys

    sys.exit(main())
