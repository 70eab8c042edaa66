"""Tests of the pitch-rate step handling-quality criteria (lpv_design.handling) on analytic responses."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from lpv_design.errors import DataError
from lpv_design.handling import assess, handling_qualities, level_limits, step_metrics, true_airspeed_fps


def second_order(t, zeta, wn, tau=0.0):
    """Unit step response of wn^2/(s^2 + 2 zeta wn s + wn^2), delayed by tau."""
    tt = np.maximum(t - tau, 0.0)
    wd = wn * np.sqrt(1 - zeta ** 2)
    return 1 - np.exp(-zeta * wn * tt) * (np.cos(wd * tt) + zeta / np.sqrt(1 - zeta ** 2) * np.sin(wd * tt))


def second_order_expected(zeta, wn):
    """Analytic tangent/overshoot values of the unit step of the standard 2nd-order system."""
    wd = wn * np.sqrt(1 - zeta ** 2)
    tm = np.arccos(zeta) / wd  # q'' = 0
    slope = wn / np.sqrt(1 - zeta ** 2) * np.exp(-zeta * wn * tm) * np.sin(wd * tm)
    qm = second_order(np.array([tm]), zeta, wn)[0]
    t1 = tm - qm / slope
    dt = 1.0 / slope
    ratio = np.exp(-np.pi * zeta / np.sqrt(1 - zeta ** 2))  # successive extrema ratio
    return t1, dt, ratio, ratio  # (t1, dt, dq1 = overshoot, dq2/dq1)


@pytest.mark.parametrize("zeta,wn", [(0.5, 4.0), (0.3, 10.0), (0.7, 2.0)])
def test_second_order_analytic(zeta, wn):
    t = np.arange(0.0, 40.0 / (zeta * wn), 1e-3)
    m = step_metrics(t, 2.0 * second_order(t, zeta, wn))
    t1, dt, over, ratio = second_order_expected(zeta, wn)
    assert m.t1 == pytest.approx(t1, abs=2e-6)
    assert m.dt == pytest.approx(dt, rel=1e-5)
    assert m.t2 == pytest.approx(t1 + dt, rel=1e-5)
    assert m.dq1 == pytest.approx(2.0 * over, rel=1e-5)
    assert m.dq2_dq1 == pytest.approx(ratio, rel=1e-4)
    assert m.q_ss == pytest.approx(2.0, rel=1e-6)


def test_pure_delay_shifts_t1_only():
    zeta, wn, tau = 0.5, 4.0, 0.05
    t = np.arange(0.0, 20.0, 1e-3)
    m0 = step_metrics(t, second_order(t, zeta, wn))
    m = step_metrics(t, second_order(t, zeta, wn, tau=tau))
    assert m.t1 - m0.t1 == pytest.approx(tau, abs=2e-6)
    assert m.dt == pytest.approx(m0.dt, rel=1e-6)
    assert m.dq2_dq1 == pytest.approx(m0.dq2_dq1, rel=1e-6)


def test_sub_percent_overshoot_is_not_rated():
    """zeta 0.9: overshoot 0.15 % of the step, below the q_ss resolution -> no overshoot;
    zeta 0.8 (1.5 %) and an explicit peak_tol still give the analytic ratio."""
    for zeta, counted in ((0.9, False), (0.8, True)):
        t = np.arange(0.0, 40.0 / (zeta * 4.0), 1e-3)
        q = second_order(t, zeta, 4.0)
        ratio = second_order_expected(zeta, 4.0)[3]
        m = step_metrics(t, q)
        assert m.dq2_dq1 == (pytest.approx(ratio, rel=1e-4) if counted else 0.0)
        assert step_metrics(t, q, peak_tol=1e-4).dq2_dq1 == pytest.approx(ratio, rel=1e-3)


def test_first_order_no_overshoot():
    T = 0.4
    t = np.arange(0.0, 10.0, 1e-3)
    m = step_metrics(t, 1 - np.exp(-t / T))
    assert m.t1 == pytest.approx(0.0, abs=1e-6)
    assert m.dt == pytest.approx(T, rel=1e-5)
    assert m.dq1 == 0.0 and m.dq2_dq1 == 0.0


def test_first_order_with_delay():
    """Max slope at the kink: t1 = tau to within one sample."""
    T, tau, h = 0.4, 0.1, 1e-3
    t = np.arange(0.0, 10.0, h)
    m = step_metrics(t, 1 - np.exp(-np.maximum(t - tau, 0) / T))
    assert abs(m.t1 - tau) <= 1.5 * h
    assert m.dt == pytest.approx(T, rel=5e-3)


def test_negative_step_and_step_time_offset():
    zeta, wn = 0.5, 4.0
    t = np.arange(-1.0, 20.0, 1e-3)
    q = np.where(t < 0.5, 0.3, 0.3 - 0.2 * second_order(t - 0.5, zeta, wn))
    m = step_metrics(t, q, t_step=0.5)
    t1, dt, over, ratio = second_order_expected(zeta, wn)
    assert m.t1 == pytest.approx(t1, abs=2e-6)
    assert m.dt == pytest.approx(dt, rel=1e-5)
    assert m.dq2_dq1 == pytest.approx(ratio, rel=1e-4)
    assert m.max_slope < 0 and m.q0 == pytest.approx(0.3)


def test_true_airspeed_and_limits():
    # ISA at 15000 ft: T = 258.43 K, a = 322.2 m/s = 1057 ft/s
    vt = true_airspeed_fps(0.6, 15000 * 0.3048)
    assert vt == pytest.approx(0.6 * np.sqrt(1.4 * 287.05287 * (288.15 - 0.0065 * 4572.0)) / 0.3048, rel=1e-9)
    assert vt == pytest.approx(634.4, abs=0.5)
    lim = level_limits(vt)
    assert lim["dt_max"][1] == pytest.approx(500 / vt) and lim["dt_min"][2] == pytest.approx(3.2 / vt)


def test_levels_and_failure_reporting():
    vt = 634.4
    # the paper's reference model 16/(s^2+4s+16): t1 = 0.095 s analytically
    t = np.arange(0.0, 15.0, 1e-3)
    m = step_metrics(t, second_order(t, 0.5, 4.0))
    a = assess(m, vt)
    t1, dt, _, ratio = second_order_expected(0.5, 4.0)
    # ratio e^{-pi/sqrt(3)} = 0.163 <= 0.30 ; t1 < 0.12 ; dt = 0.453 s within [9/VT, 500/VT] = [0.014, 0.788]
    assert a.level == 1 and a.failures == []
    # a delay of 0.05 s pushes t1 (0.095 s without) over 0.12 s but not over 0.17 s (Level 2)
    md = step_metrics(t, second_order(t, 0.5, 4.0, tau=0.05))
    ad = assess(md, vt)
    assert ad.level == 2
    assert len(ad.failures) == 1 and ad.failures[0].startswith("t1 = ")
    fail = [c for c in ad.checks if c.level == 1 and not c.passed][0]
    assert fail.margin == pytest.approx(0.12 - (t1 + 0.05), abs=1e-5)
    assert "FAILS by" in ad.failures[0]
    # lightly damped: ratio 0.73 > 0.60 -> Level 3
    m3 = step_metrics(np.arange(0, 60, 1e-3), second_order(np.arange(0, 60, 1e-3), 0.1, 4.0))
    a3 = assess(m3, vt)
    assert a3.level == 3 and any(f.startswith("dq2_dq1") for f in a3.failures)
    hq = handling_qualities(t, second_order(t, 0.5, 4.0), 0.6, 4572.0)
    assert hq.level == 1 and hq.as_dict()["level"] == 1


def test_bad_inputs():
    t = np.linspace(0, 5, 500)
    q = second_order(t, 0.5, 4.0)
    with pytest.raises(DataError, match="same length"):
        step_metrics(t, q[:-1])
    qn = q.copy()
    qn[10] = np.nan
    with pytest.raises(DataError, match="NaN.*index 10"):
        step_metrics(t, qn)
    with pytest.raises(DataError, match="too short"):
        step_metrics(t[:5], q[:5], min_samples=20)
    with pytest.raises(DataError, match="not settled"):
        step_metrics(t[:60], q[:60])
    with pytest.raises(DataError, match="increasing"):
        step_metrics(t[::-1], q)
    with pytest.raises(DataError, match="amplitude"):
        step_metrics(t, np.zeros_like(t))
    with pytest.raises(DataError, match="t_step"):
        step_metrics(t, q, t_step=10.0)
    with pytest.raises(DataError, match="mach"):
        true_airspeed_fps(float("nan"), 1000.0)


@settings(max_examples=25, deadline=None)
@given(zeta=st.floats(0.2, 0.9), wn=st.floats(1.0, 12.0), amp=st.floats(0.01, 5.0))
def test_property_second_order(zeta, wn, amp):
    t = np.arange(0.0, 30.0 / (zeta * wn), 2e-3)
    # peak_tol below the smallest overshoot here (0.34 % at zeta 0.9): the analytic ratio is
    # what is checked; the default 1 % threshold has its own test
    m = step_metrics(t, amp * second_order(t, zeta, wn), peak_tol=1e-4)
    t1, dt, over, ratio = second_order_expected(zeta, wn)
    assert m.t1 == pytest.approx(t1, abs=1e-4 / wn + 1e-6)
    assert m.dt == pytest.approx(dt, rel=1e-4)
    assert m.dq2_dq1 == pytest.approx(ratio, rel=2e-3, abs=1e-6)


def test_step_grid_figure(tmp_path):
    from lpv_design.handling_plots import plot_step_grid

    t = np.arange(0.0, 8.0, 5e-3)
    cases = []
    for mach in (0.4, 0.6):
        for h in (1524.0, 4572.0):
            q = second_order(t, 0.4 + 0.2 * mach, 4.0)
            cases.append({"mach": mach, "altitude_m": h, "t": t, "q": q,
                          "assessment": handling_qualities(t, q, mach, h)})
    out = tmp_path / "steps.png"
    fig = plot_step_grid(cases, path=str(out))
    assert out.stat().st_size > 1000
    assert sum(ax.get_visible() for ax in fig.axes) == 4
    with pytest.raises(ValueError, match="empty"):
        plot_step_grid([])
