"""Outer-loop autopilot core (sim_nodes/autopilot.py): profile, doublets, loops, engagement."""

import math

import numpy as np
import pytest

from _ros_fixtures import write_pi_controller
from sim_nodes.offline import ensure_trim_schedule, simulate_closed_loop
from lpv_ros.runtime import ControllerRuntime
from sim_nodes.autopilot import (Autopilot, AutopilotGains, ClimbProfile, DoubletTrain,
                                 state_inputs)
from sim_nodes.plant_sim import STATE_LAYOUT, PlantConfig


def test_profile_rates_are_the_derivative_of_the_path_and_peak_as_stated():
    p = ClimbProfile(0.45, 1828.8, 0.75, 6705.6, start_s=5.0, duration_s=120.0, blend_s=10.0)
    t = np.arange(0.0, 140.0, 0.01)
    ref = np.array([p.reference(x) for x in t])
    # independent: central differences of the path itself
    assert np.max(np.abs(np.gradient(ref[:, 0], t) - ref[:, 2])) < 1e-6
    assert np.max(np.abs(np.gradient(ref[:, 1], t) - ref[:, 3])) < 1e-2
    acc = np.array([p.vertical_acceleration(x) for x in t])
    assert np.max(np.abs(np.gradient(ref[:, 3], t) - acc)) < 1e-3 * np.max(np.abs(acc))
    assert np.max(np.abs(ref[:, 2])) == pytest.approx(0.3 / 110.0, rel=1e-9)
    assert p.peak_mach_rate == pytest.approx(0.3 / 110.0)
    assert np.max(np.abs(ref[:, 3])) == pytest.approx(p.peak_climb_rate, rel=1e-9)
    assert tuple(ref[0]) == (0.45, 1828.8, 0.0, 0.0)
    assert p.reference(200.0) == (0.75, 6705.6, 0.0, 0.0)
    assert np.all(np.diff(ref[:, 0]) >= 0)
    with pytest.raises(ValueError, match="blend_s"):
        ClimbProfile(duration_s=10.0, blend_s=6.0)
    with pytest.raises(ValueError, match="mach0"):
        ClimbProfile(mach0=float("nan"))


def test_doublet_train_values_edges_alternating_sign_and_hold_windows():
    a = math.radians(2.0)
    d = DoubletTrain(a, half_period_s=3.0, period_s=12.0, start_s=20.0, count=2, lead_s=2.5)
    assert d(19.99) == 0.0 and d(20.0) == a and d(22.99) == a and d(23.0) == -a
    assert d(26.0) == 0.0
    assert d(32.0) == -a and d(35.5) == a and d(38.0) == 0.0 and d(44.0) == 0.0
    assert d.edges() == [(20.0, a), (23.0, -2 * a), (32.0, -a), (35.0, 2 * a)]
    assert not d.holding(17.4) and d.holding(17.5) and d.holding(25.99) and not d.holding(26.0)
    assert d.holding(29.6) and not d.holding(38.1) and not d.holding(41.6)
    with pytest.raises(ValueError, match="overlap"):
        DoubletTrain(a, half_period_s=3.0, period_s=8.0, lead_s=2.5)
    with pytest.raises(ValueError, match="count"):
        DoubletTrain(count=1.5)
    with pytest.raises(ValueError, match="lead_s"):
        Autopilot(ClimbProfile(), AutopilotGains(hold_fade_s=3.0), d)


def test_state_inputs_by_label():
    row = [float(i) for i in range(len(STATE_LAYOUT))]
    args = state_inputs(row)
    assert args == tuple(float(STATE_LAYOUT.index(k)) for k in
                         ("t", "mach", "altitude_m", "vt_mps", "alpha_rad", "theta_rad",
                          "throttle"))
    old = STATE_LAYOUT[:-1]                       # a plant without the throttle column
    assert math.isnan(state_inputs(row[:-1], old)[-1])
    with pytest.raises(ValueError, match="lack"):
        state_inputs(row[:3], STATE_LAYOUT[:3])


def _step(ap, t, mach=0.5, h=3000.0, vt=160.0, alpha=0.05, theta=0.05, thr=0.3):
    return ap.step(t, mach, h, vt, alpha, theta, thr)


def test_engagement_is_bumpless_and_the_throttle_integral_stops_at_the_limit():
    p = ClimbProfile(0.5, 3000.0, 0.6, 3000.0, start_s=0.0, duration_s=10.0, blend_s=2.0)
    ap = Autopilot(p, AutopilotGains())
    o = _step(ap, 0.0, thr=0.37)
    assert o.throttle == pytest.approx(0.37, abs=1e-12)      # bumpless on the first sample
    assert o.pitch_rate_cmd == pytest.approx(0.0, abs=1e-12)  # level, on the path
    # far below the reference Mach for a long time: throttle saturates, integral frozen
    for k in range(1, 3001):
        o = _step(ap, 0.01 * k, mach=0.5, thr=o.throttle)
    assert o.throttle == 1.0 and o.throttle_limited
    integral = ap._integral
    for k in range(3001, 3101):
        o = _step(ap, 0.01 * k, mach=0.5, thr=o.throttle)
    assert ap._integral == integral
    # back at the reference: the throttle leaves the limit at once (no wound-up integral)
    o = _step(ap, 31.01, mach=0.62)
    assert o.throttle < 1.0
    with pytest.raises(ValueError, match="time went back"):
        _step(ap, 1.0)
    with pytest.raises(ValueError, match="vt_mps"):
        _step(ap, 40.0, vt=0.0)
    with pytest.raises(ValueError, match="altitude_m"):
        _step(ap, 40.0, h=float("inf"))


def test_flight_path_loop_signs_limits_and_the_hold_around_doublets():
    p = ClimbProfile(0.5, 3000.0, 0.5, 3000.0)
    g = AutopilotGains(pitch_rate_limit=0.02)
    ap = Autopilot(p, g)
    assert _step(ap, 0.0, h=2990.0).pitch_rate_cmd > 0         # below the path: nose up
    ap = Autopilot(p, g)
    o = _step(ap, 0.0, h=2000.0)
    assert o.pitch_rate_cmd == 0.02 and o.pitch_limited
    # climb-rate correction limited to 10 m/s: gamma_cmd = asin(10 / 160)
    assert o.gamma_cmd == pytest.approx(math.asin(10.0 / 160.0))
    d = DoubletTrain(0.03, half_period_s=1.0, period_s=5.0, start_s=3.0, count=1, lead_s=1.0)
    ap = Autopilot(p, AutopilotGains(hold_fade_s=0.5), d)
    out = [_step(ap, 0.01 * k, h=2990.0) for k in range(600)]
    w = np.array([o.outer_weight for o in out])
    qc = np.array([o.pitch_rate_cmd for o in out])
    q_outer = np.array([o.q_outer for o in out])
    t = 0.01 * np.arange(600)
    assert np.all(w[t < 2.0] == 1.0) and np.all(w[(t >= 2.5) & (t < 5.0)] == 0.0)
    assert np.all(w[t >= 5.5] == 1.0)
    assert np.all(np.abs(np.diff(w)) <= 0.01 / 0.5 + 1e-12)     # ramps, no jumps
    sel = (t >= 3.0) & (t < 4.0)
    assert np.all(qc[sel] == 0.03)                                # doublet alone, loop faded out
    assert np.all(qc[(t >= 4.0) & (t < 5.0)] == -0.03)
    assert np.allclose(qc[t >= 5.5], q_outer[t >= 5.5])


def test_outer_loop_holds_a_short_climb_on_the_nonlinear_f16(tmp_path):
    """Offline closed loop (PlantSim + runtime + autopilot): the profile is flown."""
    ctrl, _ = ensure_trim_schedule(write_pi_controller(tmp_path / "pi.yaml", kp=2.0, ki=8.0),
                                   tmp_path)
    p = ClimbProfile(0.45, 1828.8, 0.55, 2828.8, start_s=1.0, duration_s=40.0, blend_s=5.0)
    ap = Autopilot(p, AutopilotGains())
    n = 2500
    rec = simulate_closed_loop(ControllerRuntime(ctrl, 0.01),
                               PlantConfig(model="f16", mach=0.45, altitude_m=1828.8), None, n,
                               autopilot=ap)
    ref = np.array([p.reference(t)[:2] for t in rec.t])
    m_err, h_err = np.abs(ref[:, 0] - rec.mach), np.abs(ref[:, 1] - rec.altitude_m)
    print(f"max |M error| {m_err.max():.4f}, max |h error| {h_err.max():.1f} m, "
          f"final {m_err[-1]:.4f} / {h_err[-1]:.1f} m, throttle {rec.throttle.min():.3f}.."
          f"{rec.throttle.max():.3f}")
    assert rec.altitude_m[-1] - rec.altitude_m[0] > 500.0 and rec.mach[-1] > 0.50
    assert m_err.max() < 0.01 and h_err.max() < 30.0
    assert m_err[-1] < 0.003 and h_err[-1] < 5.0
    assert np.all((rec.throttle >= 0.0) & (rec.throttle <= 1.0))
    assert rec.throttle.max() > 0.4                     # it did push the throttle up
