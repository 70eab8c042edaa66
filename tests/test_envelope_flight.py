"""Envelope-crossing flight over real DDS (plant_node + scheduler_node + autopilot_node).

* the short plan (25 s of an accelerating climb, ``-m slow``; its first 4 s in the default
  suite) with a scheduled PI controller that records rate bounds: rosbag2 written and read
  back, the DDS run equals the offline simulation of the same loop sample for sample (so
  the throttle reaches the plant in the same sample), the measured rates against the
  bounds, the scheduler's own filtered estimate equal to the same filter run on the
  recorded data; in the full short plan every doublet edge rated;
* scheduler_node WARNs while the measured Mach/altitude rate exceeds the controller's
  ``meta.rate_bounds`` and is OK again afterwards; no bounds, no check; a malformed entry
  keeps the node unconfigured naming the field;
* plant_node's throttle input and autopilot_node's parameters.
"""

import json
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from _ros_fixtures import pi_lft, trim_table
from lpv_design.handling import handling_qualities
from lpv_design.io import write_lft
from lpv_design.validation.data import read_bag
from sim_nodes.demo_flight import LoopHarness, default_domain_id
from sim_nodes.envelope_flight import (BAG_TOPICS, autopilot_parameters, main,
                                     run_envelope_flight)
from sim_nodes.offline import ensure_trim_schedule, simulate_closed_loop
from lpv_ros.rate_monitor import FilteredRate
from lpv_ros.runtime import ControllerRuntime
from sim_nodes.autopilot_node import INT_PARAMETERS, PARAMETERS, build_autopilot
from sim_nodes.plant_sim import PlantConfig

pytestmark = [pytest.mark.ros, pytest.mark.realtime]

ROOT = Path(__file__).resolve().parents[1]
RATE_BOUNDS = {"mach": {"per_s": 0.1, "units": "1/s"},
               "altitude": {"per_s": 250.0, "units": "m/s"}}


def _pi(path, rate_bounds=RATE_BOUNDS, trim=None, **kw):
    meta = {"created_by": "tests/test_envelope_flight.py"}
    if rate_bounds is not None:
        meta["rate_bounds"] = rate_bounds
    return write_lft(path, pi_lft(**kw), kind="controller", name="test_pi", trim=trim, meta=meta)


def _fly_and_compare(tmp_path, duration_s=None, overrides=None):
    """Fly the short plan over DDS; check the bag, DDS == offline loop sample for sample and
    the rates; returns the result, the offline record and the bag's time base."""
    ctrl, _ = ensure_trim_schedule(_pi(tmp_path / "pi.yaml", kp=2.0, ki=8.0), tmp_path)
    res = run_envelope_flight(ctrl, tmp_path / "out", plan="short", duration_s=duration_s,
                              autopilot=overrides)
    print(json.dumps({k: res[k] for k in ("duration_s", "wall_time_s", "rates", "levels",
                                          "max_abs_steady_error", "tracking",
                                          "scheduler_rate_estimate")}, indent=1))
    n = res["samples"]
    out = tmp_path / "out"
    assert json.loads((out / "envelope_flight.json").read_text())["samples"] == n
    assert (out / "envelope_flight.png").stat().st_size > 20_000
    assert res["rate_bounds"] == {"mach": 0.1, "altitude": 250.0}

    # the bag, read back with the validation reader
    raw = read_bag(out / "flight_bag", BAG_TOPICS)
    t, q = raw.signals["pitch_rate"]
    assert len(t) == n and np.allclose(np.diff(t), 0.01, atol=1e-9)
    sig = {k: v[1] for k, v in raw.signals.items()}

    # independent computation: the same loop offline (PlantSim + runtime + Autopilot)
    ap = build_autopilot(autopilot_parameters("short", overrides))
    rec = simulate_closed_loop(ControllerRuntime(ctrl, 0.01),
                               PlantConfig(model="f16", mach=0.45, altitude_m=1828.8), None,
                               n, autopilot=ap)
    assert np.max(np.abs(sig["pitch_rate"] - rec.q)) < 1e-9
    assert np.max(np.abs(sig["pitch_rate_cmd"] - rec.q_cmd)) < 1e-9
    assert np.max(np.abs(sig["elevator_cmd"] - rec.elevator_cmd)) < 1e-9
    assert np.max(np.abs(sig["throttle"][1:] - rec.throttle[:-1])) < 1e-12
    assert np.ptp(sig["throttle"]) > 0.05                # the autopilot really used it

    # rates from the bag against the bounds, and the scheduler's estimate
    mdot = np.max(np.abs(np.gradient(sig["mach"], t)))
    hdot = np.max(np.abs(np.gradient(sig["altitude"], t)))
    assert res["rates"]["mach"]["max_abs_rate"] == pytest.approx(mdot, rel=1e-12)
    assert res["rates"]["altitude"]["max_abs_rate"] == pytest.approx(hdot, rel=1e-12)
    assert res["rates"]["mach"]["within"] and res["rates"]["altitude"]["within"]
    for key, series in (("mach_rate_per_s_max_abs", sig["mach"]),
                        ("altitude_rate_per_s_max_abs", sig["altitude"])):
        f = FilteredRate(1.0)
        for tk, x in zip(t, series):
            f.update(tk, x)
        assert float(res["scheduler_rate_estimate"][key]) == pytest.approx(f.max_abs, rel=1e-6)
    assert res["scheduler_rate_estimate"]["rate_exceeded_samples"] == "0"
    return res, rec, sig, t


def test_start_of_the_climb_over_dds_equals_the_offline_loop(tmp_path):
    """Default suite: the first 4 s of the short plan (climb and throttle under way)."""
    res, rec, sig, t = _fly_and_compare(tmp_path, duration_s=4.0)
    assert res["samples"] == 400 and res["steps"] == []
    # the climb has begun (the speed first dips while the throttle comes up)
    assert sig["altitude"][-1] - sig["altitude"][0] > 5.0
    assert res["rates"]["altitude"]["max_abs_rate"] > 5.0


@pytest.mark.slow
def test_short_envelope_flight_is_recorded_rated_and_equals_the_offline_loop(tmp_path):
    res, rec, sig, t = _fly_and_compare(tmp_path)
    assert res["samples"] == 2500
    assert sig["throttle"].max() > 0.4
    assert sig["altitude"][-1] - sig["altitude"][0] > 400.0 and sig["mach"][-1] > 0.49
    mdot = res["rates"]["mach"]["max_abs_rate"]
    hdot = res["rates"]["altitude"]["max_abs_rate"]
    assert 0.002 < mdot < 0.01 and 20.0 < hdot < 60.0

    # every doublet edge rated, independently of rate_steps: from the offline record
    assert [round(s["t_s"], 2) for s in res["steps"]] == [8.0, 11.0, 17.0, 20.0]
    for s in res["steps"]:
        sel = (rec.t >= s["t_s"] - 0.3) & (rec.t < s["t_s"] + 3.0 - 1e-9)
        k = int(round(s["t_s"] * 100))
        hq = handling_qualities(rec.t[sel], rec.q[sel], rec.mach[k], rec.altitude_m[k],
                                t_step=s["t_s"])
        assert s["level"] == hq.level and s["t1_s"] == pytest.approx(hq.metrics.t1, abs=1e-9)
        assert abs(s["command_change_rad_s"]) == pytest.approx(
            abs(s["nominal_change_rad_s"]), rel=1e-9)
    assert res["levels"] == [1, 1, 1, 1]                 # the fast PI loop: measured Level 1
    assert res["max_abs_steady_error"] < 0.02
    # doublets with the flight-path loop faded out cost ~90 m (autopilot docstring)
    assert res["tracking"]["max_abs_altitude_error_m"] < 120.0
    assert res["tracking"]["max_abs_mach_error"] < 0.01


def _feed(h, seconds, mach, alt, until=None, timeout=30.0, rate_hz=100.0):
    """Publish the four scheduler inputs at ``rate_hz`` (mach/alt: t -> value) for ``seconds``,
    then on until the latest scheduler diagnostics satisfy ``until``; returns those and the
    last (mach, altitude) published."""
    t0 = time.monotonic()
    k = 0
    while True:
        t = time.monotonic() - t0
        d = h.latest_diag("scheduler")
        if t >= seconds and (until is None or (d is not None and until(d))):
            return d, m, a
        if t > seconds + timeout:
            raise AssertionError(f"diagnostics never satisfied the condition; last {d}")
        m, a = mach(t), alt(t)
        h.publish("mach", m)
        h.publish("altitude", a)
        h.publish("q", 0.0)
        h.publish("q_cmd", 0.0)
        k += 1
        time.sleep(max(0.0, t0 + k / rate_hz - time.monotonic()))


SCHED = {"autostart": True, "stale_timeout_s": 1.0, "diagnostics_period_s": 0.2,
         "rate_filter_s": 0.2}


def test_scheduler_warns_beyond_the_certified_rate_bound_and_recovers(tmp_path):
    ctrl = _pi(tmp_path / "pi.yaml", trim=trim_table())
    with LoopHarness(scheduler={"controller_file": str(ctrl), **SCHED},
                     domain_id=default_domain_id(61)) as h:
        d, m, a = _feed(h, 1.0, lambda t: 0.6, lambda t: 4000.0,
                        until=lambda d: d[2] == 0 and "mach_rate_per_s" in d[4])
        assert float(d[4]["mach_rate_per_s_bound"]) == 0.1
        assert float(d[4]["altitude_rate_per_s_bound"]) == 250.0
        # Mach triangle wave at +-0.25 /s (bound 0.1 /s) inside the envelope: WARN
        d, m, a = _feed(h, 1.0, lambda t: 0.6 + _triangle(t, 0.25, 0.15), lambda t: a,
                        until=lambda d: d[2] == 1)
        assert "mach rate beyond the certified bound" in d[3], d[3]
        # real time: stamps are receipt times (scheduling jitter of this loaded test process
        # enters; the lockstep flight test checks the estimate exactly)
        assert 0.2 < float(d[4]["mach_rate_per_s_max_abs"]) < 0.5
        assert int(d[4]["rate_exceeded_samples"]) > 0
        # steady again: OK
        d, m, a = _feed(h, 1.0, lambda t: m, lambda t: a, until=lambda d: d[2] == 0)
        assert abs(float(d[4]["mach_rate_per_s"])) < 0.1
        # altitude triangle wave at +-400 m/s (bound 250 m/s): WARN, then OK
        d, m, a = _feed(h, 1.0, lambda t: m, lambda t: 4000.0 + _triangle(t, 400.0, 400.0),
                        until=lambda d: d[2] == 1)
        assert "altitude rate beyond the certified bound" in d[3], d[3]
        assert 320.0 < float(d[4]["altitude_rate_per_s_max_abs"]) < 800.0
        d, m, a = _feed(h, 1.0, lambda t: m, lambda t: a, until=lambda d: d[2] == 0)
        assert abs(float(d[4]["altitude_rate_per_s"])) < 250.0


def _triangle(t, slope, amplitude):
    """Triangle wave from 0 up to ``amplitude`` and back, at +-``slope`` per second."""
    period = 2.0 * amplitude / slope
    u = (t % period) / period
    return amplitude * (1.0 - abs(2.0 * u - 1.0))


def test_scheduler_without_rate_bounds_does_not_check_and_bad_bounds_are_refused(tmp_path):
    ctrl = _pi(tmp_path / "pi.yaml", rate_bounds=None, trim=trim_table())
    with LoopHarness(scheduler={"controller_file": str(ctrl), **SCHED},
                     domain_id=default_domain_id(62)) as h:
        d, _, _ = _feed(h, 1.0, lambda t: 0.5 + _triangle(t, 0.25, 0.2), lambda t: 4000.0,
                        until=lambda d: "mach_rate_per_s" in d[4]
                        and float(d[4]["mach_rate_per_s_max_abs"]) > 0.2)
        assert d[4]["mach_rate_per_s_bound"] == "none" and d[2] == 0, d
    bad = _pi(tmp_path / "bad.yaml", trim=trim_table(),
              rate_bounds={"mach": {"per_s": -0.1, "units": "1/s"}})
    with LoopHarness(scheduler={"controller_file": str(bad), **SCHED},
                     domain_id=default_domain_id(63)) as h:
        h.wait_for(lambda r: any(x[4].get("state") == "unconfigured" for x in r.diagnostics
                                 if x[1].startswith("scheduler")), 20.0, "unconfigured")
        d = h.latest_diag("scheduler")
        assert d[2] == 2 and "meta.rate_bounds.mach.per_s" in d[3] and "-0.1" in d[3], d[3]


def test_plant_node_takes_the_throttle_and_rejects_bad_commands():
    from std_msgs.msg import Float64

    from lpv_ros.ros_common import DATA_QOS

    with LoopHarness(plant={"model": "f16", "mach": 0.5, "altitude_m": 3000.0},
                     domain_id=default_domain_id(64)) as h:
        pub = h.recorder.create_publisher(Float64, "/control/throttle_cmd", DATA_QOS)
        h.wait_for(lambda r: len(r.state) > 5, 20.0, "plant state")
        assert 0.0 < h.rec.state[-1][-1] < 0.4                 # trim throttle
        end = time.monotonic() + 20.0
        while h.nodes["plant"].counters["rejected_throttle_commands"] < 1:
            pub.publish(Float64(data=1.5))
            assert time.monotonic() < end, "no throttle command arrived"
            time.sleep(0.05)
        pub.publish(Float64(data=float("nan")))
        pub.publish(Float64(data=0.9))
        h.wait_for(lambda r: r.state[-1][-1] == 0.9, 20.0, "throttle 0.9 applied")
        assert h.nodes["plant"].counters["rejected_throttle_commands"] >= 2
        assert h.nodes["plant"].throttle_cmd == 0.9


def test_autopilot_parameters_are_ranged_match_the_params_file_and_fail_loudly():
    from rclpy.parameter import Parameter

    from lpv_design.errors import LPVError
    from sim_nodes.autopilot_node import AutopilotNode

    doc = yaml.safe_load((ROOT / "params/autopilot_node.yaml").read_text())
    file_params = doc["autopilot_node"]["ros__parameters"]
    defaults = {k: v[0] for k, v in {**PARAMETERS, **INT_PARAMETERS}.items()}
    for k, v in defaults.items():
        assert file_params[k] == pytest.approx(v, rel=1e-12), k
    with LoopHarness(extra_nodes=[("autopilot", lambda ctx: AutopilotNode(context=ctx))],
                     domain_id=default_domain_id(65)) as h:
        node = h.nodes["autopilot"]
        names = [n for n in node._parameters
                 if n not in ("use_sim_time", "start_type_description_service")]
        assert set(names) == set(file_params)
        for d in node.describe_parameters(names):
            assert d.description and d.read_only, d.name
            if d.name in defaults:
                rng = (d.floating_point_range or d.integer_range)[0]
                assert rng.from_value <= defaults[d.name] <= rng.to_value, d.name
        r = node.set_parameters([Parameter("mach_kp", value=3.0)])[0]
        assert not r.successful and "read-only" in r.reason
    with pytest.raises(LPVError, match="blend_s"):
        with LoopHarness(extra_nodes=[("autopilot", lambda ctx: AutopilotNode(
                context=ctx, parameter_overrides=[Parameter("blend_s", value=100.0)]))],
                         domain_id=default_domain_id(66)):
            pass


def test_cli_refuses_a_controller_without_rate_bounds_with_one_line(tmp_path, capsys):
    ctrl = _pi(tmp_path / "pi.yaml", rate_bounds=None, trim=trim_table())
    assert main(["--controller", str(ctrl), "--out", str(tmp_path / "out"),
                 "--plan", "short"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "meta.rate_bounds" in err[0] and str(ctrl) in err[0], err
    assert not (tmp_path / "out" / "flight_bag").exists()


def test_cli_rejects_a_bad_override_with_one_line(tmp_path, capsys):
    ctrl = _pi(tmp_path / "pi.yaml", trim=trim_table())
    assert main(["--controller", str(ctrl), "--out", str(tmp_path), "--plan", "short",
                 "--set", "doublet_period_s=5"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "period_s" in err[0], err
