"""Tests of D-scale fitting (lpv_design.synthesis.dfit)."""

import control
import numpy as np
import pytest

from lpv_design.errors import DataError, SynthesisError
from lpv_design.synthesis.dfit import fit_magnitude, fit_mu_scalings, fit_scaling
from lpv_design.synthesis.mu import frequency_response, mu_sweep

W = np.logspace(-2, 3, 120)


def mag(num, den, w=W):
    s = 1j * w
    return np.abs(np.polyval(num, s) / np.polyval(den, s))


def assert_stable_minphase(f):
    assert np.all(np.real(f.poles) < 0) and np.all(np.real(f.zeros) < 0)
    # python-control agrees on poles/zeros of H and of its inverse
    assert np.all(np.real(control.poles(f.tf())) < 0)
    assert np.all(np.real(control.poles(f.inverse_tf())) < 0)
    assert np.all(np.real(control.poles(f.ss())) < 0)
    assert np.all(np.real(control.poles(f.inverse_ss())) < 0)


@pytest.mark.parametrize("num,den,order", [
    ([2.0, 2.0], [1.0, 10.0], 1),
    (np.polymul([3.0], [1.0, 0.4, 4.0]), np.polymul([1.0, 5.0], [1.0, 0.5]), 2),
    (np.polymul([1.0, 1.0], [1.0, 2.0, 100.0]), np.polymul([1.0, 30.0], np.polymul([1.0, 3.0], [1.0, 0.1]))
     , 3),
])
def test_exact_recovery(num, den, order):
    f = fit_magnitude(W, mag(num, den), order)
    assert f.max_err_db < 1e-6
    assert_stable_minphase(f)
    den = np.asarray(den, float)
    assert np.allclose(f.den / f.den[0], den / den[0], rtol=1e-5)
    assert np.allclose(f.num / f.den[0], np.asarray(num, float) / den[0], rtol=1e-5)
    # the state-space realisation has the same magnitude (independent evaluation through control)
    resp = np.abs(f.ss()(1j * W)).reshape(-1)
    assert np.allclose(resp, mag(num, den), rtol=1e-6)
    inv = np.abs(f.inverse_ss()(1j * W)).reshape(-1)
    assert np.allclose(inv * resp, 1.0, rtol=1e-8)


def test_nonminimum_phase_data_gives_reflected_zero():
    """|(s-1)/(s+2)| = |(s+1)/(s+2)|: the fit must return the minimum-phase version."""
    f = fit_magnitude(W, mag([1.0, -1.0], [1.0, 2.0]), 1)
    assert f.max_err_db < 1e-8
    assert f.zeros[0].real == pytest.approx(-1.0, rel=1e-6)
    assert f.poles[0].real == pytest.approx(-2.0, rel=1e-6)


def test_order_zero_is_geometric_mean():
    m = np.array([1.0, 4.0, 16.0])
    f = fit_magnitude([1.0, 2.0, 3.0], m, 0)
    assert f.gain == pytest.approx(4.0)
    assert f.max_err_db == pytest.approx(20 * np.log10(4.0))


def test_auto_order_smallest_meeting_tolerance():
    num = np.polymul([1.0, 1.0], [1.0, 2.0, 100.0])
    den = np.polymul([1.0, 30.0], np.polymul([1.0, 3.0], [1.0, 0.1]))
    f = fit_scaling(W, mag(num, den), tol_db=0.05, max_order=5)
    assert f.order == 3 and f.met_tolerance
    f1 = fit_scaling(W, mag([2.0, 2.0], [1.0, 10.0]), tol_db=0.05)
    assert f1.order == 1
    # lower orders really miss the tolerance
    assert fit_magnitude(W, mag(num, den), 2).max_err_db > 0.05


def test_tolerance_not_met_raises_or_flags():
    rng = np.random.default_rng(0)
    m = np.exp(np.cumsum(rng.standard_normal(W.size) * 0.2))
    with pytest.raises(SynthesisError, match="no order <= 2 meets tol_db=0.01"):
        fit_scaling(W, m, tol_db=0.01, max_order=2)
    f = fit_scaling(W, m, tol_db=0.01, max_order=2, require_tol=False)
    assert not f.met_tolerance and f.max_err_db > 0.01
    assert_stable_minphase(f)


def test_weights_focus_the_fit():
    """A 1st-order fit to 2nd-order data: weighting the high band reduces the error there."""
    m = mag([1.0, 0.2, 1.0], [1.0, 3.0, 2.0])
    hi = W > 10
    f_u = fit_magnitude(W, m, 1)
    f_w = fit_magnitude(W, m, 1, weights=np.where(hi, 1.0, 1e-4))
    err = lambda f: np.max(np.abs(20 * np.log10(f(W[hi]) / m[hi])))
    assert err(f_w) < err(f_u)


def test_fit_mu_scalings_from_sweep():
    rng = np.random.default_rng(3)
    A = rng.standard_normal((6, 6))
    A -= (max(np.linalg.eigvals(A).real) + 0.5) * np.eye(6)
    sys = (A, rng.standard_normal((6, 3)), rng.standard_normal((3, 6)), 0.1 * rng.standard_normal((3, 3)))
    w = np.logspace(-1, 2, 40)
    res = mu_sweep(frequency_response(sys, w), w, [("complex_scalar", 1), ("complex_full", (2, 2))])
    fits = fit_mu_scalings(res, order=2)
    assert list(fits) == [0]
    assert_stable_minphase(fits[0])
    assert fits[0].rms_err_db < 3.0


def test_bad_inputs():
    with pytest.raises(DataError, match="same length"):
        fit_magnitude([1.0, 2.0], [1.0], 0)
    with pytest.raises(DataError, match=r"magnitude\[1\]"):
        fit_magnitude([1.0, 2.0], [1.0, -1.0], 0)
    with pytest.raises(DataError, match="increasing"):
        fit_magnitude([2.0, 1.0], [1.0, 1.0], 0)
    with pytest.raises(DataError, match="at least 5"):
        fit_magnitude([1.0, 2.0, 3.0], [1.0, 1.0, 1.0], 2)
    with pytest.raises(DataError, match="order"):
        fit_magnitude([1.0, 2.0, 3.0], [1.0, 1.0, 1.0], -1)
    with pytest.raises(DataError, match="NaN|finite"):
        fit_magnitude([1.0, np.nan], [1.0, 1.0], 0)


def test_block_scalings_form_scaled_system():
    """D_L M D_R^-1 through python-control equals the pointwise scaled frequency response."""
    from lpv_design.synthesis.dfit import block_scalings

    rng = np.random.default_rng(4)
    blocks = [("complex_scalar", 1), ("complex_full", (2, 3))]  # rows 1+3, cols 1+2
    nx, p, m = 5, 4 + 1, 3 + 2  # plus one extra output and two extra inputs
    A = rng.standard_normal((nx, nx))
    A -= (max(np.linalg.eigvals(A).real) + 0.5) * np.eye(nx)
    M = control.ss(A, rng.standard_normal((nx, m)), rng.standard_normal((p, nx)), rng.standard_normal((p, m)))
    f0 = fit_magnitude(W, mag([2.0, 2.0], [1.0, 10.0]), 1)
    f1 = fit_magnitude(W, mag([1.0, 0.4, 4.0], [1.0, 5.0, 3.0]), 2)
    DL, DRi = block_scalings(blocks, {0: f0, 1: f1}, n_extra_out=1, n_extra_in=2)
    assert DL.noutputs == p and DRi.ninputs == m
    assert np.all(np.real(control.poles(DL)) < 0) and np.all(np.real(control.poles(DRi)) < 0)
    S = DL * M * DRi
    w = np.array([0.3, 2.0, 40.0])
    got = np.moveaxis(S(1j * w), -1, 0)
    Mf = np.moveaxis(M(1j * w), -1, 0)
    for k, wk in enumerate(w):
        h0 = np.polyval(f0.num, 1j * wk) / np.polyval(f0.den, 1j * wk)
        h1 = np.polyval(f1.num, 1j * wk) / np.polyval(f1.den, 1j * wk)
        dl = np.diag([h0, h1, h1, h1, 1.0])
        dr = np.diag([h0, h1, h1, 1.0, 1.0])
        assert np.allclose(got[k], dl @ Mf[k] @ np.linalg.inv(dr), rtol=1e-8, atol=1e-10)
    with pytest.raises(DataError, match="matrix D"):
        block_scalings([("real_scalar", 2)], {0: f0})
