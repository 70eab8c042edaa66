"""Rate-bounded synthesis and analysis: LTI limit vs Riccati, analytic scalar case, random
scheduled problems (synthesis, then the independent analysis), limits in ν, bad inputs."""

import math

import numpy as np
import pytest

from lpv_design.errors import InfeasibleError, SynthesisError
from lpv_design.lft import Block, LFTSystem
from lpv_design.synthesis.lmi import LMIProgram, bmat
from lpv_design.synthesis.lpv_hinf import PlantData
from lpv_design.synthesis.plant import plant_from_matrices
from lpv_design.synthesis.plant import closed_loop, open_uncertainty
from lpv_design.synthesis.rate_analysis import (REFINE_TOL, certify, fixed_lyapunov_gamma,
                                                frozen_matrices, held_out_points,
                                                rate_bounded_gain, simulate_gain)
from lpv_design.synthesis.rate_basis import (LyapunovBasis, parse_rate_bounds, rate_vertices,
                                             unit_grid)
from lpv_design.synthesis.rate_bounded import (frozen_gamma_max, gamma_both_varying,
                                               rate_bounded_hinf)
from lpv_design.synthesis.rate_design import certify_controller, rate_bounded_design
from lpv_design.synthesis.riccati import hinf_norm, riccati_gamma_opt


def lti_plant(seed, n=3):
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n)) - 0.5 * np.eye(n)
    B1, B2 = rng.standard_normal((n, 2)), rng.standard_normal((n, 1))
    C1, C2 = rng.standard_normal((2, n)), rng.standard_normal((1, n))
    D11 = 0.2 * rng.standard_normal((2, 2))
    D12, D21 = rng.standard_normal((2, 1)), rng.standard_normal((1, 2))
    return A, B1, B2, C1, C2, D11, D12, D21


def lti_plant_data(mats):
    """:class:`PlantData` of :func:`lti_plant`'s matrices (no scheduling block)."""
    A, B1, B2, C1, C2, D11, D12, D21 = mats
    return PlantData(A, np.hstack([B1, B2]), np.vstack([C1, C2]),
                     np.block([[D11, D12], [D21, np.zeros((1, 1))]]), (), 2, 1, 2, 1)


def one_parameter_plant(seed, n=2, scale=0.6):
    """A(θ) = A0 + θ b c as an LFT (θ repeated once); disturbance + noise in, output + control
    effort out (a regular problem with a genuine γ floor)."""
    rng = np.random.default_rng(seed)
    A0 = rng.standard_normal((n, n)) - 0.5 * np.eye(n)
    b, c = scale * rng.standard_normal((n, 1)), rng.standard_normal((1, n))
    B1 = np.hstack([rng.standard_normal((n, 1)), np.zeros((n, 1))])
    B2 = rng.standard_normal((n, 1))
    C1 = np.vstack([rng.standard_normal((1, n)), np.zeros((1, n))])
    C2 = rng.standard_normal((1, n))
    B = np.hstack([b, B1, B2])
    C = np.vstack([c, C1, C2])
    D = np.zeros((4, 4))
    D[2, 3] = 0.5          # D12: control effort weight
    D[3, 2] = 0.5          # D21: sensor noise
    return PlantData(A0, B, C, D, (1,), 2, 1, 2, 1, ("p",))


def rates_for(pd, nu):
    blocks = [Block.scheduling(nm, 0.0, 1.0, size=r) for nm, r in zip(pd.theta_names,
                                                                         pd.theta_sizes)]
    return parse_rate_bounds({nm: nu for nm in pd.theta_names}, blocks)


# ------------------------------------------------------------------ the LMI builder
def test_lmi_builder_lyapunov_matches_hinf_norm():
    """Bounded-real LMI through the builder = H∞ norm (python-control independent check)."""
    import control

    rng = np.random.default_rng(3)
    A = rng.standard_normal((4, 4)) - 3 * np.eye(4)
    B, C, D = rng.standard_normal((4, 2)), rng.standard_normal((2, 4)), 0.1 * np.eye(2)
    lp = LMIProgram()
    P = lp.variable((4, 4), symmetric=True)
    g = lp.variable((1, 1))
    Pe = lp.expr(P)
    PA = Pe.rmul(A)
    lp.psd(-bmat([[PA + PA.T, Pe.rmul(B), C.T], [Pe.rmul(B).T, lp.scalar_eye(g, 2, -1.0), D.T],
                  [C, D, lp.scalar_eye(g, 2, -1.0)]]), margin=1e-9)
    lp.psd(Pe, margin=1e-9)
    status, x = lp.solve([(g.index[0, 0], 1.0)], "test")
    assert status == "optimal"
    ref = control.norm(control.ss(A, B, C, D), p="inf")
    assert x[g.index[0, 0]] == pytest.approx(ref, rel=1e-5)
    assert lp.worst_violation(x) > -1e-7


# ------------------------------------------------------------------ synthesis limits
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_lti_limit_equals_riccati(seed):
    mats = lti_plant(seed)
    pd = lti_plant_data(mats)
    res = rate_bounded_hinf(pd, _no_rates(), grid=1, basis_degree=0, delta=0.05)
    ref = riccati_gamma_opt(*mats)
    assert res.gamma_opt == pytest.approx(ref, rel=1e-3)
    # the controller achieves the backed-off level (independent norm computation)
    assert closed_loop_norm(mats, res.controller_at(np.zeros(0))) <= res.gamma * (1 + 1e-6)


def closed_loop_norm(mats, controller):
    """H∞ norm of the LTI plant ``mats`` closed by ``(A_K, B_K, C_K, D_K)`` (inf if unstable)."""
    A, B1, B2, C1, C2, D11, D12, D21 = mats
    AK, BK, CK, DK = controller
    Acl = np.block([[A + B2 @ DK @ C2, B2 @ CK], [BK @ C2, AK]])
    if np.linalg.eigvals(Acl).real.max() >= 0:
        return np.inf
    Bcl = np.vstack([B1 + B2 @ DK @ D21, BK @ D21])
    Ccl = np.hstack([C1 + D12 @ DK @ C2, D12 @ CK])
    return hinf_norm(Acl, Bcl, Ccl, D11 + D12 @ DK @ D21)


def _no_rates():
    from lpv_design.synthesis.rate_basis import RateBounds
    return RateBounds((), (), (), ())


def test_monotone_in_rate_and_above_frozen_bound():
    pd = one_parameter_plant(0)
    thetas = unit_grid(1, 5)
    fmax, _ = frozen_gamma_max(pd, thetas)
    gammas = [rate_bounded_hinf(pd, rates_for(pd, nu), grid=5, basis_degree=2,
                                gamma_only=True).gamma_opt
              for nu in (1e-3, 0.1, 1.0, 10.0)]
    assert gammas[0] >= fmax * (1 - 1e-4)
    assert all(b >= a * (1 - 1e-4) for a, b in zip(gammas, gammas[1:])), gammas
    # both Lyapunov matrices varying is a lower bound on the theta-dot-free structure
    both = gamma_both_varying(pd, rates_for(pd, 1.0), grid=5, basis_degree=2)
    assert both <= gammas[2] * (1 + 1e-4)


@pytest.mark.parametrize("seed", [1, 3])
def test_random_scheduled_synthesis_then_independent_analysis(seed):
    """Design on a 5-point grid, fit the LFT, certify the shipped closed loop."""
    pd = one_parameter_plant(seed)
    plant = plant_from_matrices(pd)
    rates = parse_rate_bounds({"p": 0.5}, plant.scheduling_blocks)
    design = rate_bounded_design(plant, rates, grid=5, basis_degree=2, fit_degree=4,
                                 t_end=6.0, n_random=1)
    cert = design.certificate
    # the shipped LFT is the synthesised controller: closed at points no fit saw, it equals
    # the recovery formulas evaluated there directly
    K = design.controller
    for th in np.random.default_rng(seed).uniform(-1, 1, (6, 1)):
        a, b, c, d = design.synthesis.controller_at(th)
        direct = np.block([[a, b], [c, d]])
        shipped = K.close({"p": float(th[0])}, normalised=True).system_matrix()
        assert np.abs(shipped - direct).max() <= 1e-7 * np.abs(direct).max()
    assert design.fit["held_out_rel_error"] < 1e-7
    # the analysis (9-point grid, polynomial P, decay margin) stays close to the synthesis
    # certificate, and the between-points re-check can only raise the level
    assert cert["gamma_dense_grid"] <= 1.1 * design.synthesis.gamma
    assert cert["gamma_dense_grid"] >= 0.95 * design.frozen_gamma_max
    assert np.isfinite(cert["gamma"])
    assert cert["sim_gain_max"] <= cert["gamma"]
    # frozen gains of the shipped loop are below the certificate
    from lpv_design.synthesis.plant import closed_loop, open_uncertainty
    cl = open_uncertainty(closed_loop(plant, design.controller))
    for th in unit_grid(1, 9):
        assert hinf_norm(*frozen_matrices(cl, th)) <= cert["gamma"] * (1 + 1e-6)


def test_infeasible_plant_raises_clear_error():
    pd = one_parameter_plant(0)
    B = pd.B.copy()
    B[:, -1] = 0.0                     # no control input
    A = pd.A + 3 * np.eye(2)           # unstable
    bad = PlantData(A, B, pd.C, pd.D, pd.theta_sizes, 2, 1, 2, 1, ("p",))
    # Clarabel reports infeasibility or stalls on this plant: either way a SynthesisError
    # (InfeasibleError is one) that names the solve
    with pytest.raises(SynthesisError, match="rate-bounded gamma minimisation"):
        rate_bounded_hinf(bad, rates_for(bad, 1.0), grid=3, basis_degree=1)


# ------------------------------------------------------------------ analysis
def test_scalar_analysis_analytic():
    """ẋ = a(θ) x + w, z = x with a(θ) = -2 - θ: frozen gains 1/|a|, worst 1 at θ = 1.

    Slow variation: the rate-bounded γ tends to the worst frozen gain; arbitrarily fast
    (constant P) gives the same here (scalar, P = 1 works at every θ), and a triangle-wave
    simulation stays below it.
    """
    blk = Block.scheduling("p", 0.0, 1.0)
    # A(θ) = -2 - θ: LFT with B_θ = 1, C_θ = -1
    cl = LFTSystem(np.array([[-2.0]]), np.array([[1.0, 1.0]]), np.array([[-1.0], [1.0]]),
                   np.zeros((2, 2)), [blk], ["w"], ["z"])
    for theta in (-1.0, 0.0, 1.0):
        A, B, C, D = frozen_matrices(cl, [theta])
        assert A[0, 0] == pytest.approx(-2 - theta)
    rates = parse_rate_bounds({"p": 0.1}, [blk])
    g, cert = rate_bounded_gain(cl, rates, unit_grid(1, 5), 2, decay_margin=0.0)
    assert g == pytest.approx(1.0, rel=1e-4)
    g_margin, _ = rate_bounded_gain(cl, rates, unit_grid(1, 5), 2)
    assert 1.0 < g_margin < 1.03          # the 2 % decay margin costs about 1/(1 - 0.02)
    assert fixed_lyapunov_gamma(cl, rates, cert, [0.3]) <= 1.0 + 1e-4
    t = np.arange(0, 40, 0.01)
    path = np.ones((len(t), 1))
    w = np.ones((len(t), 1))
    assert simulate_gain(cl, path, w, t) <= 1.0


def test_slow_rate_certificate_tighter_than_arbitrarily_fast():
    """Rotation speeds that vary with θ: the slow-rate γ is no lower than the worst frozen
    gain, the constant-P (arbitrarily fast) γ no lower than the slow-rate one."""
    k = 0.9
    A0 = np.array([[-0.1, 1.0], [-1.0, -0.1]])      # A(θ) = [[-0.1, 1+θk], [-1+θk, -0.1]]
    B = np.hstack([np.array([[k, 0.0], [0.0, k]]), np.array([[1.0], [0.0]])])
    C = np.vstack([np.array([[0.0, 1.0], [1.0, 0.0]]), np.array([[1.0, 0.0]])])
    blk = Block.scheduling("p", 0.0, 1.0, size=2)
    cl = LFTSystem(A0, B, C, np.zeros((3, 3)), [blk], ["w"], ["z"])
    frozen = max(hinf_norm(*frozen_matrices(cl, [th])) for th in np.linspace(-1, 1, 41))
    g_slow, _ = rate_bounded_gain(cl, parse_rate_bounds({"p": 0.01}, [blk]), unit_grid(1, 9),
                                  2, decay_margin=0.0)
    assert g_slow >= frozen * (1 - 1e-3)
    try:
        g_fast, _ = rate_bounded_gain(cl, parse_rate_bounds({"p": "inf"}, [blk]),
                                      unit_grid(1, 9), 2, decay_margin=0.0)
    except InfeasibleError:
        g_fast = np.inf
    assert g_fast >= g_slow * (1 - 1e-4)


# ------------------------------------------------------------------ inputs
@pytest.mark.parametrize("spec, match", [
    ("mach=0,altitude=250", "must be > 0"),
    ("mach=-0.1,altitude=250", "must be > 0"),
    ("mach=nan,altitude=250", "must be > 0"),
    ("mach=abc,altitude=250", "is not a number"),
    ("speed=3,mach=0.1,altitude=250", "name no scheduling parameter"),
    ("mach=0.1", "no bound for scheduling parameter"),
    ("mach0.1", "NAME=VALUE"),
    ("mach=0.1,mach=0.2,altitude=1", "given twice"),
])
def test_bad_rate_bounds(spec, match):
    blocks = [Block.scheduling("mach", 0.6, 0.2), Block.scheduling("altitude", 4572, 3048,
                                                                    units="m")]
    with pytest.raises(SynthesisError, match=match):
        parse_rate_bounds(spec, blocks)


def test_rate_bounds_normalised_and_inf():
    blocks = [Block.scheduling("mach", 0.6, 0.2), Block.scheduling("altitude", 4572, 3048,
                                                                    units="m")]
    rb = parse_rate_bounds("mach=0.1,altitude=inf", blocks)
    assert rb.normalised[0] == pytest.approx(0.5)
    assert math.isinf(rb.normalised[1]) and rb.bounded == (True, False)
    # an arbitrarily fast parameter is absent from the Lyapunov basis
    basis = LyapunovBasis(2, 2, active=rb.bounded)
    assert all(e[1] == 0 for e in basis.exponents) and len(basis) == 3
    assert rate_vertices(rb).tolist() == [[-0.5, 0.0], [0.5, 0.0]]


def test_basis_gradients_match_finite_differences():
    basis = LyapunovBasis(2, 3)
    th = np.array([0.3, -0.7])
    g = basis.gradients(th)
    for i in range(2):
        e = np.zeros(2)
        e[i] = 1e-6
        fd = (basis.values(th + e) - basis.values(th - e)) / 2e-6
        assert np.allclose(g[i], fd, atol=1e-6)


def test_huge_sdp_refused_with_its_size():
    pd = one_parameter_plant(0)
    with pytest.raises(SynthesisError, match="too large: .* matrix entries"):
        rate_bounded_hinf(pd, rates_for(pd, 1.0), grid=5, basis_degree=2, max_entries=100)


def test_bad_grid_and_delta():
    pd = one_parameter_plant(0)
    with pytest.raises(SynthesisError, match="design grid"):
        rate_bounded_hinf(pd, rates_for(pd, 1.0), grid=0)
    with pytest.raises(SynthesisError, match="delta"):
        rate_bounded_hinf(pd, rates_for(pd, 1.0), grid=3, delta=0.0)


def test_certify_reports_all_checks():
    pd = one_parameter_plant(2)
    plant = plant_from_matrices(pd)
    rates = parse_rate_bounds({"p": 0.5}, plant.scheduling_blocks)
    design = rate_bounded_design(plant, rates, grid=3, basis_degree=1, verify=False,
                                 frozen_bound=False)
    cert = certify_controller(plant, design.controller, rates, design_grid=3, basis_degree=1,
                              t_end=4.0, n_random=1)
    # held out: the 4 other nodes and the 8 cell centres of the 9-point grid
    assert cert["dense_grid_points"] == 5 and cert["between_points"] == 12
    assert cert["gamma"] == max(cert["gamma_dense_vertices"], cert["gamma_between"])
    assert len(cert["rounds"]) == 1


def test_held_out_points_are_the_finer_grid_without_the_sdp_points():
    pts = unit_grid(2, 3)
    held = held_out_points(pts, 3)
    assert len(held) == 5 * 5 - 9 + 4 * 4
    assert not {tuple(p) for p in np.round(held, 9)} & {tuple(p) for p in np.round(pts, 9)}
    assert np.all(np.abs(held) <= 1.0)


def test_refinement_moves_the_failing_held_out_points_into_the_sdp():
    """On a coarse grid a degree-2 P(θ) fails between its points (held-out γ 2.5 x the
    grid's); one refinement round fits it there. The certified γ stays above the frozen
    H∞ norm (python-control independent of the SDP) at every point it checked."""
    import control

    pd = one_parameter_plant(4)
    plant = plant_from_matrices(pd)
    rates = parse_rate_bounds({"p": 0.5}, plant.scheduling_blocks)
    design = rate_bounded_design(plant, rates, grid=3, basis_degree=1, verify=False,
                                 frozen_bound=False)
    cl = open_uncertainty(closed_loop(plant, design.controller))
    plain = certify(cl, rates, design_grid=2, basis_degree=2, t_end=2.0, n_random=0)
    refined = certify(cl, rates, design_grid=2, basis_degree=2, t_end=2.0, n_random=0,
                      refine=3)
    first, last = refined["rounds"][0], refined["rounds"][-1]
    assert first["gamma_held_out"] > 2.0 * first["gamma_points"]      # P fails between
    assert plain["gamma"] == max(first["gamma_points"], first["gamma_held_out"])
    assert last["points"] > first["points"]
    assert last["gamma_held_out"] <= (1.0 + REFINE_TOL) * last["gamma_points"]
    assert refined["gamma"] < 0.5 * plain["gamma"]
    frozen = max(control.norm(control.ss(*frozen_matrices(cl, [th])), p="inf")
                 for th in np.linspace(-1.0, 1.0, 9))
    assert refined["gamma"] >= frozen * (1 - 1e-6)


# ------------------------------------------------------------------ CLI
def _small_plant_file(tmp_path):
    from lpv_design.synthesis.plant import write_plant

    plant = plant_from_matrices(one_parameter_plant(2))
    path = tmp_path / "plant.yaml"
    write_plant(path, plant, name="one_parameter")
    return path


@pytest.mark.parametrize("method", ["explicit", "joint"])
def test_cli_synth_rate_bounds(tmp_path, capsys, method):
    import json

    from lpv_design.cli import main
    from lpv_design.io import read_lft

    plant = _small_plant_file(tmp_path)
    out = tmp_path / "k.yaml"
    rc = main(["synth", "--plant", str(plant), "--rate-bounds", "p=0.5", "--design-grid", "3",
               "--basis-degree", "1", "--rate-synthesis", method, "--out", str(out), "--json"])
    assert rc in (0, None)
    res = json.loads(capsys.readouterr().out)
    from lpv_design.commands.result_schema import check_result

    assert check_result("synth", res) == []        # the documented keys (delta was missing)
    assert set(res["certified"]) >= {"gamma", "grid_points", "dense_grid_points", "sim_gain_max"}
    assert res["status"] == "certified" and res["rate_synthesis"] == method
    assert res["frozen_gamma_max"] <= res["gamma_opt"] * (1 + 1e-4)
    assert res["certified"]["sim_gain_max"] <= res["certified"]["gamma"]
    meta = read_lft(out).meta
    assert meta["rate_bounds"]["p"]["per_s"] == 0.5 and meta["design_grid"] == 3
    assert meta["rate_synthesis"] == method
    assert meta["certified"]["gamma"] == pytest.approx(res["certified"]["gamma"])


@pytest.mark.parametrize("bounds, match", [("p=-1", "must be > 0"), ("q=1", "name no scheduling"),
                                           ("p=nan", "must be > 0")])
def test_cli_synth_bad_rate_bounds(tmp_path, capsys, bounds, match):
    from lpv_design.cli import main

    plant = _small_plant_file(tmp_path)
    rc = main(["synth", "--plant", str(plant), "--rate-bounds", bounds, "--out",
               str(tmp_path / "k.yaml")])
    assert rc == 2
    assert match in capsys.readouterr().err


@pytest.mark.slow
def test_dkd_rate_bounded_full_envelope_mu_below_one(tmp_path, capsys):
    """Full F-16 envelope, one controller, rate-bounded K-steps: mu < 1 (the arbitrarily fast
    design stalls above 1 on this envelope, docs/dkd.md)."""
    import json

    from lpv_design.cli import main

    rc = main(["dkd", "--problem", "f16-paper", "--weights", "params/f16_weights_dkd.yaml",
               "--rate-bounds", "mach=0.1,altitude=250", "--design-grid", "3",
               "--basis-degree", "1", "--fit-degree", "4", "--iterations", "2", "--no-certify",
               "--out", str(tmp_path / "k.yaml"), "--json"])
    assert rc in (0, None)
    res = json.loads(capsys.readouterr().out)
    assert min(res["mu_history"]) < 1.0
    assert res["rate_bounds"]["mach"]["per_s"] == 0.1


@pytest.mark.slow
def test_cli_analyze_certifies_with_the_meta_rate_bounds(tmp_path, capsys):
    """`analyze` of a rate-bounded F-16 controller: the certificate uses the file's own rate
    bounds when none are given, and the simulated gain stays below it."""
    import json

    from lpv_design.cli import main
    from lpv_design.io import read_lft

    k = tmp_path / "k.yaml"
    assert main(["synth", "--problem", "f16-paper", "--rate-bounds", "mach=0.1,altitude=250",
                 "--no-verify", "--out", str(k)]) in (0, None)
    capsys.readouterr()
    assert main(["analyze", "--controller", str(k), "--problem", "f16-paper",
                 "--certify-refine", "2", "--json"]) in (0, None)
    res = json.loads(capsys.readouterr().out)
    cert = res["certified_rate_bounded"]
    meta = read_lft(k).meta
    assert cert["rate_bounds"] == meta["rate_bounds"]
    assert cert["rounds"][0]["points"] == 81 and len(cert["rounds"]) <= 3
    assert cert["dense_grid_points"] + cert["between_points"] == 81 + 464
    assert cert["sim_gain_max"] <= cert["gamma"] <= 1.05 * meta["gamma"], cert
