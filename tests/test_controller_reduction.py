"""Balanced truncation / residualisation of scheduled controllers (controller_reduction.py)."""

import numpy as np
import pytest

from lpv_design.errors import LPVError, SynthesisError
from lpv_design.lft import Block, LFTSystem
from lpv_design.synthesis.controller_reduction import (balanced_reduce, hankel_singular_values,
                                                       modal_residualize, reduce_controller,
                                                       stable_antistable_split)
from lpv_design.synthesis.mu import frequency_response


def _random_stable(rng, n, m, p, n_unstable=0):
    A = rng.standard_normal((n, n))
    A = A - (np.abs(np.linalg.eigvals(A)).max() + 0.5) * np.eye(n)
    if n_unstable:
        # put n_unstable real antistable modes in via a similarity
        ev = np.r_[rng.uniform(0.2, 2.0, n_unstable), -rng.uniform(0.3, 20.0, n - n_unstable)]
        V = rng.standard_normal((n, n))
        A = V @ np.diag(ev) @ np.linalg.inv(V)
    B = rng.standard_normal((n, m))
    C = rng.standard_normal((p, n))
    D = rng.standard_normal((p, m))
    return A, B, C, D


def _hinf_grid(A, B, C, D, w):
    F = frequency_response((A, B, C, D), w)
    return np.linalg.norm(F, 2, axis=(1, 2))


W = np.logspace(-3, 3, 400)


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("method", ["truncate", "residualize"])
def test_error_within_hankel_bound_and_above_first_discarded(seed, method):
    rng = np.random.default_rng(seed)
    n, r = 9, 4
    A, B, C, D = _random_stable(rng, n, 3, 2)
    Ar, Br, Cr, Dr, hsv = balanced_reduce(A, B, C, D, r, method)
    err = _hinf_grid(np.block([[A, np.zeros((n, r))], [np.zeros((r, n)), Ar]]),
                     np.vstack([B, Br]), np.hstack([C, -Cr]), D - Dr, W).max()
    bound = 2 * hsv[r:].sum()
    assert err <= bound * (1 + 1e-6)
    # ||G - Gr||inf >= sigma_{r+1} for any order-r approximation; the grid max may miss the
    # peak slightly, so allow 2 %
    assert err >= 0.98 * hsv[r]
    assert np.linalg.eigvals(Ar).real.max() < 0


def test_hsv_match_python_control():
    import control

    rng = np.random.default_rng(11)
    A, B, C, D = _random_stable(rng, 8, 2, 3)
    ours = hankel_singular_values(A, B, C)
    ref = np.sort(control.hsvd(control.ss(A, B, C, D)))[::-1]
    assert np.allclose(ours, ref, rtol=1e-6, atol=1e-12)


@pytest.mark.parametrize("method,ctl", [("truncate", "truncate"), ("residualize", "matchdc")])
def test_matches_python_control_balred(method, ctl):
    import control

    rng = np.random.default_rng(3)
    A, B, C, D = _random_stable(rng, 7, 2, 2)
    Ar, Br, Cr, Dr, _ = balanced_reduce(A, B, C, D, 3, method)
    ref = control.balred(control.ss(A, B, C, D), 3, method=ctl)
    F1 = frequency_response((Ar, Br, Cr, Dr), W)
    F2 = frequency_response(ref, W)
    assert np.abs(F1 - F2).max() <= 1e-6 * max(1.0, np.abs(F2).max())


def test_residualization_keeps_dc_gain():
    rng = np.random.default_rng(5)
    A, B, C, D = _random_stable(rng, 8, 2, 2)
    Ar, Br, Cr, Dr, _ = balanced_reduce(A, B, C, D, 2, "residualize")
    g0 = D - C @ np.linalg.solve(A, B)
    g0r = Dr - Cr @ np.linalg.solve(Ar, Br)
    assert np.allclose(g0, g0r, rtol=1e-8, atol=1e-10)


def test_split_sums_to_original():
    rng = np.random.default_rng(2)
    A, B, C, D = _random_stable(rng, 7, 2, 3, n_unstable=2)
    (As, Bs, Cs), (Au, Bu, Cu) = stable_antistable_split(A, B, C)
    assert As.shape == (5, 5) and Au.shape == (2, 2)
    assert np.linalg.eigvals(As).real.max() < 0 and np.linalg.eigvals(Au).real.min() > 0
    w = np.logspace(-2, 2, 50)
    F = frequency_response((A, B, C, D), w)
    Fs = frequency_response((As, Bs, Cs, D), w)
    Fu = frequency_response((Au, Bu, Cu, np.zeros_like(D)), w)
    assert np.abs(F - Fs - Fu).max() <= 1e-8 * np.abs(F).max()


def _scheduled_controller(rng, n=8, n_unstable=0):
    blocks = (Block.scheduling("mach", 0.6, 0.2, size=2), Block.scheduling("alt", 4572.0, 3048.0, "m"))
    rt = 3
    A, B, C, D = _random_stable(rng, n, rt + 2, rt + 1, n_unstable)
    D[:rt, :rt] *= 0.1   # keep I - D_blk Theta well posed
    return LFTSystem(A, B, C, D, blocks, ["r", "q"], ["u"])


@pytest.mark.parametrize("n_unstable", [0, 2])
def test_scheduled_controller_reduction_keeps_structure_and_bound(n_unstable):
    rng = np.random.default_rng(20 + n_unstable)
    K = _scheduled_controller(rng, 9, n_unstable)
    rep = reduce_controller(K, 5, "truncate")
    Kr = rep.controller
    assert rep.n_unstable == n_unstable
    assert [b for b in Kr.blocks] == [b for b in K.blocks]
    assert Kr.inputs == K.inputs and Kr.outputs == K.outputs and Kr.nstates == 5
    # LTI parts (scheduling channels included) within the Hankel bound on the jw axis
    F = frequency_response((K.A, K.B, K.C, K.D), W)
    Fr = frequency_response((Kr.A, Kr.B, Kr.C, Kr.D), W)
    err = np.linalg.norm(F - Fr, 2, axis=(1, 2)).max()
    assert err <= rep.error_bound * (1 + 1e-6)
    # the unstable modes are kept exactly
    if n_unstable:
        ev = np.sort(np.linalg.eigvals(K.A).real)[-n_unstable:]
        evr = np.sort(np.linalg.eigvals(Kr.A).real)[-n_unstable:]
        assert np.allclose(ev, evr, rtol=1e-8)
    # the reduced LFT is still closed by theta: frozen evaluation works and converges to full
    full = reduce_controller(K, 9)
    th = {"mach": 0.7, "alt": 3000.0}
    a = K.evaluate(th)
    b = full.controller.evaluate(th)
    Fa = frequency_response(a, W[::20])
    Fb = frequency_response(b, W[::20])
    assert np.abs(Fa - Fb).max() <= 1e-7 * np.abs(Fa).max()


def test_bad_arguments():
    rng = np.random.default_rng(1)
    K = _scheduled_controller(rng, 6, 2)
    with pytest.raises(SynthesisError, match="below the 2 unstable"):
        reduce_controller(K, 1)
    with pytest.raises(LPVError, match="exceeds"):
        reduce_controller(K, 7)
    with pytest.raises(LPVError, match="method"):
        reduce_controller(K, 3, method="balanced")
    with pytest.raises(SynthesisError, match="stable"):
        hankel_singular_values(K.A, K.B, K.C)


def _two_time_scale(rng, slow, fast, m=2, p=2):
    """Stable system with given slow and fast eigenvalues (real, or pairs as complex)."""
    blocks = []
    for lam in list(slow) + list(fast):
        if np.iscomplex(lam):
            blocks.append(np.array([[lam.real, lam.imag], [-lam.imag, lam.real]]))
        else:
            blocks.append(np.array([[float(np.real(lam))]]))
    import scipy.linalg as sla
    Ad = sla.block_diag(*blocks)
    n = Ad.shape[0]
    V = np.eye(n) + 0.3 * rng.standard_normal((n, n))
    A = V @ Ad @ np.linalg.inv(V)
    return A, rng.standard_normal((n, m)), rng.standard_normal((p, n)), rng.standard_normal((p, m))


@pytest.mark.parametrize("seed", range(3))
def test_modal_residualize_keeps_slow_poles_dc_gain_and_reports_its_error(seed):
    rng = np.random.default_rng(40 + seed)
    slow = [-0.5, -2.0 + 3.0j, -8.0]
    fast = [-900.0 + 400.0j, -3000.0]
    A, B, C, D = _two_time_scale(rng, slow, fast)
    Ar, Br, Cr, Dr, err = modal_residualize(A, B, C, D, 4)
    want = np.sort_complex(np.array([-0.5, -2 + 3j, -2 - 3j, -8.0]))
    assert np.allclose(np.sort_complex(np.linalg.eigvals(Ar)), want, rtol=1e-8)
    dc = D - C @ np.linalg.solve(A, B)
    assert np.allclose(Dr - Cr @ np.linalg.solve(Ar, Br), dc, rtol=1e-9, atol=1e-12)
    # the reported error is the H-infinity norm of the difference (independent: a dense grid)
    n, r = A.shape[0], Ar.shape[0]
    w = np.logspace(-3, 6, 3000)
    diff = _hinf_grid(np.block([[A, np.zeros((n, r))], [np.zeros((r, n)), Ar]]),
                      np.vstack([B, Br]), np.hstack([C, -Cr]), D - Dr, w)
    assert diff.max() <= err * (1 + 1e-5)
    assert diff.max() >= err * 0.99
    # far below the fast modes the reduced system is accurate
    lo = w < 5.0
    assert diff[lo].max() <= 0.02 * _hinf_grid(A, B, C, D, w[lo]).max()


def test_modal_residualize_refuses_to_split_a_pair_and_unstable_systems():
    rng = np.random.default_rng(7)
    A, B, C, D = _two_time_scale(rng, [-1.0], [-50.0 + 20.0j])
    with pytest.raises(SynthesisError, match="splits modes of equal modulus"):
        modal_residualize(A, B, C, D, 2)
    with pytest.raises(SynthesisError, match="stable"):
        modal_residualize(-A, B, C, D, 1)


def test_reduce_controller_modal_keeps_structure_and_unstable_modes():
    rng = np.random.default_rng(21)
    K = _scheduled_controller(rng, 9, 2)
    rep = reduce_controller(K, 5, "modal")
    Kr = rep.controller
    assert Kr.nstates == 5 and [b for b in Kr.blocks] == [b for b in K.blocks]
    ev = np.sort(np.linalg.eigvals(K.A).real)[-2:]
    assert np.allclose(np.sort(np.linalg.eigvals(Kr.A).real)[-2:], ev, rtol=1e-8)
    # the kept stable modes are the slowest of K's stable modes
    stable = np.linalg.eigvals(K.A)
    stable = stable[stable.real < 0]
    kept = np.sort(np.abs(stable))[:3]
    got = np.sort(np.abs(np.linalg.eigvals(Kr.A)))
    assert all(np.isclose(got, k, rtol=1e-7).any() for k in kept)
    F = frequency_response((K.A, K.B, K.C, K.D), W)
    Fr = frequency_response((Kr.A, Kr.B, Kr.C, Kr.D), W)
    assert np.linalg.norm(F - Fr, 2, axis=(1, 2)).max() <= rep.error_bound * (1 + 1e-5)


def test_residualize_above_then_balanced_is_the_two_steps_and_its_bound_holds():
    rng = np.random.default_rng(33)
    slow = [-0.3, -1.0 + 2.0j, -4.0, -12.0, -30.0]
    fast = [-2500.0, -800.0 + 300.0j]
    A, B, C, D = _two_time_scale(rng, slow, fast, m=3, p=2)
    blocks = (Block.scheduling("mach", 0.6, 0.2),)
    D[:1, :1] *= 0.1
    K = LFTSystem(A, B, C, D, blocks, ["r", "q"], ["u"])
    rep = reduce_controller(K, 4, "truncate", residualize_above=100.0)
    assert rep.n_fast_residualized == 3 and rep.residualize_above == 100.0
    # the same two steps by hand
    A1, B1, C1, D1, e1 = modal_residualize(A, B, C, D, 6)
    A2, B2, C2, D2, hsv = balanced_reduce(A1, B1, C1, D1, 4, "truncate")
    Kr = rep.controller
    w = np.logspace(-3, 5, 2000)
    assert np.allclose(frequency_response((Kr.A, Kr.B, Kr.C, Kr.D), w),
                       frequency_response((A2, B2, C2, D2), w), rtol=1e-7, atol=1e-9)
    assert rep.error_bound == pytest.approx(e1 + 2 * hsv[4:].sum(), rel=1e-12)
    F = frequency_response((A, B, C, D), w)
    Fr = frequency_response((Kr.A, Kr.B, Kr.C, Kr.D), w)
    assert np.linalg.norm(F - Fr, 2, axis=(1, 2)).max() <= rep.error_bound * (1 + 1e-6)
    # the slow modes decide what balancing keeps: 4 of the 6 slow states
    assert np.abs(np.linalg.eigvals(Kr.A)).max() < 100.0


def test_residualize_above_refusals_name_the_value():
    rng = np.random.default_rng(34)
    A, B, C, D = _two_time_scale(rng, [-1.0, -5.0], [-3000.0])
    K = LFTSystem(A, B, C, D, (Block.scheduling("mach", 0.6, 0.2),), ["q"], ["u"])
    with pytest.raises(LPVError, match=r"order=3 exceeds the 2 states left after residualising "
                                       r"the 1 modes faster than 100 rad/s"):
        reduce_controller(K, 3, "truncate", residualize_above=100.0)
    with pytest.raises(LPVError, match="residualize_above must be a positive number"):
        reduce_controller(K, 2, "truncate", residualize_above=-1.0)
