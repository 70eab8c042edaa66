"""ROS-free plant simulation and pilot profiles (sim_nodes/plant_sim.py, sim_nodes/profiles.py)."""

import math

import control
import numpy as np
import pytest
import scipy.signal

from lpv_design.errors import DataError
from lpv_design.problems.f16_pitch import FT, paper_coefficients, short_period_matrices
from lpv_design.models.actuators import FirstOrderActuator
from lpv_design.models.f16 import F16Model
from lpv_design.models.f16_sim import simulate
from lpv_design.models.f16_trim import trim_level
from lpv_design.models.sensors import pitch_rate_sensor
from sim_nodes.plant_sim import STATE_LAYOUT, PlantConfig, PlantSim
from sim_nodes.profiles import Profile, make_profile, read_csv_table


def test_f16_plant_matches_f16_sim_simulate():
    """The plant's stepping order equals lpv_design.models.f16_sim.simulate (written separately)."""
    n = 200
    cmds = -0.0336 + 0.01 * np.sin(np.arange(n) * 0.05)
    plant = PlantSim(PlantConfig(model="f16", noise_std=1e-3, seed=5))
    qs = [plant.output().pitch_rate]
    for c in cmds:
        qs.append(plant.step(c).pitch_rate)
    model = F16Model(0.30)
    tp = trim_level(model, mach=0.6, altitude_m=4572.0)
    ref = simulate(model, tp.x, tp.throttle, cmds, n * 0.01, dt=0.01,
                   actuator=FirstOrderActuator(), sensor=pitch_rate_sensor(noise_std=1e-3, seed=5),
                   elevator0=tp.elevator_rad)
    np.testing.assert_allclose(qs, ref.q_meas, rtol=0, atol=1e-15)
    out = plant.output()
    assert len(out.state) == len(STATE_LAYOUT)
    assert out.state[STATE_LAYOUT.index("altitude_m")] == pytest.approx(ref.x[-1, 4], abs=1e-9)
    assert out.mach == pytest.approx(ref.mach[-1], abs=1e-12)


def test_f16_plant_holds_trim():
    plant = PlantSim(PlantConfig(model="f16"))
    for _ in range(300):
        out = plant.step(plant.trim_elevator)
    assert abs(out.pitch_rate) < 1e-6
    assert out.mach == pytest.approx(0.6, abs=1e-5)


def test_paper_lpv_plant_matches_c2d_of_the_paper_polynomials():
    cfg = PlantConfig(model="f16_paper_lpv", mach=0.7, altitude_m=3000.0, lpv_trim="zero",
                      sensor_corner=math.inf)
    plant = PlantSim(cfg)
    rng = np.random.default_rng(1)
    cmds = rng.uniform(-0.05, 0.05, 150)
    defl, q = [], [plant.output().pitch_rate]
    for c in cmds:
        defl.append(plant.actuator.position)       # held over the step
        q.append(plant.step(c).pitch_rate)
    A, B, C, D = short_period_matrices(paper_coefficients(0.7, 3000.0 / FT))
    d = control.c2d(control.ss(A, B, C, D), 0.01, method="zoh")
    _, y, _ = scipy.signal.dlsim((d.A, d.B, d.C, d.D, 0.01), np.array(defl)[:, None])
    # q is output 0; the plant's q at k+1 is the dlsim state response shifted by one
    _, _, x = scipy.signal.dlsim((d.A, d.B, d.C, d.D, 0.01), np.r_[defl, 0.0][:, None])
    np.testing.assert_allclose(q, x[:, 1], atol=1e-12)


def test_paper_lpv_plant_prescribed_sweep_and_f16_trim():
    cfg = PlantConfig(model="f16_paper_lpv", mach=0.45, altitude_m=2000.0, mach_rate=0.01,
                      climb_rate=100.0)
    plant = PlantSim(cfg)
    for _ in range(1000):
        out = plant.step(plant.trim_elevator)
    assert out.mach == pytest.approx(0.55, abs=1e-9)
    assert out.altitude_m == pytest.approx(3000.0, abs=1e-6)
    # f16 trim table: bilinear value near a nonlinear trim (within table interpolation error)
    tp = trim_level(mach=0.55, altitude_m=3000.0)
    assert plant._lpv_trim(0.55, 3000.0) == pytest.approx(tp.elevator_rad, abs=2e-3)


def test_plant_config_validation():
    with pytest.raises(ValueError, match="model"):
        PlantConfig(model="hl21")
    with pytest.raises(ValueError, match="nanoseconds"):
        PlantConfig(dt=1e-10 / 3)
    with pytest.raises(ValueError, match="f16_paper_lpv"):
        PlantConfig(model="f16", mach_rate=0.1)
    with pytest.raises(ValueError, match="finite"):
        PlantSim(PlantConfig(model="f16_paper_lpv")).step(float("nan"))


def test_profiles_analytic():
    t = np.array([0.0, 0.99, 1.0, 1.5, 2.0, 2.5, 3.0, 4.0])
    assert list(Profile("step", 0.1, 1.0).sample(t)) == [0, 0, .1, .1, .1, .1, .1, .1]
    assert list(Profile("doublet", 0.1, 1.0, 1.0).sample(t)) == [0, 0, .1, .1, -.1, -.1, 0, 0]
    np.testing.assert_allclose(Profile("ramp", 0.2, 1.0, 2.0).sample(t),
                               [0, 0, 0, 0.05, 0.1, 0.15, 0.2, 0.2])
    ms = Profile("multisine", 0.3, 1.0, 10.0, (0.5, 1.0, 2.0))
    tt = np.linspace(1.0, 10.99, 4000)
    ref = 0.3 / math.sqrt(3) * sum(np.sin(2 * np.pi * f * (tt - 1.0) - np.pi * i * (i - 1) / 3)
                                   for i, f in enumerate((0.5, 1.0, 2.0), 1))
    np.testing.assert_allclose(ms.sample(tt), ref, atol=1e-12)
    assert ms(0.5) == 0.0 and ms(11.0) == 0.0


def test_csv_profile(tmp_path):
    p = tmp_path / "cmd.csv"
    p.write_text("t,q_cmd\n# comment\n0.0, 0.0\n1.0, 0.1\n3.0, -0.1\n")
    prof = make_profile("csv", start_s=0.5, csv_file=str(p))
    assert prof(0.0) == 0.0 and prof(1.5) == pytest.approx(0.1)
    assert prof(2.5) == pytest.approx(0.0) and prof(10.0) == pytest.approx(-0.1)
    bad = tmp_path / "bad.csv"
    bad.write_text("0, 0\n1, x\n")
    with pytest.raises(DataError, match=r"bad.csv:2"):
        read_csv_table(bad)
    bad.write_text("0, 0\n0, 1\n")
    with pytest.raises(DataError, match="not after"):
        read_csv_table(bad)
    with pytest.raises(DataError, match="cannot read"):
        read_csv_table(tmp_path / "missing.csv")
    with pytest.raises(ValueError, match="kind"):
        Profile("sawtooth")


def test_hl20_plant_holds_trim_and_answers_the_elevator():
    import math

    from sim_nodes.plant_sim import PlantConfig, PlantSim

    p = PlantSim(PlantConfig(model="hl20", mach=0.45))
    out = p.output()
    assert out.mach == pytest.approx(0.45) and out.altitude_m > 0
    q = [p.step(p.trim_elevator).state[6] for _ in range(100)]
    assert max(abs(v) for v in q) < 1e-3          # equilibrium glide: q stays ~0 rad/s
    q = [p.step(p.trim_elevator - math.radians(1.0)).state[6] for _ in range(100)]
    assert q[-1] > 0.01                           # trailing edge up: nose up
    with pytest.raises(ValueError, match="mach_rate"):
        PlantConfig(model="hl20", mach=0.45, mach_rate=0.01)


def test_hl20_plant_noise_is_seeded():
    from sim_nodes.plant_sim import PlantConfig, PlantSim

    runs = []
    for seed in (4, 4, 5):
        p = PlantSim(PlantConfig(model="hl20", mach=0.45, noise_std=1e-3, seed=seed))
        runs.append([p.step(p.trim_elevator).pitch_rate for _ in range(20)])
    assert runs[0] == runs[1] and runs[0] != runs[2]


@pytest.mark.parametrize("model, mach, alt", [("f16", 0.6, 4572.0), ("hl20", 0.45, 0.0)])
def test_nonlinear_models_publish_mach_altitude_and_dynamic_pressure(model, mach, alt):
    """Scheduling values of the built-in nonlinear plants (one topic each): Mach, altitude
    [m] and dynamic pressure [Pa], which must be 0.5 rho V^2 of the ISA (the models' own
    atmospheres are approximations: 1 %)."""
    from lpv_design.models.atmosphere import isa

    out = PlantSim(PlantConfig(model=model, mach=mach, altitude_m=alt)).output()
    s = out.scheduling
    assert set(s) == {"mach", "altitude", "dynamic_pressure"}
    assert s["mach"] == out.mach and s["altitude"] == out.altitude_m
    vt = out.state[3]
    assert s["dynamic_pressure"] == pytest.approx(0.5 * isa(s["altitude"]).density * vt ** 2,
                                                  rel=0.01)
