"""Time-domain finite-horizon validation with time-varying scheduling."""

import numpy as np
import pytest

from lpv_design.problems import validation_cases as cases
from lpv_design.validation import frequency as F
from lpv_design.validation import time_domain as TD
from sim_nodes.plant_sim import paper_lpv_sim_record

DT = 0.02


def _data(T, delta, seed=0, sigma=2e-4, ramp=True):
    m = cases.f16_uncertain_model()
    u = F.multisine(T, DT, np.arange(1, min(T // 2 - 1, 12)), np.deg2rad(1.0), seed=2)
    mach = np.linspace(0.55, 0.65, T) if ramp else np.full(T, 0.6)
    sched = {"mach": mach, "altitude": np.full(T, cases.ALT0_M)}
    y = cases.simulate_ltv(m, sched, delta, u, DT)[:, 0]
    y = y + sigma * np.random.default_rng(seed).standard_normal(T)
    return m, u, y, sched


def test_no_uncertainty_equals_least_squares_residual():
    # W_Delta = 0: gamma = min over x0 of ||y - yhat(x0)|| / W_w (closed form)
    T, wn = 40, 0.004
    m, u, y, sched = _data(T, {"elevator_eff": 0.2})
    prob = TD.horizon_problem(m, u, y, sched, DT, wdelta=0.0, wnoise=wn)
    Lw = prob.Lw.reshape(-1, prob.N)
    n = prob.n_states
    A, b = Lw[:, :n], Lw[:, -1]
    resid = b - A @ np.linalg.lstsq(A, b, rcond=None)[0]
    expected = np.linalg.norm(resid)
    nc = TD.validate_time_domain(prob, causal=False)
    assert nc.gamma == pytest.approx(expected, rel=1e-6)
    c = TD.validate_time_domain(prob, n_points=5)
    assert c.gamma == pytest.approx(expected, rel=2e-3)


def test_kelley_matches_interior_point_lmi():
    T = 20                                   # LMI of size 2 + 2*20 + 1 = 43
    m, u, y, sched = _data(T, {"elevator_eff": 0.2})
    prob = TD.horizon_problem(m, u, y, sched, DT, wdelta=0.2, wnoise=2 * 2e-4 * np.sqrt(T))
    points = [4, 9, 14, 19]
    g_nc = TD.gamma_noncausal(prob)[0] ** 2
    for g in [0.3 * g_nc, 0.9 * g_nc, 1.1 * g_nc, 3 * g_nc]:
        margin, _ = TD.certificate_at_sdp(prob, g, points)
        if abs(margin) < 1e-7:
            continue
        ok, _, _ = TD.certificate_at(prob, g, points)
        assert ok == (margin > 0), (g, margin)


def test_true_model_not_invalidated_wrong_ones_are():
    T = 60
    m, u, y, sched = _data(T, {"elevator_eff": 0.2})
    wn = 2 * 2e-4 * np.sqrt(T)
    good = TD.validate_time_domain(TD.horizon_problem(m, u, y, sched, DT, 0.2, wn), n_points=8)
    assert not good.invalidated and good.gamma <= 1.0
    assert good.gamma_upper >= good.gamma
    nc = TD.validate_time_domain(TD.horizon_problem(m, u, y, sched, DT, 0.2, wn), causal=False)
    assert nc.gamma <= good.gamma * (1 + 1e-6)            # causal constraints only add
    bad = TD.validate_time_domain(TD.horizon_problem(m, u, y, sched, DT, 0.05, wn), n_points=8)
    assert bad.invalidated and bad.gamma > 1.2
    # frozen-scheduling model used on ramped data: wrong dynamics -> invalidated at bound 0
    frozen = {k: np.full(T, v[0]) for k, v in sched.items()}
    wrong = TD.validate_time_domain(TD.horizon_problem(m, u, y, frozen, DT, 0.0, wn),
                                    causal=False)
    assert wrong.invalidated


def test_bad_schedule_raises():
    m, u, y, sched = _data(20, {})
    with pytest.raises(Exception, match="altitude"):
        TD.horizon_problem(m, u, y, {"mach": sched["mach"]}, DT)
    with pytest.raises(ValueError, match="wnoise"):
        TD.horizon_problem(m, u, y, sched, DT, wnoise=0.0)


def test_scheduled_manoeuvre_from_plant_sim():
    # independent simulator: PlantSim(f16_paper_lpv) accelerating M 0.5 -> 0.65 in 3 s,
    # +20 % elevator effectiveness; model = exact sampled structure with measured theta(t)
    T, noise = 300, 2e-5
    rec = paper_lpv_sim_record(1.2, T=T, mach=0.5, mach_rate=0.05, noise_std=noise,
                               amplitude=np.deg2rad(1.0))
    wn = 2 * noise * np.sqrt(T)
    steps = cases.paper_lpv_sim_steps(rec["mach"], rec["altitude"])
    z = np.zeros(4)                                   # replica reproduces the noise-free sim
    yy = []
    for k in range(T):
        A, B, C, _, _, _ = steps[k]
        yy.append((C @ z)[1])
        z = A @ z + B[:, 1] * 1.2 * rec["u"][k]
    assert np.max(np.abs(np.array(yy) - rec["y"])) < 6 * noise

    def level(st, wd):
        return TD.validate_time_domain(TD.horizon_problem_discrete(st, rec["u"], rec["y"], 0.01,
                                                                   wd, wn), n_points=6)
    good = level(steps, 0.2)
    assert not good.invalidated
    assert level(steps, 0.15).invalidated                 # 15 % cannot explain +20 %
    frozen = cases.paper_lpv_sim_steps(np.full(T, rec["mach"].mean()), rec["altitude"])
    assert level(frozen, 0.2).invalidated                 # ignoring theta(t) is wrong
