"""Closed loop over real DDS: plant_node + pilot_node + scheduler_node in lockstep.

* Level 1 at M 0.6 / 15000 ft on the nonlinear F-16 with the controller that
  ``lpv-design dkd`` + ``lpv-design reduce`` produce in this test session
  (``synth_controller`` in conftest.py: no checked-in numbers; if a design
  command fails, these tests fail);
* the lockstep ROS run and the offline runtime simulation agree sample for
  sample;
* a climbing/accelerating manoeuvre sweeping theta across the envelope, with
  step metrics measured along the way.
"""

import json
import math

import numpy as np
import pytest

from _ros_fixtures import square_csv, write_pi_controller
from lpv_design.handling import handling_qualities
from lpv_design.io import read_lft
from sim_nodes.demo_flight import run_closed_loop, run_lockstep
from sim_nodes.offline import ensure_trim_schedule, simulate_closed_loop
from lpv_ros.runtime import ControllerRuntime
from sim_nodes.plant_sim import PlantConfig
from sim_nodes.profiles import make_profile

pytestmark = [pytest.mark.ros, pytest.mark.realtime]

H15K = 15000 * 0.3048
STEP = math.radians(5.0)


def test_closed_loop_level1_at_m06_15000ft(synth_controller, tmp_path):
    ctrl, trim_source = synth_controller
    res = run_closed_loop(ctrl, tmp_path, model="f16", mach=0.6, altitude_m=H15K,
                          amplitude=STEP, duration_s=6.0)
    print(json.dumps(res, indent=1))
    data = json.loads((tmp_path / "closed_loop.json").read_text())
    for key in ("mach", "altitude_m", "t1_s", "dq2_dq1", "delta_t_s", "level", "samples",
                "controller", "plant", "steady_error", "vt_m_s", "step_time_s"):
        assert key in data
    assert (tmp_path / "closed_loop.png").stat().st_size > 10_000
    assert data["samples"] == 600 and data["plant"] == "f16"
    assert data["level"] == 1, data["failed"]


@pytest.mark.parametrize("model, mach, alt, extra, sched_extra", [
    ("f16", 0.6, H15K, {"noise_std": 2e-3, "seed": 7}, {}),
    # Mach and altitude moving, read from the plant's combined /flight/measurement message
    ("f16_paper_lpv", 0.45, 2000.0, {"mach_rate": 0.02, "climb_rate": 150.0, "noise_std": 1e-3,
                                     "seed": 3}, {"measurement_topic": "/flight/measurement"}),
])
def test_lockstep_ros_equals_offline_sample_for_sample(tmp_path, model, mach, alt, extra,
                                                       sched_extra):
    ctrl, _ = ensure_trim_schedule(write_pi_controller(tmp_path / "pi.yaml", kp=2.0, ki=8.0),
                                   tmp_path)
    n = 300
    arr, _ = run_lockstep(ctrl, n, model=model, mach=mach, altitude_m=alt, profile="doublet",
                          amplitude=STEP, start_s=0.5, width_s=0.8, plant_extra=extra,
                          scheduler_extra=sched_extra)
    rec = simulate_closed_loop(ControllerRuntime(ctrl, 0.01),
                               PlantConfig(model=model, mach=mach, altitude_m=alt, **extra),
                               make_profile("doublet", STEP, 0.5, 0.8), n)
    assert arr["q"].shape == (n,)
    dq = np.max(np.abs(arr["q"] - rec.q))
    print(f"{model}: max |dq| ROS vs offline over {n} samples: {dq:.3e} rad/s")
    assert dq < 1e-9
    assert np.max(np.abs(arr["elevator"] - rec.elevator_cmd)) < 1e-9
    assert np.max(np.abs(arr["q_cmd"] - rec.q_cmd)) == 0.0
    assert np.max(np.abs(arr["mach"] - rec.mach)) == 0.0
    assert np.ptp(rec.q) > 0.05          # the doublet really moved the aircraft


@pytest.mark.slow   # 32 s; theta swept over DDS in the default suite by test_envelope_flight
def test_climbing_accelerating_manoeuvre_sweeps_theta(synth_controller, tmp_path):
    """f16_paper_lpv plant with prescribed Mach/altitude ramps; step metrics per segment.

    Level 1 where M <= 0.6 and at worst Level 2 elsewhere (see the assertion's comment).
    """
    ctrl, _ = synth_controller
    rate, seconds, period = 100.0, 21.0, 3.0
    mach0, alt0, mach_rate, climb = 0.42, 1700.0, 0.018, 280.0
    edges = square_csv(tmp_path / "sq.csv", STEP, period, seconds - period)
    lpv_trim = "f16" if read_lft(ctrl).trim is not None else "zero"
    n = int(seconds * rate)
    arr, _ = run_lockstep(ctrl, n, model="f16_paper_lpv", mach=mach0, altitude_m=alt0,
                          rate_hz=rate, profile="csv", start_s=0.0,
                          pilot_extra={"csv_file": str(tmp_path / "sq.csv")},
                          plant_extra={"mach_rate": mach_rate, "climb_rate": climb,
                                       "lpv_trim": lpv_trim})
    t = np.arange(n) / rate
    mach, alt, q = arr["mach"], arr["altitude"], arr["q"]
    theta_m = (mach - 0.6) / 0.2
    theta_h = (alt - 4572.0) / 3048.0
    assert theta_m.min() < -0.8 and theta_m.max() > 0.8
    assert theta_h.min() < -0.8 and theta_h.max() > 0.8
    report = []
    for te in edges:
        sel = (t >= te - 0.3) & (t < te + period - 0.01)
        k = int(round(te * rate))
        # The plant changes during each 3 s segment (Mach and altitude ramps), so q wanders by
        # ~1 % of the step after settling; wiggles below 1 % of the step are not counted as the
        # overshoot/dip pair (the ratio of two such wiggles measured 2.0-2.6 with both < 1 %).
        hq = handling_qualities(t[sel], q[sel], mach[k], alt[k], t_step=te, peak_tol=0.01)
        report.append({"t": te, "mach": round(float(mach[k]), 3),
                       "altitude_m": round(float(alt[k]), 1), **hq.as_dict()})
    (tmp_path / "sweep.json").write_text(json.dumps(report, indent=1))
    for r in report:
        print(f"t={r['t']:5.1f} M={r['mach']:.3f} h={r['altitude_m']:7.1f} m: level "
              f"{r['level']} t1={r['t1_s']:.3f} dq2/dq1={r['dq2_dq1']:.3f} dt={r['delta_t_s']:.3f}")
    levels = [r["level"] for r in report]
    assert len(report) >= 6
    # Measured with the half-envelope D-K-D design: Level 1 up to M 0.6, then dt grows too long
    # for the faster true airspeed (Level 2, by 0.04-0.07 s at M 0.65-0.71): a known miss.
    assert all(lv <= 2 for lv in levels), [r for r in report if r["level"] > 2]
    assert all(r["level"] == 1 for r in report if r["mach"] <= 0.62), report


def test_plant_node_flies_the_hl20_over_dds(tmp_path):
    ctrl, _ = ensure_trim_schedule(write_pi_controller(tmp_path / "pi.yaml", kp=0.0, ki=0.0),
                                   tmp_path)
    n = 100
    arr, _ = run_lockstep(ctrl, n, model="hl20", mach=0.45, altitude_m=0.0, profile="step",
                          amplitude=0.0)
    rec = simulate_closed_loop(ControllerRuntime(ctrl, 0.01),
                               PlantConfig(model="hl20", mach=0.45, altitude_m=0.0),
                               make_profile("step", 0.0, 1.0, 1.0), n)
    assert arr["q"].shape == (n,) and np.all(np.isfinite(arr["q"]))
    assert np.max(np.abs(arr["q"] - rec.q)) < 1e-9
    assert np.all(np.abs(arr["mach"] - 0.45) < 0.01) and np.all(arr["altitude"] > 1000.0)
