"""Verification routines (lpv_design.synthesis.verify): each check must be able to fail."""

import control
import numpy as np
import pytest

from lpv_design.lft import Block, LFTSystem
from lpv_design.synthesis.lpv_hinf import lpv_hinf
from lpv_design.synthesis.plant import controller_lft, plant_from_matrices
from lpv_design.synthesis.riccati import hinf_norm
from lpv_design.synthesis.verify import (analysis_lmi, frozen_grid_check, switching_simulation,
                                         verify_controller)

from test_synthesis import random_scheduled


def _stable(rng, n):
    A = rng.standard_normal((n, n))
    return A - (np.linalg.eigvals(A).real.max() + 0.5) * np.eye(n)


def test_analysis_lmi_without_blocks_is_the_hinf_norm():
    """With no scheduling blocks the bounded-real lemma is exact."""
    rng = np.random.default_rng(0)
    A = _stable(rng, 4)
    B, C, D = rng.standard_normal((4, 2)), rng.standard_normal((2, 4)), 0.2 * rng.standard_normal((2, 2))
    sys = LFTSystem(A, B, C, D, (), ["a", "b"], ["c", "d"])
    g = hinf_norm(A, B, C, D)
    out = analysis_lmi(sys, gamma_check=g * 1.001)
    assert out["certified"]
    assert g <= out["gamma"] <= g * 1.01
    assert not analysis_lmi(sys, gamma_check=g * 0.99)["certified"]


def test_analysis_lmi_scalar_lft_small_gain():
    """ẋ = -x + θ x + w, z = x: stable for all |θ| <= 1 only if the gain a > 1 margin exists.

    A(θ) = -a + b θ; gain w -> z at frozen θ is 1/(a - bθ). With constant
    scalings the analysis is exact for this scalar loop: γ = 1/(a - b).
    """
    a, b = 3.0, 1.0
    blk = Block.scheduling("p", 0.0, 1.0)
    # M: inputs [wθ, w], outputs [zθ, z]; zθ = b x, ẋ = -a x + wθ + w, z = x
    sys = LFTSystem([[-a]], [[1.0, 1.0]], [[b], [1.0]], np.zeros((2, 2)), (blk,), ["w"], ["z"])
    out = analysis_lmi(sys, gamma_check=1.0 / (a - b) * 1.001)
    assert out["certified"]
    assert out["gamma"] == pytest.approx(1.0 / (a - b), rel=1e-2)
    # a > b is needed: with b >= a the frozen loop at θ = 1 is unstable -> never certified
    bad = LFTSystem([[-a]], [[1.0, 1.0]], [[a + 0.5], [1.0]], np.zeros((2, 2)), (blk,), ["w"], ["z"])
    assert analysis_lmi(bad, gamma_check=10.0, max_expand=2)["gamma"] == float("inf")
    fg = frozen_grid_check(bad, n=5)
    assert not fg["all_stable"]


def test_frozen_grid_matches_direct_evaluation():
    pd = random_scheduled(0)
    gp = plant_from_matrices(pd)
    from lpv_design.synthesis.plant import closed_loop, open_uncertainty
    res = lpv_hinf(pd)
    cl = open_uncertainty(closed_loop(gp, controller_lft(res.controller, gp)))
    fg = frozen_grid_check(cl, n=3)
    # recompute one grid point (θ = (1, -1)) independently with python-control
    sys = cl.evaluate({"theta0": 1.0, "theta1": -1.0})
    ref = control.norm(sys, p="inf")
    assert fg["grid_points"] == 9
    assert fg["max_gain"] >= ref * (1 - 1e-6)


def test_verification_rejects_wrong_claims_and_bad_controllers():
    pd = random_scheduled(1)
    res = lpv_hinf(pd)
    gp = plant_from_matrices(pd)
    K = controller_lft(res.controller, gp)
    good = verify_controller(gp, K, res.gamma, n_grid=3, simulate=False)
    assert good.passed
    # claiming a γ below what the controller achieves must fail
    low = verify_controller(gp, K, 0.5 * good.max_frozen_gain, n_grid=3, simulate=False)
    assert not low.passed and not low.analysis_certified
    # a destabilising controller (sign flipped, gain 50) must fail the grid check
    bad = K.with_matrices(K.A, K.B, -50 * K.C, -50 * K.D)
    rep = verify_controller(gp, bad, res.gamma, n_grid=3, simulate=False)
    assert not rep.all_stable and not rep.passed


def test_switching_simulation_monotone_lyapunov():
    """For a common-Lyapunov stable LFT, V = x'Xx decreases on every segment; a loop that is
    unstable at a vertex grows."""
    blk = Block.scheduling("p", 0.0, 1.0)
    stable = LFTSystem([[-2.0, 1.0], [-1.0, -2.0]], [[0.5, 1.0], [0.0, 1.0]],
                       [[1.0, 0.0], [0.0, 1.0]], np.zeros((2, 2)), (blk,), ["w"], ["z"])
    X = analysis_lmi(stable, gamma_check=10.0)["X"]
    sim = switching_simulation(stable, X, t_end=2.0, dwell=0.01, seed=1)
    assert sim["v_monotone"] and sim["final_ratio"] < 0.1
    unstable = LFTSystem([[-0.1]], [[1.0, 1.0]], [[1.0], [1.0]], np.zeros((2, 2)), (blk,),
                         ["w"], ["z"])
    sim2 = switching_simulation(unstable, None, t_end=20.0, dwell=0.05, seed=1)
    assert sim2["max_growth"] > 1.0
