"""scheduler_node fail-safes over real DDS (in-process MultiThreadedExecutor, private domain).

The scheduler runs alone with its timer at 100 Hz (wall clock); this test
feeds its four inputs from a publisher thread and watches
``/control/elevator_cmd`` and ``/diagnostics``. The controller is the
hand-made scheduled PI of tests/_ros_fixtures.py with a trim table, so the
hold-trim value is distinctive.
"""

import math
import threading
import time

import pytest

from _ros_fixtures import random_lft, trim_table, write_pi_controller
from lpv_design.io import read_lft, write_lft
from lpv_design.lft import LFTSystem
from sim_nodes.demo_flight import LoopHarness, default_domain_id
from lpv_ros.runtime import TrimSchedule

pytestmark = [pytest.mark.ros, pytest.mark.realtime]

RATE = 100.0
SCHED = {"rate_hz": RATE, "trigger": "timer", "stale_timeout_s": 0.5, "autostart": True,
         "diagnostics_period_s": 0.25}
ERROR, WARN, OK = 2, 1, 0


class Feeder:
    """Publishes mach, altitude, q, q_cmd at 100 Hz; values/pauses changeable on the fly."""

    def __init__(self, h, mach=0.6, altitude=4572.0, q=0.0, q_cmd=0.02):
        self.h = h
        self.values = {"mach": mach, "altitude": altitude, "q": q, "q_cmd": q_cmd}
        self.paused = set()
        self._stop = threading.Event()
        self.t = threading.Thread(target=self._run, daemon=True)

    def _run(self):
        while not self._stop.is_set():
            for k, v in list(self.values.items()):
                if k not in self.paused:
                    self.h.publish(k, v)
            time.sleep(0.01)

    def __enter__(self):
        self.t.start()
        return self

    def __exit__(self, *a):
        self._stop.set()
        self.t.join(2.0)


@pytest.fixture
def ctrl(tmp_path):
    return write_pi_controller(tmp_path / "pi.yaml", trim=trim_table())


def _harness(ctrl_file, offset, **extra):
    return LoopHarness(scheduler={"controller_file": str(ctrl_file), **SCHED, **extra},
                       domain_id=default_domain_id(offset))


def _n(h):
    return len(h.rec.data["elevator"])


def _wait_diag(h, pred, timeout=5.0, what="diagnostics"):
    """First scheduler diagnostics message arriving *after this call* that satisfies ``pred``."""
    start = len(h.rec.diagnostics)
    found = []

    def check(r):
        for d in r.diagnostics[start:]:
            if d[1].startswith("scheduler_node") and pred(d):
                found.append(d)
                return True
        return False

    h.wait_for(check, timeout, what)
    return found[0]


def test_stale_input_holds_trim_then_resumes_bumplessly(ctrl):
    trim = TrimSchedule.from_file(read_lft(ctrl))({"mach": 0.6, "altitude": 4572.0})
    with _harness(ctrl, 11) as h, Feeder(h) as f:
        h.wait_for(lambda r: len(r.data["elevator"]) > 100, 20.0, "controller running")
        _wait_diag(h, lambda d: d[2] == OK, what="OK while running")
        moving = h.rec.data["elevator"][-1]
        assert abs(moving - trim) > 1e-3          # integrating the command: away from trim
        f.paused.add("q")                          # pitch-rate sensor goes silent
        d = _wait_diag(h, lambda d: d[2] == ERROR, what="ERROR on stale input")
        assert "stale" in d[3] and "pitch_rate" in d[3]
        # hold-trim output reached through the rate limit and held
        h.wait_for(lambda r: abs(r.data["elevator"][-1] - trim) < 1e-12, 3.0, "hold trim")
        n0 = _n(h)
        h.wait_for(lambda r: len(r.data["elevator"]) > n0 + 20, 3.0, "more hold samples")
        held = h.rec.data["elevator"][n0:]
        assert max(abs(v - trim) for v in held) < 1e-12
        assert int(d[4]["stale_events"]) >= 1
        # resume: the first outputs continue from trim (bumpless), then control moves on
        n1 = _n(h)
        f.paused.clear()
        h.wait_for(lambda r: len(r.data["elevator"]) > n1 + 50, 5.0, "resumed samples")
        seq = h.rec.data["elevator"][n1 - 1:]
        k = next(i for i, v in enumerate(seq) if abs(v - trim) > 1e-12)   # first controlled
        steps = [abs(b - a) for a, b in zip(seq[k - 1:k + 10], seq[k:k + 11])]
        # no jump: every change small compared with the 60 deg/s limit (0.0105 rad/sample)
        assert max(steps) < 2e-3, (max(steps), seq[k - 2:k + 10])
        assert abs(seq[-1] - trim) > 1e-4          # controlling again
        _wait_diag(h, lambda d: d[2] == OK and d[4]["mode"] == "control", what="OK again")


def test_nan_and_inf_inputs_rejected_counted_warned(ctrl):
    with _harness(ctrl, 12) as h, Feeder(h):
        h.wait_for(lambda r: len(r.data["elevator"]) > 20, 20.0, "controller running")
        for v in (math.nan, math.inf, -math.inf):
            h.publish("q", v)
        h.publish("mach", math.nan)
        _wait_diag(h, lambda d: int(d[4]["rejected_pitch_rate"]) == 3
                       and int(d[4]["rejected_mach"]) == 1, what="rejections counted")
        assert all(math.isfinite(v) for v in h.rec.data["elevator"])
        levels = [x[2] for x in h.rec.diagnostics if x[1].startswith("scheduler_node")
                  and "non-finite" in x[3]]
        assert WARN in levels


def test_out_of_envelope_is_clamped_and_warned(ctrl, tmp_path):
    with _harness(ctrl, 13) as h, Feeder(h, mach=0.95, altitude=9000.0) as f:
        d = _wait_diag(h, lambda d: int(d[4].get("clamped_samples", 0)) > 10,
                       timeout=20.0, what="clamped samples")
        assert d[2] == WARN and "clamped" in d[3]
        assert d[4]["theta"] == "[1.0, 1.0]" and d[4]["clamped"] == "True"
        f.values.update(mach=0.7, altitude=5000.0)
        _wait_diag(h, lambda d: d[2] == OK and d[4]["clamped"] == "False", what="OK in envelope")


def test_bad_controller_file_stays_unconfigured(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("format: lpv-lft/1\nkind: controller\nname: x\n")
    with _harness(bad, 14) as h:
        d = _wait_diag(h, lambda d: d[2] == ERROR, what="ERROR diagnostics")
        assert d[4]["state"] == "unconfigured"
        assert "field 'time': missing" in d[3] and str(bad) in d[3]
        assert h.nodes["scheduler"].runtime is None
        time.sleep(0.3)
        assert _n(h) == 0                        # nothing published


def test_hot_reload_by_parameter_and_service_is_bumpless_and_atomic(ctrl, tmp_path):
    from rclpy.parameter import Parameter
    from std_srvs.srv import Trigger

    other = write_pi_controller(tmp_path / "pi2.yaml", trim=trim_table(), kp=1.2, ki=6.0)
    bad = tmp_path / "bad.yaml"
    bad.write_text("format: lpv-lft/1\n")
    with _harness(ctrl, 15) as h, Feeder(h):
        node = h.nodes["scheduler"]
        h.wait_for(lambda r: len(r.data["elevator"]) > 100, 20.0, "controller running")
        n0 = _n(h)
        res = node.set_parameters([Parameter("controller_file", value=str(other))])[0]
        assert res.successful, res.reason
        h.wait_for(lambda r: len(r.data["elevator"]) > n0 + 30, 5.0, "samples after reload")
        seq = h.rec.data["elevator"][n0 - 5:]
        assert max(abs(b - a) for a, b in zip(seq, seq[1:])) < 2e-3
        assert node.runtime.ctrl.path == str(other)
        # a bad file is rejected with the ModelFileError text; the old controller keeps running
        res = node.set_parameters([Parameter("controller_file", value=str(bad))])[0]
        assert not res.successful and "field 'kind': missing" in res.reason
        assert node.get_parameter("controller_file").value == str(other)
        assert node.runtime.ctrl.path == str(other)
        # reload service (re-reads the current file)
        cli = h.recorder.create_client(Trigger, "/scheduler_node/reload")
        assert cli.wait_for_service(timeout_sec=5.0)
        fut = cli.call_async(Trigger.Request())
        h.wait_for(lambda r: fut.done(), 5.0, "reload service")
        assert fut.result().success, fut.result().message
        d = _wait_diag(h, lambda d: int(d[4]["reloads"]) == 2, what="2 reloads counted")
        assert int(d[4]["reload_failures"]) == 1


def test_discretisation_is_reported_and_a_refused_fast_path_is_said(ctrl, tmp_path):
    """The PI runs on the fast path; a controller whose fast path fails its accuracy check
    at 100 Hz (a random LFT with its dynamics sped up 10x) runs on the exact hold, and
    /diagnostics says so with the check's reason."""
    from rclpy.parameter import Parameter

    lft = random_lft(2)
    fast = LFTSystem(10.0 * lft.A, 10.0 * lft.B, lft.C, lft.D, lft.blocks, lft.inputs,
                     lft.outputs)
    refused = write_lft(tmp_path / "fast_dynamics.yaml", fast, kind="controller", name="r10")
    with _harness(ctrl, 17) as h, Feeder(h):
        node = h.nodes["scheduler"]
        h.wait_for(lambda r: len(r.data["elevator"]) > 20, 20.0, "controller running")
        d = _wait_diag(h, lambda d: True)
        assert d[4]["discretisation"] == "fast", d[4]
        assert d[4]["discretisation_note"].startswith("fast path"), d[4]
        res = node.set_parameters([Parameter("controller_file", value=str(refused))])[0]
        assert res.successful, res.reason
        d = _wait_diag(h, lambda d: d[4]["reloads"] == "1")
        assert d[4]["discretisation"] == "exact", d[4]
        assert "fast path check failed" in d[4]["discretisation_note"], d[4]
        n0 = _n(h)
        h.wait_for(lambda r: len(r.data["elevator"]) > n0 + 20, 5.0, "exact path running")


def test_parameters_have_descriptors_ranges_and_read_only(ctrl):
    from rclpy.parameter import Parameter

    with LoopHarness(plant={"model": "f16_paper_lpv", "mode": "lockstep",
                            "lockstep_autostart": False},
                     pilot={"profile": "doublet"},
                     scheduler={"controller_file": str(ctrl), **SCHED},
                     domain_id=default_domain_id(16)) as h:
        for name, node in h.nodes.items():
            names = [n for n in node._parameters if n != "use_sim_time"]
            assert len(names) >= 8, (name, names)
            for d in node.describe_parameters(names):
                assert d.description, f"{name}.{d.name} has no description"
        s = h.nodes["scheduler"]
        r = s.set_parameters([Parameter("rate_hz", value=50.0)])[0]
        assert not r.successful and "read-only" in r.reason
        r = s.set_parameters([Parameter("stale_timeout_s", value=-1.0)])[0]
        assert not r.successful
        r = s.set_parameters([Parameter("stale_timeout_s", value=0.5)])[0]
        assert r.successful and s.p["stale_timeout_s"] == 0.5
        r = s.set_parameters([Parameter("elevator_limit_rad", value=0.2)])[0]
        assert r.successful and s.runtime.limits.magnitude == 0.2
        r = h.nodes["plant"].set_parameters([Parameter("model", value="f16")])[0]
        assert not r.successful and "read-only" in r.reason
        r = h.nodes["pilot"].set_parameters([Parameter("amplitude", value=0.5)])[0]
        assert not r.successful


def test_bad_plant_and_pilot_parameters_fail_loudly():
    with pytest.raises(ValueError, match="model must be one of"):
        with LoopHarness(plant={"model": "hl21"}, domain_id=default_domain_id(17)):
            pass
    with pytest.raises(ValueError, match="profile must be one of"):
        with LoopHarness(pilot={"profile": "sawtooth"}, domain_id=default_domain_id(18)):
            pass


def test_plant_lockstep_step_service_is_deterministic():
    from std_srvs.srv import Trigger

    from sim_nodes.plant_sim import PlantConfig, PlantSim

    with LoopHarness(plant={"model": "f16", "mode": "lockstep", "lockstep_autostart": False,
                            "noise_std": 1e-3, "seed": 4},
                     domain_id=default_domain_id(19)) as h:
        cli = h.recorder.create_client(Trigger, "/plant_node/step")
        assert cli.wait_for_service(timeout_sec=5.0)
        time.sleep(0.5)
        for i in range(4):       # first call publishes k = 0, then one step each
            fut = cli.call_async(Trigger.Request())
            h.wait_for(lambda r: fut.done(), 5.0, "step service")
            assert fut.result().success
            h.wait_samples(i + 1, timeout=5.0)
        q = list(h.rec.data["q"])
        t = [row[0] for row in h.rec.state]
    ref = PlantSim(PlantConfig(model="f16", noise_std=1e-3, seed=4))
    expect = [ref.output().pitch_rate] + [ref.step(ref.trim_elevator).pitch_rate
                                          for _ in range(3)]
    assert q == expect
    assert t == [0.0, 0.01, 0.02, 0.03]


def test_combined_measurement_topic_drives_the_controller_and_is_checked(ctrl):
    """``measurement_topic``: Mach, altitude and pitch rate in one Float64MultiArray per
    sample, picked by name (any order); the same commands as the separate topics would
    give (the lockstep equality is test_ros_closed_loop), a NaN value rejected and counted
    per input, a message without a needed name rejected (``rejected_measurement``, WARN),
    and silence on it holds the trim with all three inputs stale."""
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension

    from lpv_ros.ros_common import DATA_QOS

    with _harness(ctrl, 17, measurement_topic="/flight/measurement") as h:
        pub = h.recorder.create_publisher(Float64MultiArray, "/flight/measurement", DATA_QOS)

        def send(label, values):
            msg = Float64MultiArray(data=[float(v) for v in values])
            msg.layout.dim = [MultiArrayDimension(label=label, size=len(values),
                                                  stride=len(values))]
            pub.publish(msg)

        stop = threading.Event()
        values = {"q": 0.0}

        def feed():
            while not stop.is_set():
                send("pitch_rate,altitude,mach,extra", (values["q"], 4572.0, 0.6, 7.0))
                h.publish("q_cmd", 0.02)
                time.sleep(0.01)

        t = threading.Thread(target=feed, daemon=True)
        t.start()
        try:
            h.wait_for(lambda r: len(r.data["elevator"]) > 50, 20.0, "controller running")
            d = _wait_diag(h, lambda d: d[2] == OK and d[4]["mode"] == "control",
                           what="OK from the combined topic")
            assert d[4]["mach_topic"] == "/flight/measurement" and d[4]["mach"] == "0.6"
            values["q"] = math.nan
            time.sleep(0.05)
            values["q"] = 0.0
            send("mach,pitch_rate", (0.6, 0.0))                  # no altitude
            d = _wait_diag(h, lambda d: int(d[4]["rejected_pitch_rate"]) >= 1
                           and int(d[4]["rejected_measurement"]) >= 1, what="rejections")
            assert int(d[4]["rejected_mach"]) == 0
            assert all(math.isfinite(v) for v in h.rec.data["elevator"])
            assert any(x[2] == WARN and "rejected measurement" in x[3]
                       for x in h.rec.diagnostics if x[1].startswith("scheduler_node"))
        finally:
            stop.set()
            t.join(2.0)
        d = _wait_diag(h, lambda d: d[2] == ERROR, what="ERROR when the measurement stops")
        assert all(k in d[3] for k in ("mach", "altitude", "pitch_rate")), d[3]
        assert "pitch_rate_cmd" in d[3]
