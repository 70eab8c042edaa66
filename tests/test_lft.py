"""LFT algebra: analytic cases and hypothesis property tests."""

import control
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from lpv_design.errors import WellPosednessError
from lpv_design.lft import (Block, LFTSystem, append, connect, feedback, fl, from_matrix,
                            from_statespace, fu, lower_lft, parallel, scalar_block_system,
                            series, star, star_matrix)
from lpv_design.reduce import nd_kalman_reduce

MACH = Block.scheduling("mach", 0.6, 0.2)
ALT = Block.scheduling("altitude", 4572.0, 3048.0, "m")


def random_lft(rng, nstates, nin, nout, blocks, scale=0.3):
    nbi = sum(b.n_in for b in blocks)
    nbo = sum(b.n_out for b in blocks)
    A = rng.standard_normal((nstates, nstates)) - 3 * np.eye(nstates)
    B = rng.standard_normal((nstates, nbi + nin))
    C = rng.standard_normal((nbo + nout, nstates))
    D = rng.standard_normal((nbo + nout, nbi + nin))
    D[:nbo, :nbi] *= scale  # keep well posed over the envelope
    return LFTSystem(A, B, C, D, blocks, [f"u{k}" for k in range(nin)],
                     [f"y{k}" for k in range(nout)])


def test_fu_fl_analytic_scalar():
    M = np.array([[0.5, 2.0], [3.0, 4.0]])
    # Fu = M22 + M21 N M12 / (1 - M11 N)
    assert fu(M, np.array([[0.4]]))[0, 0] == pytest.approx(4 + 3 * 0.4 * 2 / (1 - 0.5 * 0.4))
    assert fl(M, np.array([[0.1]]))[0, 0] == pytest.approx(0.5 + 2 * 0.1 * 3 / (1 - 0.4))


def test_fu_singular_raises():
    with pytest.raises(WellPosednessError, match="singular"):
        fu(np.array([[1.0, 1.0], [1.0, 1.0]]), np.array([[1.0]]))


def test_scalar_block_evaluates_to_theta_identity():
    sys = scalar_block_system(MACH.with_size(3))
    np.testing.assert_allclose(sys.evaluate({"mach": 0.7}).D, 0.5 * np.eye(3))


def test_evaluate_matches_direct_formula():
    rng = np.random.default_rng(3)
    lft = random_lft(rng, 3, 2, 2, [MACH.with_size(2)])
    theta = 0.35
    ss = lft.evaluate({"mach": MACH.physical(theta)})
    # direct: close w = theta z on the first two channels
    A, B, C, D = lft.A, lft.B, lft.C, lft.D
    Th = theta * np.eye(2)
    W = np.linalg.inv(np.eye(2) - D[:2, :2] @ Th)
    Aref = A + B[:, :2] @ Th @ W @ C[:2]
    Dref = D[2:, 2:] + D[2:, :2] @ Th @ W @ D[:2, 2:]
    np.testing.assert_allclose(ss.A, Aref, atol=1e-12)
    np.testing.assert_allclose(ss.D, Dref, atol=1e-12)


def test_missing_scheduling_value_is_an_error():
    lft = scalar_block_system(MACH)
    with pytest.raises(KeyError, match="mach"):
        lft.evaluate({})
    with pytest.raises(KeyError, match="unknown block"):
        lft.evaluate({"mach": 0.6, "speed": 1.0})


def test_well_posedness_check_names_point():
    D = np.array([[2.0, 1.0], [1.0, 0.0]])  # 1 - 2 theta = 0 at theta = 0.5
    lft = LFTSystem(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((2, 0)), D,
                    [Block.scheduling("p", 0.0, 1.0)])
    with pytest.raises(WellPosednessError, match="p"):
        lft.check_well_posed(points=5)


def test_connect_builds_feedback_like_control():
    g = from_statespace((np.array([[-1.0, 2.0], [0.0, -3.0]]), np.array([[0.0], [1.0]]),
                         np.array([[1.0, 0.0]]), np.zeros((1, 1))), inputs=["u"], outputs=["y"])
    k = from_matrix([[2.0]], inputs=["e"], outputs=["u_k"])
    err = from_matrix([[1.0, -1.0]], inputs=["r", "y_fb"], outputs=["e_out"])
    cl = connect([g, k, err], {"u": "u_k", "e": "e_out", "y_fb": "y"}, ["r"], ["y"])
    ref = control.feedback(2.0 * g.evaluate({}), 1)
    np.testing.assert_allclose(np.sort_complex(cl.evaluate({}).poles()),
                               np.sort_complex(ref.poles()), atol=1e-10)


def test_merge_blocks_by_name_adds_repetitions():
    rng = np.random.default_rng(0)
    a = random_lft(rng, 1, 1, 1, [MACH.with_size(2)])
    b = random_lft(rng, 1, 1, 1, [ALT, MACH])
    s = series(a, b)
    assert [(blk.name, blk.size) for blk in s.blocks] == [("mach", 3), ("altitude", 1)]


# ------------------------------------------------------------------ properties
seeds = st.integers(min_value=0, max_value=10_000)
thetas = st.floats(min_value=-1.0, max_value=1.0)


def _pair(seed):
    rng = np.random.default_rng(seed)
    a = random_lft(rng, int(rng.integers(0, 3)), 2, 2, [MACH.with_size(int(rng.integers(1, 3)))])
    b = random_lft(rng, int(rng.integers(0, 3)), 2, 2,
                   [ALT, MACH.with_size(int(rng.integers(1, 3)))])
    return a, b


def _values(tm, th):
    return {"mach": MACH.physical(tm), "altitude": ALT.physical(th)}


def _at(lft, values, w=0.7):
    vals = {k: v for k, v in values.items() if k in {b.name for b in lft.blocks}}
    ss = lft.evaluate(vals)
    return ss(1j * w) if ss.nstates else ss.D


@settings(max_examples=40, deadline=None)
@given(seeds, thetas, thetas)
def test_evaluation_commutes_with_series_parallel_append(seed, tm, th):
    a, b = _pair(seed)
    v = _values(tm, th)
    ga, gb = _at(a, v), _at(b, v)
    np.testing.assert_allclose(_at(series(a, b), v), gb @ ga, atol=1e-8, rtol=1e-8)
    np.testing.assert_allclose(_at(parallel(a, b), v), ga + gb, atol=1e-8, rtol=1e-8)
    app = _at(append(a, b), v)
    np.testing.assert_allclose(app[:2, :2], ga, atol=1e-8)
    np.testing.assert_allclose(app[2:, 2:], gb, atol=1e-8)
    np.testing.assert_allclose(app[:2, 2:], 0, atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(seeds, thetas, thetas)
def test_evaluation_commutes_with_feedback(seed, tm, th):
    a, b = _pair(seed)
    b = LFTSystem(b.A, b.B, b.C, 0.1 * b.D, b.blocks, b.inputs, b.outputs)
    v = _values(tm, th)
    try:
        cl = _at(feedback(a, b), v)
    except Exception as exc:  # an ill-posed loop must say so, not return garbage
        assert "well posed" in str(exc) or "singular" in str(exc)
        return
    ga, gb = _at(a, v), _at(b, v)
    ref = np.linalg.solve(np.eye(2) + ga @ gb, ga)
    np.testing.assert_allclose(cl, ref, atol=1e-7, rtol=1e-7)


@settings(max_examples=40, deadline=None)
@given(seeds)
def test_star_product_is_associative(seed):
    rng = np.random.default_rng(seed)
    P, Q, R = (rng.standard_normal((4, 4)) * 0.5 for _ in range(3))
    left = star_matrix(star_matrix(P, Q, 2, 2), R, 2, 2)
    right = star_matrix(P, star_matrix(Q, R, 2, 2), 2, 2)
    np.testing.assert_allclose(left, right, atol=1e-9)


@settings(max_examples=30, deadline=None)
@given(seeds, thetas, thetas)
def test_star_of_systems_commutes_with_evaluation(seed, tm, th):
    a, b = _pair(seed)
    v = _values(tm, th)
    cl = _at(star(a, b, 1, 1), v)
    ref = star_matrix(_at(a, v), _at(b, v), 1, 1)
    np.testing.assert_allclose(cl, ref, atol=1e-7, rtol=1e-7)


@settings(max_examples=30, deadline=None)
@given(seeds, thetas, thetas)
def test_lower_lft_equals_fl_of_frequency_responses(seed, tm, th):
    a, b = _pair(seed)
    k = b.select(outputs=[0], inputs=[0])
    v = _values(tm, th)
    np.testing.assert_allclose(_at(lower_lft(a, k), v), fl(_at(a, v), _at(k, v)),
                               atol=1e-7, rtol=1e-7)


@settings(max_examples=40, deadline=None)
@given(seeds, thetas, thetas)
def test_reduction_preserves_evaluation(seed, tm, th):
    a, b = _pair(seed)
    big = parallel(series(a, b), series(a, b))  # redundant: reducible
    red, report = nd_kalman_reduce(big)
    assert red.order <= big.order and red.nstates <= big.nstates
    v = _values(tm, th)
    np.testing.assert_allclose(_at(red, v), _at(big, v), atol=1e-7, rtol=1e-7)
    assert report.before["mach"] == big.block("mach").size


def test_reduction_removes_duplicated_realisation():
    rng = np.random.default_rng(11)
    a = random_lft(rng, 2, 1, 1, [MACH])
    twice = parallel(a, a)  # 2a: realisable with the order of a
    red, report = nd_kalman_reduce(twice)
    assert report.before == {"states": 4, "mach": 2}
    assert report.after == {"states": 2, "mach": 1}


def test_series_with_large_gains_is_well_posed_and_exact():
    """A series connection has no algebraic loop: large static gains on both sides must not
    be refused as ill posed (I - D E is unit triangular), and the result is the product."""
    g = 1e7
    a = from_matrix([[g, 1.0], [0.0, g]], inputs=["u1", "u2"], outputs=["y1", "y2"])
    b = from_matrix([[1.0, -g], [g, 2.0]], inputs=["y1", "y2"], outputs=["z1", "z2"])
    ab = series(a, b)
    assert np.allclose(ab.D, b.D @ a.D, rtol=1e-12)
    # a truly singular loop is still refused: u = r + y, y = u (I - D E = 0)
    with pytest.raises(WellPosednessError, match="not well posed"):
        feedback(from_matrix([[1.0]], inputs=["u"], outputs=["y"]), sign=1.0)
