"""Fixed-step F-16 plant stepping (F16Plant) and the offline simulation."""

import math

import numpy as np
import pytest

from lpv_design.models.actuators import FirstOrderActuator
from lpv_design.models.f16 import F16Model
from lpv_design.models.f16_sim import F16Plant, rk4_step_book, simulate
from lpv_design.models.f16_trim import trim_level
from lpv_design.models.sensors import pitch_rate_sensor


@pytest.fixture(scope="module")
def trim():
    m = F16Model(0.30)
    return m, trim_level(m, mach=0.6, altitude_m=4572.0)


def test_trimmed_plant_stays_at_trim(trim):
    plant, tp = F16Plant.trimmed(0.6, 4572.0)
    for _ in range(500):
        plant.step(tp.elevator_rad)
    d = plant.x - tp.x
    assert np.abs(d[[0, 1, 2, 3, 6]]).max() < 1e-9 and abs(d[4]) < 1e-6
    assert d[5] == pytest.approx(5.0 * tp.vt_mps, rel=1e-9)
    assert plant.t == pytest.approx(5.0) and plant.mach == pytest.approx(0.6, abs=1e-9)


def test_plant_steps_equal_simulate_sample_for_sample(trim):
    m, tp = trim
    cmds = tp.elevator_rad + np.radians(np.where(np.arange(300) >= 50, -1.0, 0.0))
    res = simulate(m, tp.x, tp.throttle, cmds, 3.0, elevator0=tp.elevator_rad,
                   sensor=pitch_rate_sensor(noise_std=1e-3, seed=5))
    plant = F16Plant(m, sensor=pitch_rate_sensor(noise_std=1e-3, seed=5))
    plant.reset(tp.x, tp.throttle, tp.elevator_rad)
    for k, c in enumerate(cmds):
        plant.step(c)
        np.testing.assert_array_equal(plant.x, res.x[k + 1])
        assert plant.elevator == res.elevator[k + 1] and plant.q_meas == res.q_meas[k + 1]
    assert plant.state_vector().shape == (len(F16Plant.STATE_LAYOUT),)


def test_rk4_is_fourth_order(trim):
    """Without actuator dynamics (fixed deflection): error(dt)/error(dt/2) ~ 16."""
    m, tp = trim
    el = math.degrees(tp.elevator_rad) - 0.5
    s0 = [tp.x[0] / 0.3048, tp.x[1], tp.x[2], tp.x[3], tp.x[4] / 0.3048, 0.0, tp.x[6]]

    def run(dt):
        s = list(s0)
        for _ in range(int(round(2.0 / dt))):
            s = rk4_step_book(m, s, tp.throttle, el, dt)
        return np.array([s[1], s[3]])
    ref = run(0.0025 / 4)
    e1 = np.abs(run(0.02) - ref).max()
    e2 = np.abs(run(0.01) - ref).max()
    assert 10 < e1 / e2 < 22


def test_actuator_lag_delays_response(trim):
    m, tp = trim
    step = tp.elevator_rad - math.radians(1.0)
    fast = simulate(m, tp.x, tp.throttle, step, 0.5, elevator0=tp.elevator_rad,
                    actuator=FirstOrderActuator(bandwidth=1000.0, rate_limit=1e3))
    slow = simulate(m, tp.x, tp.throttle, step, 0.5, elevator0=tp.elevator_rad)
    assert fast.state("q")[10] > slow.state("q")[10] > 0


def test_plant_errors():
    p = F16Plant()
    with pytest.raises(RuntimeError, match="reset"):
        p.step(0.0)
    with pytest.raises(ValueError, match="x0 must be 7"):
        p.reset(np.zeros(6), 0.5, 0.0)
    with pytest.raises(ValueError, match="dt="):
        F16Plant(dt=0.0)
