"""Live validator: ROS-free core on an offline closed loop, and the node over DDS in lockstep.

The plant is the nonlinear F-16 (plant_node / PlantSim, gyro filter 100 rad/s,
seeded noise), the controller the hand-written scheduled PI of the ROS tests,
the pilot a periodic multisine (0.2..5 Hz, period 5 s). True model: the
plant's own linearisation with actuator and gyro filter plus an
``elevator_eff`` block (bound 0.1). Wrong models: without the gyro filter,
and with the paper's polynomial airframe.
"""

import time

import numpy as np
import pytest
from _ros_fixtures import write_pi_controller

from lpv_design.io import write_lft
from lpv_design.validation import cases, live
from lpv_ros.offline import ensure_trim_schedule, simulate_closed_loop
from lpv_ros.runtime import ControllerRuntime
from sim_nodes.plant_sim import PlantConfig
from sim_nodes.profiles import make_profile

FREQS = tuple(0.2 * k for k in range(1, 26))
CFG = dict(window_s=20.0, period_s=5.0, delta_bound=0.1, noise_gain=1.0, mach_tol=0.02,
           altitude_tol=200.0)


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    d = tmp_path_factory.mktemp("live")
    ctrl, _ = ensure_trim_schedule(write_pi_controller(d / "pi.yaml", kp=2.0, ki=8.0), d)
    models = {
        "true": cases.linearised_f16_model(sensor_corner=100.0),
        "no_gyro": cases.linearised_f16_model(),
        "paper": cases.linearised_f16_model(airframe=cases.paper_airframe(), sensor_corner=100.0),
    }
    files = {}
    for k, m in models.items():
        files[k] = d / f"{k}.yaml"
        write_lft(files[k], m, kind="plant", name=f"f16_{k}")
    return d, ctrl, models, files


def test_core_on_offline_closed_loop(setup):
    _, ctrl, models, _ = setup
    rec = simulate_closed_loop(ControllerRuntime(ctrl, 0.01),
                               PlantConfig(model="f16", mach=0.6, altitude_m=4572.0,
                                           noise_std=2e-4, seed=3),
                               make_profile("multisine", 0.02, 0.0, 1e6, FREQS), 2100)
    verdicts = {}
    for name, m in models.items():
        lv = live.LiveValidator(m, live.LiveConfig(**CFG))
        w = live.SampleWindow(2000)
        for k in range(rec.t.size):
            w.add("elevator_cmd", rec.elevator_cmd[k])
            w.add("pitch_rate", rec.q[k])
            w.add("mach", rec.mach[k])
            w.add("altitude", rec.altitude_m[k])
        verdicts[name] = lv.evaluate(w.snapshot(0.01))
    assert verdicts["true"].level in ("OK", "WARN") and not verdicts["true"].invalidated
    assert verdicts["no_gyro"].level == "ERROR" and verdicts["no_gyro"].gamma_max > 1.1
    assert verdicts["paper"].level == "ERROR" and verdicts["paper"].gamma_max > 1.1
    # readiness gates
    lv = live.LiveValidator(models["true"], live.LiveConfig(**dict(CFG, mach_tol=1e-4)))
    w = live.SampleWindow(2000)
    for k in range(rec.t.size):
        for r, v in (("elevator_cmd", rec.elevator_cmd), ("pitch_rate", rec.q), ("mach", rec.mach),
                     ("altitude", rec.altitude_m)):
            w.add(r, v[k])
    v = lv.evaluate(w.snapshot(0.01))
    assert v.level == "STALE" and "not steady" in v.message
    short = live.SampleWindow(2000)
    short.add("elevator_cmd", 0.0)
    assert "window filling" in lv.evaluate(short.snapshot(0.01)).message


def test_sample_window_pairs_by_arrival_order():
    w = live.SampleWindow(5)
    for k in range(8):
        w.add("pitch_rate", float(k))
        w.add("mach", 0.6)
        w.add("altitude", 100.0)
        if k < 7:
            w.add("elevator_cmd", 10.0 + k)      # last command still in flight
    s = w.snapshot(0.01)
    np.testing.assert_array_equal(s["pitch_rate"], [2, 3, 4, 5, 6])
    np.testing.assert_array_equal(s["elevator_cmd"], [12, 13, 14, 15, 16])
    np.testing.assert_allclose(s["t"], 0.01 * np.arange(2, 7))


@pytest.mark.ros
def test_validator_node_ok_for_true_model_error_for_wrong(setup):
    from rclpy.parameter import Parameter

    from lpv_ros.demo_flight import LoopHarness, lockstep_params
    from lpv_ros.validator_node import ValidatorNode

    d, ctrl, _, files = setup
    plant, pilot, sched = lockstep_params(ctrl, profile="multisine", amplitude=0.02,
                                          start_s=0.0, width_s=1e6,
                                          plant_extra={"noise_std": 2e-4, "seed": 3},
                                          pilot_extra={"frequencies_hz": list(FREQS)})

    def factory(name, model_file, record=""):
        params = {"model_file": str(model_file), "use_sim_time": True, "window_s": 20.0,
                  "period_s": 5.0, "evaluate_every_s": 5.0, "delta_bound": 0.1,
                  "mach_tol": 0.02, "altitude_tol": 200.0, "record_dir": record,
                  "record": "on_error"}
        return lambda ctx: ValidatorNode(name, context=ctx, parameter_overrides=[
            Parameter(k, value=v) for k, v in params.items()])

    rec_dir = d / "windows"
    extra = [("val_true", factory("val_true", files["true"])),
             ("val_wrong", factory("val_wrong", files["paper"], str(rec_dir)))]
    t0 = time.monotonic()
    with LoopHarness(plant=plant, pilot=pilot, scheduler=sched, extra_nodes=extra) as h:
        def both_done(rec):
            levels = {}
            for _, name, level, msg, vals in rec.diagnostics:
                if name.endswith("model validation") and vals.get("verdict") != "STALE":
                    levels[name.split(":")[0]] = (vals.get("verdict"), vals.get("gamma_max"))
            return len(levels) == 2 and levels
        h.wait_for(both_done, 600.0, "a verdict from both validators")
        levels = both_done(h.rec)
        # the executor stayed responsive while solving: diagnostics kept coming
        stale = [x for x in h.rec.diagnostics if x[1].startswith("val_true")]
        node_true = h.nodes["val_true"]
    print(f"validator verdicts {levels} after {time.monotonic() - t0:.1f} s wall; "
          f"{len(stale)} diagnostics from val_true")
    assert levels["val_true"][0] in ("OK", "WARN"), levels
    assert levels["val_wrong"][0] == "ERROR", levels
    assert float(levels["val_wrong"][1]) > 1.0
    assert node_true.counters["evaluations"] >= 1
    assert any(p.name.endswith("_ERROR") for p in rec_dir.iterdir())   # window recorded
