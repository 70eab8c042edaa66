"""The paper's F-16 LPV model equals its polynomials (independent direct evaluation)."""

import numpy as np
import pytest

from lpv_design.lft import Block
from lpv_design.modeling.polynomial import (evaluate_polynomial, naive_order,
                                            normalise_polynomial, polynomial_matrix_lft)
from lpv_design.problems.f16_pitch import (FT, max_eval_error, paper_coefficients,
                                           paper_lpv_model, short_period_matrices)


@pytest.fixture(scope="module")
def model():
    return paper_lpv_model()


def test_sanity_values_from_spec():
    c = paper_coefficients(0.6, 15000.0)
    assert c["Z_alpha"] == pytest.approx(-0.883, abs=1e-3)
    assert c["M_alpha"] == pytest.approx(-1.791, abs=1e-3)
    assert c["M_q"] == pytest.approx(-0.957, abs=1e-3)
    assert c["Z_de"] == pytest.approx(-0.132, abs=1e-3)
    assert c["M_de"] == pytest.approx(-11.95, abs=1e-2)


def test_short_period_poles_at_centre(model):
    poles = np.sort_complex(model.evaluate({"mach": 0.6, "altitude": 15000 * FT}).poles())
    np.testing.assert_allclose(poles, [-0.92 - 1.34j, -0.92 + 1.34j], atol=0.01)


def test_lft_equals_polynomials_inside_and_outside_envelope(model):
    # 2 x 32 x 32 = 2048 points: the design envelope and a grid twice as wide
    assert max_eval_error(model, n=32, margin=1.0) < 1e-10


def test_random_points_against_direct_evaluation(model):
    rng = np.random.default_rng(7)
    for m, h in zip(rng.uniform(0.2, 1.0, 200), rng.uniform(-5000, 40000, 200)):
        ss = model.evaluate({"mach": m, "altitude": h * FT})
        A, B, C, D = short_period_matrices(paper_coefficients(m, h))
        np.testing.assert_allclose(ss.A, A, atol=1e-10)
        np.testing.assert_allclose(ss.B, B, atol=1e-10)
        np.testing.assert_allclose(ss.C, C, atol=1e-12)


def test_order_and_sizes(model):
    sizes = {b.name: b.size for b in model.blocks}
    assert sizes == {"mach": 3, "altitude": 3}  # lower bound by rank arguments: 3 + 2
    assert model.nstates == 2


def test_normalise_polynomial_matches_substitution():
    rng = np.random.default_rng(1)
    phys = {(2, 1): rng.standard_normal((2, 2)), (0, 1): rng.standard_normal((2, 2)),
            (1, 0): rng.standard_normal((2, 2))}
    norm = normalise_polynomial(phys, (0.6, 15000.0), (0.2, 10000.0))
    for th in rng.uniform(-1, 1, (10, 2)):
        p = np.array([0.6 + 0.2 * th[0], 15000 + 10000 * th[1]])
        np.testing.assert_allclose(evaluate_polynomial(norm, th), evaluate_polynomial(phys, p),
                                   rtol=1e-10, atol=1e-10)


def test_polynomial_lft_beats_naive_realisation():
    rng = np.random.default_rng(4)
    blocks = [Block.scheduling("a", 0, 1), Block.scheduling("b", 0, 1)]
    coeffs = {(0, 0): rng.standard_normal((3, 3)), (1, 1): rng.standard_normal((3, 3)),
              (2, 0): np.outer(rng.standard_normal(3), rng.standard_normal(3)),
              (0, 1): rng.standard_normal((3, 3))}
    lft = polynomial_matrix_lft(coeffs, blocks)
    assert lft.order <= naive_order(coeffs)
    for th in rng.uniform(-1, 1, (20, 2)):
        np.testing.assert_allclose(lft.evaluate({"a": th[0], "b": th[1]}).D,
                                   evaluate_polynomial(coeffs, th), atol=1e-10)
