"""HL-20 longitudinal model, Delta channels, trim, LFT-LPV fit (paper 2, issue 7)."""

import json

import control
import numpy as np
import pytest

from lpv_design.errors import TrimError
from lpv_design.problems import hl20_longitudinal as P
from lpv_design.models import hl20 as H
from lpv_design.models.actuators import PadeDelay, SecondOrderActuator
from lpv_design.models.sensors import ColouredNoiseSensor

DEG = np.pi / 180


# --------------------------------------------------------------------- aero
def _poly_direct(entry, a_deg, col):
    """Independent evaluation of one TM-4302 polynomial column from the raw JSON basis strings."""
    total = 0.0
    for basis, row in zip(entry["basis"], entry["P"]):
        if "b" in basis:            # sideslip terms, beta = 0
            continue
        power = 0 if basis == "1" else 1 if basis == "a" else int(basis.split("^")[1])
        total += row[col] * a_deg ** power
    return total


@pytest.mark.parametrize("alpha_deg,de_deg,mach", [(0.0, 0.0, 0.3), (10.0, -5.0, 0.45), (17.5, 7.0, 0.6),
                                                   (-2.0, 12.0, 0.2), (25.0, -20.0, 0.5)])
def test_aero_coefficients_equal_tm4302_polynomials(alpha_deg, de_deg, mach):
    raw = json.loads(H.DATA_FILE.read_text())
    sbk = 15.0
    k = 0.6 - 0.5 * mach
    dfp, dfm = sbk + k * de_deg, -sbk + k * de_deg      # lower (df+) and upper (df-) flaps, deg
    want = []
    for col, name in enumerate(("CN", "Cm", "CA")):
        c = [i for i, n in enumerate(raw["basic"]["columns"]) if n.startswith(name)][0]
        v = _poly_direct(raw["basic"], alpha_deg, c)
        v += _poly_direct(raw["elevator_symmetric_wing_flap"], alpha_deg, c) * de_deg
        v += _poly_direct(raw["body_flap_positive"], alpha_deg, c) * dfp
        v += _poly_direct(raw["body_flap_negative"], alpha_deg, c) * dfm
        want.append(v)
    got = H.aero_body_coefficients(alpha_deg * DEG, de_deg * DEG, mach, sbk * DEG)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-14)


def test_aero_spot_values_by_hand():
    # alpha = 0, no surfaces: the constant terms of the basic airframe (TM-4302 eq. 13-14)
    cn, cm, ca = H.aero_body_coefficients(0.0, 0.0, 0.3, speed_brake=0.0)
    assert (cn, cm, ca) == pytest.approx((-0.09025, 0.02632, 0.07362), abs=1e-15)
    # pitch damping: linear interpolation in Table A11 (node and midpoint)
    ad = H.load_aero()
    assert H._interp(ad.cmq_alpha_deg, ad.cmq, 10.0) == pytest.approx(-0.116)
    assert H._interp(ad.cmq_alpha_deg, ad.cmq, 11.0) == pytest.approx(0.5 * (-0.116 - 0.176))


def test_mass_properties_si():
    mp = H.nominal_mass_properties()
    assert mp.mass == pytest.approx(19100 * 0.45359237, rel=1e-6)
    assert mp.iyy == pytest.approx(33594 * 1.3558179483, rel=1e-6)
    assert mp.dx == pytest.approx(0.015 * 28.24 * 0.3048, rel=1e-9)


# --------------------------------------------------------------------- Delta channels
def test_lft_nonlinear_model_matches_direct_perturbed_model():
    x = np.array([0.02, 13 * DEG, 140.0, -18 * DEG, H.R_EARTH + 5000.0])
    u = np.array([-3 * DEG])
    xd0, y0 = H.dynamics(x, u)
    xd1, y1, _ = H.lft_dynamics(x, u, np.zeros(H.N_CHANNELS))
    np.testing.assert_allclose(xd1, xd0, rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(y1, y0, rtol=1e-14, atol=1e-15)
    rng = np.random.default_rng(1)
    for _ in range(5):
        d = dict(zip(H.UNCERTAIN_PARAMETERS, rng.uniform(-1, 1, 8)))
        xd, y = H.dynamics(x, u, d)
        xl, yl, _ = H.solve_lft_loop(x, u, d)
        np.testing.assert_allclose(xl, xd, rtol=1e-11, atol=1e-13)
        np.testing.assert_allclose(yl, y, rtol=1e-11, atol=1e-13)


def test_ycg_channel_is_identically_zero_and_block_sizes():
    sys = P.lft_lti(P.trim(0.45))
    assert [(b.name, b.size) for b in sys.blocks] == list(H.channel_counts().items())
    assert sys.n_block_in == 15 and sys.nstates == 5 and sys.ninputs == 1 and sys.noutputs == 8
    k = list(H.UNCERTAIN_PARAMETERS).index("ycg")     # ycg is the 2nd channel
    assert k == 1 and not np.any(sys.B[:, 1]) and not np.any(sys.C[1]) and not np.any(sys.D[1])


def test_complex_step_jacobian_matches_central_differences():
    tp = P.trim(0.4)
    A, B, C, D = P.linearize_direct(tp.x, tp.u, P.uniform_delta(0.3))
    steps = np.array([1e-6, 1e-6, 1e-3, 1e-6, 20.0])
    fd = np.zeros_like(A)
    for j in range(5):
        xp, xm = tp.x.copy(), tp.x.copy()
        xp[j] += steps[j]
        xm[j] -= steps[j]
        fd[:, j] = (H.dynamics(xp, tp.u, P.uniform_delta(0.3))[0] - H.dynamics(xm, tp.u, P.uniform_delta(0.3))[0]) \
            / (2 * steps[j])
    np.testing.assert_allclose(A, fd, rtol=1e-5, atol=1e-9)


@pytest.mark.parametrize("mach", [0.35, 0.55])
def test_lft_closure_equals_direct_perturbed_linearisation(mach):
    rows = P.closure_check(mach, values=(0.2, -0.2, 0.4, -0.4), random_directions=4, seed=3)
    assert len(rows) == 8
    for r in rows:
        assert r["max_rel_error"] < 1e-6, r
        # the perturbation really moves the poles (the check is not vacuous)
        moved = P.match_eigenvalues(r["eig_nominal"], r["eig_direct"])[2]
        assert moved.max() > 1e-3


def test_close_delta_equals_explicit_upper_lft_formula():
    sys = P.lft_lti(P.trim(0.5))
    d = P.uniform_delta(-0.4)
    dv = H.channel_delta_vector(d)
    nb = H.N_CHANNELS
    A, B, C, D = sys.A, sys.B, sys.C, sys.D
    Dl = np.diag(dv)
    K = Dl @ np.linalg.inv(np.eye(nb) - D[:nb, :nb] @ Dl)
    A_cl = A + B[:, :nb] @ K @ C[:nb]
    np.testing.assert_allclose(P.close_delta(sys, d)[0], A_cl, rtol=1e-12, atol=1e-14)


# --------------------------------------------------------------------- trim
def test_trim_table_along_trajectory():
    for m in P.MACH_GRID:
        tp = P.trim(m)
        assert np.max(np.abs(tp.residual)) < 1e-9
        assert tp.x[0] == 0.0 and -30 * DEG < tp.x[3] < 0
        assert P.ALPHA_RANGE_DEG[0] < np.rad2deg(tp.x[1]) < P.ALPHA_RANGE_DEG[1]
        xd, _ = H.dynamics(tp.x, tp.u)          # independent: equilibrium of the model itself
        assert abs(xd[0]) < 1e-9 and abs(xd[2]) < 1e-8 and abs(xd[3]) < 1e-9
        assert xd[4] == pytest.approx(tp.x[2] * np.sin(tp.x[3]))


def test_trim_failure_message_names_condition_and_residual():
    low_slow = P.ReferenceTrajectory(mach_low=0.1, mach_high=0.2, h_low=15000.0, slope=0.0)
    with pytest.raises(TrimError, match=r"mach=0\.1, h=15000\.0 m.*residual \[q', V'/g, gamma'\]"):
        P.trim(0.1, low_slow)
    with pytest.raises(ValueError, match=r"mach=0\.7 outside the reference trajectory"):
        P.trim(0.7)


# --------------------------------------------------------------------- actuators / sensors
def test_pade_delay_phase_is_analytic():
    T = 0.005
    pade = PadeDelay(T)
    w = np.array([0.1, 1.0, 10.0, 100.0, 400.0, 2000.0])
    resp = np.asarray(pade.linear_model()(1j * w))
    np.testing.assert_allclose(np.abs(resp), 1.0, rtol=1e-12)                 # all-pass
    np.testing.assert_allclose(np.angle(resp), -2 * np.arctan(w * T / 2), atol=1e-12)
    assert np.angle(resp[0]) == pytest.approx(-w[0] * T, rel=1e-6)           # pure delay at low w
    assert np.angle(pade.linear_model()(1j * 2 / T)) == pytest.approx(-np.pi / 2)


def test_pade_delay_stepping_is_exact_for_held_input():
    T, dt = 0.005, 0.001
    pade = PadeDelay(T)
    y = np.array([pade.step(1.0, dt) for _ in range(20)])
    t = dt * np.arange(1, 21)
    np.testing.assert_allclose(y, 1.0 - 2.0 * np.exp(-2.0 * t / T), atol=1e-12)   # unit-step response


def test_second_order_actuator_limits_and_linear_model():
    act = SecondOrderActuator(wn=30.0, zeta=0.7, position_limit=100.0, rate_limit=1e9)
    dt = 1e-4
    y = act.simulate(np.full(3000, 0.1), dt)
    t, ref = control.step_response(act.linear_model() * 0.1, T=dt * np.arange(3001))
    assert np.max(np.abs(y - ref[1:])) < 2e-4         # ZOH of the Padé input: O(dt) error
    act = SecondOrderActuator(position_limit=10 * DEG, rate_limit=20 * DEG)
    y = act.simulate(np.full(400, 1.0), 0.01)
    assert np.max(y) <= 10 * DEG + 1e-9 and y[-1] == pytest.approx(10 * DEG, abs=1e-6)
    assert np.max(np.diff(y)) <= 20 * DEG * 0.01 * 1.5   # rate-limited (Padé can add a small overshoot)


def test_sensor_noise_seeding_and_sample_time():
    def run(seed):
        s = ColouredNoiseSensor(corner=1e6, noise_power=1e-4, noise_sample_time=0.01, seed=seed)
        return s.measure(np.zeros(2000), 0.001), s
    a, s = run(7)
    b, _ = run(7)
    c, _ = run(8)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)
    s.reset()
    np.testing.assert_array_equal(s.measure(np.zeros(2000), 0.001), a)
    # with a very fast filter the output follows the held samples: constant over 10 steps of 1 ms
    blocks = a.reshape(-1, 10)
    assert np.allclose(blocks, blocks[:, :1], atol=1e-12)
    samples = blocks[:, 0]
    assert len(np.unique(samples)) == 200
    assert np.var(samples) == pytest.approx(1e-4 / 0.01, rel=0.25)      # band-limited noise power
    assert ColouredNoiseSensor(noise_power=0.0, bias=0.3).measure(np.zeros(5), 0.01)[-1] == pytest.approx(0.3)


# --------------------------------------------------------------------- LFT-LPV model
@pytest.fixture(scope="module")
def models():
    fam = P.build_family()
    return {k: P.fit_lpv(k, family=fam) for k in (2, 3)}


def test_lpv_lft_equals_its_polynomial(models):
    from lpv_design.modeling.polynomial import evaluate_polynomial

    mdl = models[2]
    blk = P.mach_block()
    ref_sys = P.lft_lti(P.trim(0.45))
    nb = ref_sys.n_block_in
    for mach in (0.31, 0.42, 0.58):
        Mpoly = evaluate_polynomial(mdl.fit.coefficients, [float(blk.normalize(mach))])
        for d in ({}, P.uniform_delta(0.2)):
            dv = H.channel_delta_vector(d)
            A, B, C, D = Mpoly[:5, :5], Mpoly[:5, 5:], Mpoly[5:, :5], Mpoly[5:, 5:]
            K = np.diag(dv) @ np.linalg.inv(np.eye(nb) - D[:nb, :nb] @ np.diag(dv))
            A_want = A + B[:, :nb] @ K @ C[:nb]
            A_got = P.evaluate_lpv(mdl.lft, mach, d)[0]
            np.testing.assert_allclose(A_got, A_want, rtol=1e-7, atol=1e-9)


def test_lpv_fit_orders_and_eigenvalue_errors(models):
    errs = {}
    for k, mdl in models.items():
        assert mdl.reduced["mach"] < mdl.unreduced["mach"]
        assert mdl.reduced["ycg"] == 0 and mdl.reduced["mass"] == 4
        g = P.eigen_errors(mdl.lft, P.MACH_GRID, P.VALIDATION_DELTAS)
        o = P.eigen_errors(mdl.lft, P.MACH_OFF_GRID, P.VALIDATION_DELTAS)
        errs[k] = (max(r["max_rel_error"] for r in g), max(r["max_rel_error"] for r in o))
    assert errs[3][0] <= errs[2][0] and errs[3][1] <= errs[2][1]
    assert errs[3][0] < 0.05 and errs[3][1] < 0.05
    assert errs[2][0] < 0.2


def test_model_cli_json(tmp_path, capsys):
    from lpv_design.cli import main
    from lpv_design.io import read_lft

    out = tmp_path / "hl20.yaml"
    rc = main(["model", "hl20", "--fit-order", "2", "--out", str(out), "--json"])
    assert rc == 0
    d = json.loads(capsys.readouterr().out)
    assert {"kind", "states", "inputs", "outputs", "blocks", "order", "mach_grid", "eig_max_rel_error"} <= set(d)
    assert d["states"] == list(H.STATES)
    assert set(d["eig_max_rel_error"]) == {"grid", "off_grid"}
    blocks = {b["name"]: b["size"] for b in d["blocks"]}
    assert blocks["mach"] == d["mach_repetitions"] and "ycg" not in blocks
    f = read_lft(out)
    assert [b.name for b in f.lft.blocks] == [b["name"] for b in d["blocks"]]
    A = P.evaluate_lpv(f.lft, 0.45)[0]
    np.testing.assert_allclose(A, P.evaluate_lpv(P.fit_lpv(2).lft, 0.45)[0], rtol=1e-12, atol=1e-14)


@pytest.fixture(scope="module")
def figure_data(models):
    from lpv_design.problems import hl20_figures as F

    return F.compute_all({"LPV-2": models[2], "LPV-3": models[3]})


def test_figure_data(figure_data):
    # the figure data are the validated numbers: closure exact, LPV poles close to LTI
    assert max(r["max_rel_error"] for r in figure_data["closure"].values()) < 1e-6
    modes = figure_data["modes"]
    assert modes["LTI"]["poles"].shape == (25, 5)
    rel = np.abs(modes["LPV-3"]["poles"] - modes["LTI"]["poles"]) / np.abs(modes["LTI"]["poles"])
    assert rel.max() < 0.05
    fr = figure_data["freq"]
    q = fr[0.45]["LTI"][0]
    assert np.max(np.abs(fr[0.45]["LPV-3"][0] - q) / q) < 0.05     # |q / delta_ele| within 5 %


@pytest.mark.slow
def test_figures_written(tmp_path, figure_data):
    from lpv_design.problems import hl20_figures as F

    paths = F.write_figures(tmp_path, figure_data)
    assert len(paths) == 5
    for p in paths.values():
        assert p.stat().st_size > 10_000 and p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


# --------------------------------------------------------------------- nonlinear simulation
def test_simulator_holds_trim_and_matches_linearisation_for_small_steps():
    from lpv_design.models.hl20_sim import HL20Simulator, simulate

    tp = P.trim(0.45)
    base = simulate(HL20Simulator.at_trim(tp), np.full(300, tp.u[0]))
    np.testing.assert_allclose(base["surfaces"][:, 0], tp.u[0], atol=1e-12)   # wing flaps at rest
    # body flaps follow the mixer's Mach gain as the glide slowly changes Mach
    assert np.max(np.abs(base["surfaces"] - base["surfaces"][0])) < 0.01 * DEG
    assert np.max(np.abs(base["x"][:, 0])) < 2e-3       # glide: only the slow density change acts
    step = 0.05 * DEG
    r = simulate(HL20Simulator.at_trim(tp), np.full(300, tp.u[0] + step))
    A, B, _, _ = P.linearize_direct(tp.x, tp.u)
    G = control.ss(A, B, np.eye(5), 0) * SecondOrderActuator().linear_model()
    _, yl = control.step_response(G * step, T=r["t"])
    dq = r["x"][:, 0] - base["x"][:, 0]
    assert np.max(np.abs(dq - yl[0, 0])) < 0.06 * np.max(np.abs(yl[0, 0]))


def test_simulator_sensor_noise_is_seeded():
    from lpv_design.models.hl20_sim import HL20Simulator, simulate

    tp = P.trim(0.5)
    runs = [simulate(HL20Simulator.at_trim(tp, noise_power={"q": 1e-8}, seed=s), np.full(50, tp.u[0]))["y"]
            for s in (4, 4, 5)]
    np.testing.assert_array_equal(runs[0], runs[1])
    assert not np.allclose(runs[0][:, 0], runs[2][:, 0])
    np.testing.assert_array_equal(runs[0][:, 1:], runs[2][:, 1:])   # only q is noisy
    with pytest.raises(ValueError, match="unknown outputs \\['qq'\\]"):
        HL20Simulator.at_trim(tp, noise_power={"qq": 1.0})
