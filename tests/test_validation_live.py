"""Live validator: ROS-free core on an offline closed loop, and the node over DDS in lockstep.

The plant is the nonlinear F-16 (plant_node / PlantSim, gyro filter 100 rad/s,
seeded noise), the controller the hand-written scheduled PI of the ROS tests,
the pilot a periodic multisine (0.2..5 Hz, period 5 s). True model: the
plant's own linearisation with actuator and gyro filter plus an
``elevator_eff`` block whose file states bound 0.1 and the operating point.
Wrong models: ten times the control power (the issue-15 case that used to
pass), without the gyro filter, and with the paper's polynomial airframe.
"""

import time

import numpy as np
import pytest
from _ros_fixtures import write_pi_controller

from lpv_design.errors import LPVError
from lpv_design.io import read_lft, write_lft
from lpv_design.problems import validation_cases as cases
from lpv_design.validation import live
from sim_nodes.offline import ensure_trim_schedule, simulate_closed_loop
from lpv_ros.runtime import ControllerRuntime
from sim_nodes.plant_sim import PlantConfig
from sim_nodes.profiles import make_profile

FREQS = tuple(0.2 * k for k in range(1, 26))
CFG = dict(window_s=20.0, period_s=5.0, noise_gain=1.0)
HYP = {"operating_point": {"mach": 0.6, "altitude": 4572.0},
       "operating_tolerance": {"mach": 0.02, "altitude": 200.0}}


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    d = tmp_path_factory.mktemp("live")
    ctrl, _ = ensure_trim_schedule(write_pi_controller(d / "pi.yaml", kp=2.0, ki=8.0), d)
    true = cases.linearised_f16_model(sensor_corner=100.0)
    models = {
        "true": true,
        "eff10": cases.with_input_change(true, 10.0),
        "no_gyro": cases.linearised_f16_model(),
        "paper": cases.linearised_f16_model(airframe=cases.paper_airframe(), sensor_corner=100.0),
    }
    files = {}
    for k, m in models.items():
        files[k] = d / f"{k}.yaml"
        write_lft(files[k], m, kind="plant", name=f"f16_{k}", bounds={"elevator_eff": 0.1},
                  validation=HYP)
    write_lft(d / "no_bound.yaml", true, kind="plant", name="f16_no_bound")
    return d, ctrl, files


def _window(rec, n=2000):
    w = live.SampleWindow(n)
    for k in range(rec.t.size):
        w.add("elevator_cmd", rec.elevator_cmd[k])
        w.add("pitch_rate", rec.q[k])
        w.add("mach", rec.mach[k])
        w.add("altitude", rec.altitude_m[k])
    return w


def test_core_on_offline_closed_loop(setup):
    d, ctrl, files = setup
    rec = simulate_closed_loop(ControllerRuntime(ctrl, 0.01),
                               PlantConfig(model="f16", mach=0.6, altitude_m=4572.0,
                                           noise_std=2e-4, seed=3),
                               make_profile("multisine", 0.02, 0.0, 1e6, FREQS), 2100)
    exc = make_profile("multisine", 0.02, 0.0, 1e6, FREQS).excitation()
    snap = _window(rec).snapshot(0.01)
    verdicts = {name: live.LiveValidator(read_lft(f), live.LiveConfig(**CFG)).evaluate(snap, exc)
                for name, f in files.items()}
    print({k: (v.level, round(v.gamma_max, 3)) for k, v in verdicts.items()})
    assert verdicts["true"].level in ("OK", "WARN") and not verdicts["true"].invalidated
    assert verdicts["true"].n_frequencies == 25          # only the excited lines
    for wrong in ("eff10", "no_gyro", "paper"):
        assert verdicts[wrong].level == "ERROR" and verdicts[wrong].gamma_max > 1.1, wrong
    # without the excitation message the lines are guessed from the command (significant and
    # above 5 % of the largest): the weak low lines can drop out (3 averaged periods), the
    # actuator rate-limit distortion at 5.2 Hz (15 %) comes in; the verdict stands
    v = live.LiveValidator(read_lft(files["true"]), live.LiveConfig(**CFG)).evaluate(snap)
    assert 20 <= v.n_frequencies <= 27 and v.level in ("OK", "WARN"), v.message
    # the hypothesis must be stated: no bound in the file is an error at construction
    with pytest.raises(LPVError, match="no uncertainty bound"):
        live.LiveValidator(read_lft(d / "no_bound.yaml"), live.LiveConfig(**CFG))
    # readiness gates: off the operating point, window filling
    lv = live.LiveValidator(read_lft(files["true"]), live.LiveConfig(**dict(CFG, mach_tol=1e-4)))
    v = lv.evaluate(snap, exc)
    assert v.level == "STALE" and "operating point" in v.message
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
@pytest.mark.realtime
def test_validator_node_ok_for_true_model_error_for_wrong(setup):
    from rclpy.parameter import Parameter

    from sim_nodes.demo_flight import LoopHarness, lockstep_params
    from lpv_ros.validator_node import ValidatorNode

    d, ctrl, files = setup
    plant, pilot, sched = lockstep_params(ctrl, profile="multisine", amplitude=0.02,
                                          start_s=0.0, width_s=1e6,
                                          plant_extra={"noise_std": 2e-4, "seed": 3},
                                          pilot_extra={"frequencies_hz": list(FREQS)})

    def factory(name, model_file, record=""):
        params = {"model_file": str(model_file), "use_sim_time": True, "window_s": 20.0,
                  "period_s": 0.0, "evaluate_every_s": 5.0, "record_dir": record,
                  "record": "on_error"}
        return lambda ctx: ValidatorNode(name, context=ctx, parameter_overrides=[
            Parameter(k, value=v) for k, v in params.items()])

    rec_dir = d / "windows"
    extra = [("val_true", factory("val_true", files["true"])),
             ("val_wrong", factory("val_wrong", files["eff10"], str(rec_dir)))]
    t0 = time.monotonic()
    with LoopHarness(plant=plant, pilot=pilot, scheduler=sched, extra_nodes=extra) as h:
        def both_done(rec):
            levels = {}
            for _, name, level, msg, vals in rec.diagnostics:
                if name.endswith("model validation") and vals.get("verdict") != "STALE":
                    levels[name.split(":")[0]] = (vals.get("verdict"), vals.get("gamma_max"),
                                                  vals.get("excitation"), msg)
            return len(levels) == 2 and levels
        h.wait_for(both_done, 600.0, "a verdict from both validators")
        levels = both_done(h.rec)
        # the executor stayed responsive while solving: diagnostics kept coming
        stale = [x for x in h.rec.diagnostics if x[1].startswith("val_true")]
        node_true = h.nodes["val_true"]
    print(f"validator verdicts {levels} after {time.monotonic() - t0:.1f} s wall; "
          f"{len(stale)} diagnostics from val_true")
    assert levels["val_true"][0] in ("OK", "WARN"), levels
    assert levels["val_wrong"][0] == "ERROR", levels        # ten times the control power
    assert float(levels["val_wrong"][1]) > 1.0
    # period and lines came from the pilot's /pilot/excitation message (period_s is 0 here)
    assert levels["val_true"][2] == "5 s, 25 lines", levels
    assert node_true.counters["evaluations"] >= 1
    assert any(p.name.endswith("_ERROR") for p in rec_dir.iterdir())   # window recorded


def test_evaluation_in_flight_does_not_hold_up_exit():
    """A process whose validator evaluation is still running exits at once (a pool
    worker would be joined at exit: Ctrl-C under load then met SIGKILL)."""
    import subprocess
    import sys

    code = ("import time\nfrom lpv_ros.validator_node import in_daemon_thread\n"
            "fut = in_daemon_thread(time.sleep, 60)\n"
            "ok = in_daemon_thread(sum, [1, 2]).result(timeout=10)\n"
            "assert ok == 3 and not fut.done()\n")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=50)  # the sleep is 60 s
