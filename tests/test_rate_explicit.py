"""The explicit rate-bounded K-step: the central solution against its finite-r formula and
the LMI it must solve, the LTI limit against Riccati, a scheduled design certified by the
independent rate-bounded analysis, bad input."""

import numpy as np
import pytest

from lpv_design.errors import SynthesisError
from lpv_design.synthesis.plant import plant_from_matrices
from lpv_design.synthesis.rate_basis import RateBounds, parse_rate_bounds
from lpv_design.synthesis.rate_bounded import rate_bounded_hinf
from lpv_design.synthesis.rate_design import lyapunov_coordinates, rate_bounded_design
from lpv_design.synthesis.rate_explicit import central_solution
from lpv_design.synthesis.riccati import riccati_gamma_opt
from test_rate_bounded import (closed_loop_norm, lti_plant, lti_plant_data,
                               one_parameter_plant)


def _solvable(seed, m=7, p=3, q=2):
    """Ψ, Γ, Λ with a known solution Θ0 (Ψ + He(Γ Θ0 Λ) = M0 < 0)."""
    rng = np.random.default_rng(seed)
    G, L = rng.standard_normal((m, p)), rng.standard_normal((q, m))
    T0 = 3.0 * rng.standard_normal((p, q))
    R = rng.standard_normal((m, m))
    M0 = -(R @ R.T + 0.1 * np.eye(m))
    H = G @ T0 @ L
    return M0 - H - H.T, G, L


@pytest.mark.parametrize("seed", range(5))
def test_central_solution_solves_the_lmi_and_is_the_large_r_limit(seed):
    Psi, G, L = _solvable(seed)
    Th = central_solution(Psi, G, L)
    H = G @ Th @ L
    assert np.linalg.eigvalsh(Psi + H + H.T).max() < 0
    # finite-r Iwasaki-Skelton central solution converges to it
    scale = np.abs(Psi).max() / np.abs(G).max() ** 2
    for r, tol in ((1e4 * scale, 1e-2), (1e7 * scale, 1e-5)):
        Phi = np.linalg.inv(r * G @ G.T - Psi)
        assert np.linalg.eigvalsh(Phi).min() > 0
        finite = -r * G.T @ Phi @ L.T @ np.linalg.inv(L @ Phi @ L.T)
        assert np.abs(finite - Th).max() <= tol * np.abs(Th).max()


def test_central_solution_refuses_a_failing_projection():
    Psi, G, L = _solvable(0)
    with pytest.raises(SynthesisError, match="projected LMI fails"):
        central_solution(Psi + 1e3 * np.eye(Psi.shape[0]), G, L)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_explicit_lti_limit_against_riccati(seed):
    mats = lti_plant(seed)
    pd = lti_plant_data(mats)
    res = rate_bounded_hinf(pd, RateBounds((), (), (), ()), grid=1, basis_degree=0,
                            delta=0.05, method="explicit")
    ref = riccati_gamma_opt(*mats)
    # the coupling margin X >= 1.05^2 Y^-1 costs a little; never below the optimum
    assert ref * (1 - 1e-4) <= res.gamma_opt <= 1.25 * ref
    assert closed_loop_norm(mats, res.controller_at(np.zeros(0))) <= res.gamma * (1 + 1e-6)
    assert res.method == "explicit" and res.controller_fit["lmi_max_eig"] < 0


@pytest.mark.parametrize("seed", [1, 3])
def test_explicit_scheduled_design_is_certified_by_the_analysis(seed):
    """Design on a 9-point grid, fit, realise, and certify the shipped closed loop."""
    pd = one_parameter_plant(seed)
    plant = plant_from_matrices(pd)
    rates = parse_rate_bounds({"p": 0.5}, plant.scheduling_blocks)
    design = rate_bounded_design(plant, rates, grid=9, basis_degree=2, method="explicit",
                                 fit_degree=12, t_end=6.0, n_random=1)
    syn = design.synthesis
    assert syn.controller_fit["lmi_max_eig"] < 0
    K = design.controller
    T = lyapunov_coordinates(syn)
    Ti = np.linalg.inv(T)
    for th in np.random.default_rng(seed).uniform(-1, 1, (6, 1)):
        a, b, c, d = syn.controller_at(th)
        direct = np.block([[Ti @ a @ T, Ti @ b], [c @ T, d]])
        shipped = K.close({"p": float(th[0])}, normalised=True).system_matrix()
        assert np.abs(shipped - direct).max() <= 1e-6 * np.abs(direct).max()
    cert = design.certificate
    assert np.isfinite(cert["gamma"])
    assert cert["gamma_dense_grid"] >= 0.95 * design.frozen_gamma_max
    assert cert["gamma"] <= 1.1 * syn.gamma
    assert cert["sim_gain_max"] <= cert["gamma"] * (1 + 1e-6)


def test_unknown_method_is_refused():
    pd = one_parameter_plant(0)
    plant = plant_from_matrices(pd)
    rates = parse_rate_bounds({"p": 0.5}, plant.scheduling_blocks)
    with pytest.raises(SynthesisError, match="'joint' or 'explicit'"):
        rate_bounded_hinf(pd, rates, grid=3, method="fast")
