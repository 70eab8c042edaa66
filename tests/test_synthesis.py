"""Gain-scheduled H∞ synthesis (lpv_design.synthesis.lpv_hinf) against independent computations.

* LTI special case: γ_opt versus our own Riccati (DGKF) γ-bisection, and the
  controller's *achieved* closed-loop H∞ norm (Hamiltonian bisection and
  python-control's norm) versus the returned γ;
* scheduled random problems: verified by lpv_design.synthesis.verify;
* degenerate and infeasible cases raise specific errors with the numbers.
"""

from pathlib import Path

import control
import numpy as np
import pytest

from lpv_design.errors import InfeasibleError, ModelFileError, SynthesisError
from lpv_design.synthesis.lpv_hinf import (PlantData, augmented_plant, closed_loop_matrices,
                                           lpv_hinf, minimize_gamma, null_space)
from lpv_design.synthesis.plant import (closed_loop, controller_lft, plant_from_matrices,
                                        read_plant, scale_uncertainty_channels, write_plant)
from lpv_design.synthesis.riccati import hinf_norm, riccati_gamma_opt
from lpv_design.synthesis.verify import verify_controller

F16_WEIGHTS = Path(__file__).resolve().parents[1] / "params" / "f16_weights.yaml"


# ----------------------------------------------------------------------------- problems
def random_lti(seed, n=4, nd=2, nu=1, ne=2, ny=1, d11=True):
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n))
    B1, B2 = rng.standard_normal((n, nd)), rng.standard_normal((n, nu))
    C1, C2 = rng.standard_normal((ne, n)), rng.standard_normal((ny, n))
    D11 = 0.3 * rng.standard_normal((ne, nd)) if d11 else np.zeros((ne, nd))
    D12, D21 = rng.standard_normal((ne, nu)), rng.standard_normal((ny, nd))
    return A, B1, B2, C1, C2, D11, D12, D21


def textbook_mixed_sensitivity():
    """Skogestad & Postlethwaite Example 2.11 / §3.8: S/KS mixed sensitivity.

    G = 200/((10s+1)(0.05s+1)^2), W1 = (s/M + wb)/(s + wb A), M=1.5, wb=10,
    A=1e-4, W2 = 1, built with python-control's augw.
    """
    s = control.tf("s")
    G = 200 / ((10 * s + 1) * (0.05 * s + 1) ** 2)
    W1 = (s / 1.5 + 10) / (s + 10 * 1e-4)
    P = control.augw(control.ss(G), control.ss(W1), control.ss(control.tf([1.0], [1.0])))
    P = control.ss(P)
    A, B, C, D = (np.asarray(M) for M in (P.A, P.B, P.C, P.D))
    # inputs [w; u], outputs [z1; z2; v]
    return A, B[:, :1], B[:, 1:], C[:2], C[2:], D[:2, :1], D[:2, 1:], D[2:, :1]


def to_plant(A, B1, B2, C1, C2, D11, D12, D21):
    ny, nu = C2.shape[0], B2.shape[1]
    B = np.hstack([B1, B2])
    C = np.vstack([C1, C2])
    D = np.block([[D11, D12], [D21, np.zeros((ny, nu))]])
    return PlantData(A, B, C, D, (), B1.shape[1], nu, C1.shape[0], ny)


def achieved_norm(pd, res):
    K = res.controller
    Om = np.block([[K.A, K.B], [K.C, K.D]])
    Acl, Bcl, Ccl, Dcl = closed_loop_matrices(augmented_plant(pd), Om, K.A.shape[0])
    return hinf_norm(Acl, Bcl, Ccl, Dcl), (Acl, Bcl, Ccl, Dcl)


LTI_CASES = [("textbook", None)] + [("random", seed) for seed in range(10)]


@pytest.mark.parametrize("kind,seed", LTI_CASES)
def test_lti_agreement_with_riccati(kind, seed):
    mats = textbook_mixed_sensitivity() if kind == "textbook" else random_lti(seed)
    g_ric = riccati_gamma_opt(*mats)
    pd = to_plant(*mats)
    res = lpv_hinf(pd, delta=0.03)
    assert abs(res.gamma_opt / g_ric - 1) < 1e-2, (res.gamma_opt, g_ric)
    ach, (Acl, Bcl, Ccl, Dcl) = achieved_norm(pd, res)
    assert np.linalg.eigvals(Acl).real.max() < 0
    assert ach <= res.gamma * (1 + 1e-3), (ach, res.gamma)
    # the achieved norm can not beat the optimum (checks the norm routine and the claim)
    assert ach >= g_ric * (1 - 1e-3)
    pc = control.norm(control.ss(Acl, Bcl, Ccl, Dcl), p="inf")
    assert abs(pc / ach - 1) < 1e-4


def test_hinf_norm_matches_python_control():
    rng = np.random.default_rng(7)
    for _ in range(5):
        n = 5
        A = rng.standard_normal((n, n))
        A -= (np.linalg.eigvals(A).real.max() + 0.5) * np.eye(n)
        B, C, D = rng.standard_normal((n, 2)), rng.standard_normal((3, n)), rng.standard_normal((3, 2))
        ours = hinf_norm(A, B, C, D)
        ref = control.norm(control.ss(A, B, C, D), p="inf")
        assert abs(ours / ref - 1) < 1e-5


def test_bisection_matches_direct_sdp():
    pd = to_plant(*random_lti(3))
    g_sdp = minimize_gamma(pd, method="sdp").gamma
    g_bis = minimize_gamma(pd, method="bisection", rtol=1e-5).gamma
    assert abs(g_bis / g_sdp - 1) < 1e-3


def test_null_space_rank_deficient():
    M = np.array([[1.0, 2.0, 3.0], [2.0, 4.0, 6.0]])   # rank 1
    N = null_space(M)
    assert N.shape == (3, 2)
    assert np.abs(M @ N).max() < 1e-12
    assert np.allclose(N.T @ N, np.eye(2))
    assert null_space(np.zeros((0, 3))).shape == (3, 3)


def test_rank_deficient_d12_singular_problem():
    """D12 = 0 (singular problem, no Riccati solution): the LMIs still work."""
    A, B1, B2, C1, C2, D11, D12, D21 = random_lti(4)
    D12 = np.zeros_like(D12)
    C1 = np.vstack([C1, np.zeros((1, C1.shape[1]))])
    D11 = np.vstack([D11, np.zeros((1, D11.shape[1]))])
    D12 = np.vstack([D12, [[0.0]]])
    pd = to_plant(A, B1, B2, C1, C2, D11, D12, D21)
    with pytest.raises(SynthesisError, match="full column rank"):
        riccati_gamma_opt(A, B1, B2, C1, C2, D11, D12, D21)
    res = lpv_hinf(pd, delta=0.05)
    ach, _ = achieved_norm(pd, res)
    assert ach <= res.gamma * (1 + 1e-3)
    # regularising D12 can only help, so its Riccati optimum bounds ours from below
    D12r = D12.copy()
    D12r[-1, 0] = 1e-3
    assert res.gamma_opt >= riccati_gamma_opt(A, B1, B2, C1, C2, D11, D12r, D21) * (1 - 1e-2)


# ----------------------------------------------------------------------------- scheduled
def random_scheduled(seed, n=3, sizes=(1, 2), nd=1, nu=1, ne=1, ny=1, scale=0.3):
    rng = np.random.default_rng(seed)
    rt = sum(sizes)
    A = rng.standard_normal((n, n)) - np.eye(n)
    B = rng.standard_normal((n, rt + nd + nu))
    C = rng.standard_normal((rt + ne + ny, n))
    D = np.zeros((rt + ne + ny, rt + nd + nu))
    D[:rt, :rt] = scale * rng.standard_normal((rt, rt))
    D[:rt + ne, rt + nd:] = rng.standard_normal((rt + ne, nu))   # Dθ2, D12 (D2θ = 0)
    D[rt + ne:, rt:rt + nd] = rng.standard_normal((ny, nd))      # D21
    D[rt:rt + ne, rt:rt + nd] = 0.2 * rng.standard_normal((ne, nd))  # D11 != 0
    B[:, :rt] *= scale
    C[:rt] *= scale
    return PlantData(A, B, C, D, sizes, nd, nu, ne, ny)


@pytest.mark.parametrize("seed", [0, 1])
def test_scheduled_random_verified(seed):
    pd = random_scheduled(seed)
    res = lpv_hinf(pd)
    gp = plant_from_matrices(pd)
    K = controller_lft(res.controller, gp)
    rep = verify_controller(gp, K, res.gamma, n_grid=5)
    assert rep.passed, rep.as_dict()
    assert rep.all_stable and rep.analysis_certified and rep.sim_v_monotone
    assert res.gamma_opt <= rep.analysis_gamma * (1 + 1e-3)  # nothing beats the LMI optimum
    # a frozen LTI design at the worst grid point can only do better than the LPV bound
    assert rep.max_frozen_gain <= res.gamma * (1 + 1e-3)


def test_scheduling_not_needed_equals_lti():
    """Scheduling channels that touch nothing (Bθ = 0, Cθ = 0) leave γ_opt unchanged."""
    A, B1, B2, C1, C2, D11, D12, D21 = random_lti(5)
    r = 2
    n = A.shape[0]
    B = np.hstack([np.zeros((n, r)), B1, B2])
    C = np.vstack([np.zeros((r, n)), C1, C2])
    D = np.zeros((r + 3, r + 3))
    D[r:r + 2, r:r + 2], D[r:r + 2, r + 2:], D[r + 2:, r:r + 2] = D11, D12, D21
    g_s = minimize_gamma(PlantData(A, B, C, D, (r,), 2, 1, 2, 1)).gamma
    g_0 = riccati_gamma_opt(A, B1, B2, C1, C2, D11, D12, D21)
    assert abs(g_s / g_0 - 1) < 1e-2


def test_spec_normalization_verified_on_reduced_box():
    pd = random_scheduled(1)
    res = lpv_hinf(pd, normalization="spec", method="bisection")
    gp = plant_from_matrices(pd)
    K = controller_lft(res.controller, gp)
    rep = verify_controller(gp, K, res.gamma, n_grid=5, theta_range=1.0 / res.gamma,
                            simulate=False)
    assert rep.all_stable and rep.analysis_gamma <= res.gamma * (1 + 1e-3)


# ----------------------------------------------------------------------------- errors
def test_infeasible_unstabilisable():
    A = np.array([[1.0]])                   # unstable, and u does not reach it
    pd = PlantData(A, [[1.0, 0.0]], [[1.0], [1.0]], [[0.0, 1.0], [1.0, 0.0]], (), 1, 1, 1, 1)
    with pytest.raises(InfeasibleError, match=r"gamma <= 1e\+06"):
        lpv_hinf(pd)


def test_infeasible_scheduling_loop():
    """eθ = 2 dθ regardless of the controller: the envelope |θ| <= 1 cannot be covered."""
    A = np.array([[-1.0]])
    B = np.array([[0.0, 1.0, 1.0]])
    C = np.array([[0.0], [1.0], [1.0]])
    D = np.zeros((3, 3))
    D[0, 0] = 2.0
    pd = PlantData(A, B, C, D, (1,), 1, 1, 1, 1)
    with pytest.raises(InfeasibleError, match="infeasible"):
        minimize_gamma(pd)
    with pytest.raises(InfeasibleError):
        minimize_gamma(pd, method="bisection", gamma_max=1e3)


def test_bad_plant_errors():
    pd = to_plant(*random_lti(0))
    D = pd.D.copy()
    D[-1, -1] = 1.0
    with pytest.raises(SynthesisError, match="D22 must be 0"):
        lpv_hinf(PlantData(pd.A, pd.B, pd.C, D, (), 2, 1, 2, 1))
    with pytest.raises(SynthesisError, match="D has shape"):
        PlantData(pd.A, pd.B, pd.C, D[:, :-1], (), 2, 1, 2, 1)
    with pytest.raises(SynthesisError, match="delta must be"):
        lpv_hinf(pd, delta=-0.1)


# ----------------------------------------------------------------------------- plants/files
def test_plant_file_roundtrip_and_closed_loop(tmp_path):
    pd = random_scheduled(2)
    gp = plant_from_matrices(pd, centers=[0.6, 4572.0], half_ranges=[0.2, 3048.0])
    path = write_plant(tmp_path / "p.yaml", gp)
    gp2 = read_plant(path)
    assert gp2.partition == gp.partition
    assert np.array_equal(gp2.lft.system_matrix(), gp.lft.system_matrix())
    res = lpv_hinf(pd)
    K = controller_lft(res.controller, gp)
    from lpv_design.io import read_lft, write_lft
    kp = write_lft(tmp_path / "k.yaml", K, kind="controller", meta={"gamma": res.gamma})
    K2 = read_lft(kp).lft
    cl = closed_loop(gp2, K2)
    th = {"theta0": 0.6 + 0.2 * 0.3, "theta1": 4572.0 - 3048.0 * 0.7}
    f = cl.evaluate(th)
    # the same closed loop from the matrix-level augmented plant
    from lpv_design.synthesis.lpv_hinf import close_upper, theta_matrix
    Pa = augmented_plant(pd)
    Kd = res.controller
    # reorder ControllerData back to Ω ordering ([y | yθ] -> [u | uθ])
    rt, ny, nu = pd.rt, pd.n_y, pd.n_u
    ip = np.r_[np.arange(rt, rt + ny), np.arange(rt)]
    op = np.r_[np.arange(rt, rt + nu), np.arange(rt)]
    Om = np.block([[Kd.A, Kd.B[:, ip]], [Kd.C[op], Kd.D[np.ix_(op, ip)]]])
    Acl, Bcl, Ccl, Dcl = closed_loop_matrices(Pa, Om, Kd.A.shape[0])
    # close the augmented θ channels (per parameter [plant r_i, ctrl r_i]) at the same θ
    thn = np.array([0.3, -0.7])
    sizes2 = tuple(2 * r for r in pd.theta_sizes)
    A2, B2, C2, D2 = close_upper(Acl, Bcl, Ccl, Dcl, theta_matrix(sizes2, thn))
    w = 1.3
    G1 = f(1j * w)
    G2 = D2 + C2 @ np.linalg.solve(1j * w * np.eye(A2.shape[0]) - A2, B2)
    assert np.allclose(G1, G2, atol=1e-8 * (1 + np.abs(G2).max()))


def test_scale_uncertainty_channels_preserves_closed_system():
    from lpv_design.lft import Block, LFTSystem
    rng = np.random.default_rng(3)
    blocks = [Block.scheduling("m", 0.0, 1.0, size=1), Block.uncertainty("unc", "complex_scalar", 1)]
    n = 2
    lft = LFTSystem(rng.standard_normal((n, n)) - 2 * np.eye(n), rng.standard_normal((n, 4)),
                    rng.standard_normal((4, n)), 0.1 * rng.standard_normal((4, 4)), blocks,
                    ["d", "u"], ["e", "y"])
    from lpv_design.synthesis.plant import GeneralizedPlant
    gp = GeneralizedPlant(lft, ["d"], ["u"], ["e"], ["y"])
    gs = scale_uncertainty_channels(gp, {"unc": 3.0})
    vals = {"m": 0.4, "unc": 0.5}
    a, b = gp.lft.evaluate(vals), gs.lft.evaluate(vals)
    assert np.allclose(a(0.7j), b(0.7j))
    with pytest.raises(SynthesisError, match="scheduling block"):
        scale_uncertainty_channels(gp, {"m": 2.0})


# ----------------------------------------------------------------------------- weights file
def test_weights_file_default_loads():
    from lpv_design.synthesis.pitch_rate_plant import load_weights
    w = load_weights(F16_WEIGHTS)
    assert w.rate_weight == pytest.approx(1 / np.deg2rad(70.0))
    assert w.reference_model == ((16.0,), (1.0, 4.0, 16.0))


@pytest.mark.parametrize("edit,match", [
    (lambda d: d.pop("performance_weight"), "performance_weight: missing"),
    (lambda d: d.update(actuator={"num": [20.2, 1.0], "den": [1.0, 20.2]}), "actuator: transfer function must be strictly proper"),
    (lambda d: d.update(uncertainty_weight={"num": ["x"], "den": [1.0, 2.0]}), r"uncertainty_weight.num\[0\]"),
    (lambda d: d.update(performance_weight={"num": [1.0], "den": [1.0, -1.0]}), "performance_weight.den: weight must be stable"),
    (lambda d: d.update(noise_gain=-1), "noise_gain: expected a finite number > 0"),
    (lambda d: d.update(rate_limit="70"), "unknown field"),
    (lambda d: d.update(format="other"), "format: expected"),
    (lambda d: d.update(noise_weight={"num": [0.05, 0.01], "den": [1.0, 2.0]}),
     "noise_gain and noise_weight both given"),
    (lambda d: (d.pop("noise_gain"), d.update(noise_weight={"num": [0.01], "den": [1.0, 2.0]})),
     "noise_weight: must be biproper"),
    (lambda d: (d.pop("noise_gain"), d.update(noise_weight={"num": [1.0, 1.0], "den": [1.0, -2.0]})),
     "noise_weight.den: weight must be stable"),
])
def test_weights_file_malformed(tmp_path, edit, match):
    import yaml
    from lpv_design.synthesis.pitch_rate_plant import load_weights
    data = yaml.safe_load(F16_WEIGHTS.read_text())
    edit(data)
    p = tmp_path / "w.yaml"
    p.write_text(yaml.safe_dump(data))
    with pytest.raises(ModelFileError, match=match):
        load_weights(p)


def test_weights_file_not_yaml(tmp_path):
    from lpv_design.synthesis.pitch_rate_plant import load_weights
    p = tmp_path / "w.yaml"
    p.write_text("a: [1, 2\n")
    with pytest.raises(ModelFileError, match="not valid YAML"):
        load_weights(p)
    with pytest.raises(ModelFileError, match="cannot read"):
        load_weights(tmp_path / "missing.yaml")


def test_shaped_noise_weight_reaches_the_measured_pitch_rate(tmp_path):
    """noise_weight Wn(s) replaces the constant noise_gain: sensor_noise -> pitch_rate is Wn."""
    import yaml
    from lpv_design.problems import f16_pitch as fp
    from lpv_design.synthesis.pitch_rate_plant import design_plant, load_weights
    data = yaml.safe_load(F16_WEIGHTS.read_text())
    data.pop("noise_gain")
    data["noise_weight"] = {"num": [0.05, 0.005], "den": [1.0, 5.0]}      # 0.1 % DC, 5 % HF
    p = tmp_path / "w.yaml"
    p.write_text(yaml.safe_dump(data))
    w = load_weights(p)
    assert w.noise_gain == pytest.approx(0.05)
    gp = design_plant(fp.paper_lpv_model(), w)
    sys = gp.lft.evaluate({"mach": 0.6, "altitude": 15000 * fp.FT, "input_unc": 0.0})
    ins = [x.name for x in gp.lft.inputs]
    outs = [x.name for x in gp.lft.outputs]
    for wf in (0.0, 0.3, 5.0, 300.0):
        s = 1j * wf
        want = (0.05 * s + 0.005) / (s + 5.0)
        assert np.isclose(sys(s)[outs.index("pitch_rate"), ins.index("sensor_noise")], want)


# ----------------------------------------------------------------------------- F-16 plant
def test_f16_design_plant_matches_hand_interconnection():
    """Frozen design plant at M=0.6, h=15000 ft versus transfer functions assembled by hand."""
    from lpv_design.problems import f16_pitch as fp
    from lpv_design.synthesis.pitch_rate_plant import design_plant, load_weights
    w = load_weights(F16_WEIGHTS)
    gp = design_plant(fp.paper_lpv_model(), w)
    sys = gp.lft.evaluate({"mach": 0.6, "altitude": 15000 * fp.FT, "input_unc": 0.0})
    A, B, C, D = fp.short_period_matrices(fp.paper_coefficients(0.6, 15000.0))

    def tf(numden, s):
        return np.polyval(numden[0], s) / np.polyval(numden[1], s)

    ins = [x.name for x in gp.lft.inputs]
    outs = [x.name for x in gp.lft.outputs]
    for wf in (0.1, 1.0, 7.0):
        s = 1j * wf
        Gq = (C[0] @ np.linalg.solve(s * np.eye(2) - A, B))[0]
        act = tf(w.actuator, s)
        G = sys(s)
        T = lambda o, i: G[outs.index(o), ins.index(i)]
        assert np.isclose(T("pitch_rate", "elevator_cmd"), Gq * act)
        assert np.isclose(T("tracking_error", "elevator_cmd"), tf(w.performance_weight, s) * Gq * act)
        assert np.isclose(T("tracking_error", "pitch_rate_cmd_ref"),
                          -tf(w.performance_weight, s) * tf(w.reference_model, s) * w.command_gain)
        assert np.isclose(T("elevator_rate_weighted", "elevator_cmd"), w.rate_weight * s * act)
        assert np.isclose(T("pitch_rate_cmd", "pitch_rate_cmd_ref"), w.command_gain)
        assert np.isclose(T("pitch_rate", "sensor_noise"), w.noise_gain)
    # uncertainty channels: Δ output z = Wu * de, Δ input adds to the aircraft input
    from lpv_design.synthesis.plant import open_uncertainty
    op = open_uncertainty(gp.lft).evaluate({"mach": 0.6, "altitude": 15000 * fp.FT})
    oi = list(op.input_labels)
    oo = list(op.output_labels)
    s = 1j * 2.0
    Gq = (C[0] @ np.linalg.solve(s * np.eye(2) - A, B))[0]
    G = op(s)
    assert np.isclose(G[oo.index("input_unc_out0"), oi.index("elevator_cmd")],
                      tf(w.uncertainty_weight, s) * tf(w.actuator, s))
    assert np.isclose(G[oo.index("pitch_rate"), oi.index("input_unc_in0")], Gq)


@pytest.mark.slow
def test_f16_synthesis_verified():
    from lpv_design.problems.design_sources import sources_from_problem
    gp = sources_from_problem("f16-paper").plant()
    res = lpv_hinf(gp.plant_data())
    K = controller_lft(res.controller, gp)
    rep = verify_controller(gp, K, res.gamma)
    assert rep.passed, rep.as_dict()


# ----------------------------------------------------------------------------- CLI
def test_cli_synth_plant_file(tmp_path, capsys):
    import json
    from lpv_design.cli import main
    from lpv_design.io import read_lft
    pd = random_scheduled(3)
    gp = plant_from_matrices(pd)
    pfile = write_plant(tmp_path / "p.yaml", gp)
    out = tmp_path / "k.yaml"
    rc = main(["synth", "--plant", str(pfile), "--out", str(out), "--grid", "3", "--json"])
    captured = capsys.readouterr()
    assert rc == 0, captured.err
    res = json.loads(captured.out)          # stdout is exactly one JSON object
    assert set(res) >= {"gamma", "order", "blocks", "solve_time_s", "status", "verified"}
    assert res["verified"]["passed"] and res["verified"]["grid_points"] == 9
    assert "synth:" in captured.err          # progress on stderr
    k = read_lft(out)
    assert k.kind == "controller" and k.meta["gamma"] == pytest.approx(res["gamma"])
    assert [b.size for b in k.lft.blocks] == list(pd.theta_sizes)


def test_cli_synth_errors(tmp_path, capsys):
    from lpv_design.cli import main
    A = np.array([[1.0]])
    pd = PlantData(A, [[1.0, 0.0]], [[1.0], [1.0]], [[0.0, 1.0], [1.0, 0.0]], (), 1, 1, 1, 1)
    pfile = write_plant(tmp_path / "p.yaml", plant_from_matrices(pd))
    rc = main(["synth", "--plant", str(pfile), "--out", str(tmp_path / "k.yaml")])
    err = capsys.readouterr().err
    assert rc == 2 and "infeasible" in err and err.strip().count("\n") >= 0
    bad = tmp_path / "w.yaml"
    bad.write_text("format: lpv-design-weights/1\n")
    rc = main(["synth", "--problem", "f16-paper", "--weights", str(bad), "--out",
               str(tmp_path / "k.yaml")])
    assert rc == 2 and "reference_model: missing" in capsys.readouterr().err


def test_spec_fixed_point_matches_bisection():
    pd = random_scheduled(1)
    a = minimize_gamma(pd, method="bisection", normalization="spec", rtol=1e-4)
    b = minimize_gamma(pd, method="fixed-point", normalization="spec", rtol=1e-4)
    assert abs(b.gamma / a.gamma - 1) < 1e-3
    with pytest.raises(SynthesisError, match="fixed-point"):
        minimize_gamma(pd, method="fixed-point")


def _narrow_box_plant():
    from lpv_design.synthesis.pitch_rate_plant import design_plant, load_weights
    from lpv_design.problems.f16_pitch import paper_lpv_model
    from lpv_design.synthesis.dkd_io import apply_envelope

    model, _ = apply_envelope(paper_lpv_model(), box="mach=0.79:0.8,altitude=1524:1584")
    return design_plant(model, load_weights("params/f16_weights_dkd.yaml"))


def test_theta_channel_balancing_keeps_the_plant():
    """diag(f) commutes with Theta: the balanced plant is the same function of theta."""
    from lpv_design.synthesis.lpv_hinf import balance_theta_channels

    pd = _narrow_box_plant().plant_data()
    bal, f = balance_theta_channels(pd)
    for th in ([-1.0, -1.0], [0.3, -0.7], [1.0, 1.0]):
        for a, b in zip(pd.frozen(th), bal.frozen(th)):
            assert np.allclose(a, b, rtol=1e-10, atol=1e-12)
    assert np.ptp(np.log2(f)) >= 4                  # the channels really were unbalanced
    rt = pd.rt
    ratio = lambda p: (np.linalg.norm(p.C[:rt], axis=1)           # noqa: E731
                       / np.linalg.norm(p.B[:, :rt], axis=0))
    assert np.ptp(np.log10(ratio(bal))) < np.ptp(np.log10(ratio(pd)))


@pytest.mark.slow
def test_narrow_envelope_box_synthesises_and_verifies():
    """A 0.01 Mach x 60 m box: scheduling channels of 1e-2 in and 3e2 out made the controller
    LMI fail in Clarabel; with balanced channels it solves, and the controller is verified
    on the original, unbalanced plant."""
    gp = _narrow_box_plant()
    res = lpv_hinf(gp.plant_data())
    K = controller_lft(res.controller, gp)
    rep = verify_controller(gp, K, res.gamma, n_grid=3, simulate=False)
    assert rep.passed, rep.as_dict()
    assert rep.max_frozen_gain <= res.gamma * (1 + 1e-3)


def test_hinf_norm_refuses_a_pole_on_the_axis_to_working_precision():
    """Damping 1e-12: the Hamiltonian test sees imaginary-axis eigenvalues at every γ, so the
    norm is refused with the pole named (it used to double γ to inf and fail in LAPACK); with
    a real part of 1e-3 the peak is the analytic 1/(2 · 1e-3) = 500 (to 1e-6)."""
    B, C, D = np.array([[1.0], [0.0]]), np.array([[1.0, 0.0]]), np.zeros((1, 1))
    with pytest.raises(SynthesisError, match=r"pole -1e-12\+1j lies within"):
        hinf_norm(np.array([[-1e-12, 1.0], [-1.0, -1e-12]]), B, C, D)
    assert hinf_norm(np.array([[-1e-3, 1.0], [-1.0, -1e-3]]), B, C, D) == \
        pytest.approx(500.0, rel=1e-5)
