"""Discrete actuator and sensor models."""

import math

import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lpv_design.models.actuators import FirstOrderActuator, RateLimit, SampleDelay, Saturation
from lpv_design.models.sensors import FirstOrderSensor, pitch_rate_sensor

DEG = math.pi / 180
DT = 0.01


def test_small_step_follows_exact_first_order_response():
    act = FirstOrderActuator()
    y = act.simulate(np.full(100, 0.1 * DEG), DT)
    t = DT * np.arange(1, 101)
    np.testing.assert_allclose(y, 0.1 * DEG * (1 - np.exp(-20.2 * t)), rtol=1e-12, atol=1e-15)
    # same as python-control's ZOH discretisation of 20.2/(s+20.2)
    ld = control.c2d(act.linear_model(), DT, method="zoh")
    ref = control.forced_response(ld, T=np.arange(101) * DT, U=np.full(101, 0.1 * DEG)).outputs
    np.testing.assert_allclose(y, ref[1:], rtol=1e-9, atol=1e-15)


def test_rate_limit_gives_ramp():
    act = FirstOrderActuator()
    y = act.simulate(np.full(20, 10 * DEG), DT)
    # 20.2 * 10 deg = 202 deg/s >> 60 deg/s: ramp of 0.6 deg per step while far from target
    np.testing.assert_allclose(np.diff(np.concatenate([[0.0], y]))[:10], 60 * DEG * DT, rtol=1e-12)


def test_position_limit():
    act = FirstOrderActuator()
    y = act.simulate(np.full(500, 40 * DEG), DT)
    assert y.max() <= 25 * DEG + 1e-15
    assert y[-1] == pytest.approx(25 * DEG, rel=1e-9)
    act.reset(-90 * DEG)
    assert act.position == pytest.approx(-25 * DEG)


@settings(max_examples=30, deadline=None)
@given(cmds=st.lists(st.floats(-1.0, 1.0), min_size=1, max_size=200))
def test_limits_hold_for_any_command(cmds):
    act = FirstOrderActuator(position_limit=20 * DEG, rate_limit=50 * DEG)
    prev = 0.0
    for c in cmds:
        y = act.step(c, DT)
        assert abs(y) <= 20 * DEG + 1e-15
        assert abs(y - prev) <= 50 * DEG * DT * (1 + 1e-12)
        prev = y


def test_transport_delay_shifts_output():
    cmds = np.concatenate([np.zeros(5), np.full(50, 0.1 * DEG)])
    y0 = FirstOrderActuator().simulate(cmds, DT)
    y3 = FirstOrderActuator(delay=0.03).simulate(cmds, DT)
    np.testing.assert_allclose(y3[3:], y0[:-3], atol=1e-18)
    np.testing.assert_array_equal(y3[:8], 0.0)
    with pytest.raises(ValueError, match="not a whole number of steps"):
        FirstOrderActuator(delay=0.015).step(0.0, DT)


def test_reset_and_building_blocks():
    act = FirstOrderActuator()
    act.simulate(np.full(30, 5 * DEG), DT)
    act.reset(-2 * DEG)
    assert act.position == pytest.approx(-2 * DEG)
    assert act.step(-2 * DEG, DT) == pytest.approx(-2 * DEG)
    assert Saturation(-1, 2)(5) == 2 and Saturation(-1, 2)(-5) == -1
    assert RateLimit(10)(0.0, 5.0, 0.1) == pytest.approx(1.0)
    d = SampleDelay(0.02, initial=7.0)
    assert [d(v, DT) for v in (1, 2, 3)] == [7.0, 7.0, 1]
    with pytest.raises(ValueError, match="rate"):
        RateLimit(0)
    with pytest.raises(ValueError, match="bandwidth"):
        FirstOrderActuator(bandwidth=-1)


def test_sensor_noise_seeding():
    q = np.sin(np.linspace(0, 3, 300))
    a = pitch_rate_sensor(noise_std=1e-3, seed=42).measure(q, DT)
    b = pitch_rate_sensor(noise_std=1e-3, seed=42).measure(q, DT)
    c = pitch_rate_sensor(noise_std=1e-3, seed=43).measure(q, DT)
    np.testing.assert_array_equal(a, b)
    assert np.abs(a - c).max() > 1e-4
    s = pitch_rate_sensor(noise_std=1e-3, seed=42)
    s.measure(q, DT)
    s.reset(0.0)
    np.testing.assert_array_equal(s.measure(q, DT), a)


def test_sensor_noise_statistics_and_bias():
    s = FirstOrderSensor(corner=None, bias=0.01, noise_std=0.002, seed=1)
    y = s.measure(np.zeros(20000), DT)
    assert np.mean(y) == pytest.approx(0.01, abs=4 * 0.002 / math.sqrt(20000))
    assert np.std(y) == pytest.approx(0.002, rel=0.03)


def test_sensor_filter_is_exact_first_order_and_noise_off_by_default():
    s = pitch_rate_sensor()
    assert s.noise_std == 0.0
    y = s.measure(np.ones(50), DT)
    np.testing.assert_allclose(y, 1 - np.exp(-100.0 * DT * np.arange(1, 51)), rtol=1e-12)
    np.testing.assert_array_equal(y, pitch_rate_sensor().measure(np.ones(50), DT))
    with pytest.raises(ValueError, match="noise_std"):
        FirstOrderSensor(noise_std=-1)
