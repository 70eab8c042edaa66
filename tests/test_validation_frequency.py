"""Frequency-domain validation: each routine against an independent computation."""

import numpy as np
import pytest
from scipy.optimize import minimize

from lpv_design.errors import DataError
from lpv_design.problems import validation_cases as cases
from lpv_design.validation import frequency as F

SCHED = {"mach": cases.MACH0, "altitude": cases.ALT0_M}


@pytest.fixture(scope="module")
def record():
    return cases.synthetic_record({"elevator_eff": 0.2}, noise_std=2e-4, n_periods=6)


@pytest.fixture(scope="module")
def fdata(record):
    return F.frequency_data(record["u"], record["y"], record["dt"], record["period"], n_transient=1)


@pytest.fixture(scope="module")
def model():
    return cases.f16_uncertain_model()


def _sigma():
    return cases.bin_noise_std(2e-4, 1000, 5)


def test_full_block_matches_closed_form_siso(model, fdata):
    # input-multiplicative scalar block: eta = u, y = G (u + wd xi) + ww w
    # => gamma = |Y - G U| / (|G| wd |U| + ww)  (triangle inequality, attained)
    fm = F.frozen_model(model, SCHED, blocks=["elevator_eff"])
    ww = 3.0 * _sigma()
    res = F.gamma_full_block(F.build_forms(fm, fdata, 0.2, ww))
    M = fm.discretize(fdata.dt).response(fdata.omega)
    G, U, Y = M[:, 1, 1], fdata.U[:, 0], fdata.Y[:, 0]
    closed = np.abs(Y - G * U) / (np.abs(G) * 0.2 * np.abs(U) + ww)
    np.testing.assert_allclose(res.gamma, closed, rtol=1e-8)
    assert np.max(res.gap) < 1e-4 * np.max(res.gamma)


def _fu(M, delta, nxi, neta):
    M11, M12 = M[:neta, :nxi], M[:neta, nxi:]
    M21, M22 = M[neta:, :nxi], M[neta:, nxi:]
    return M22 + M21 @ delta @ np.linalg.solve(np.eye(neta) - M11 @ delta, M12)


def test_full_block_matches_brute_force_feedback_block(model, fdata):
    # m_alpha block alone: M11 != 0 (dynamic loop). Brute force over complex delta:
    # gamma = min_delta max(|delta| / wd, |Y - Fu(M, delta) U| / ww).
    fm = F.frozen_model(model, SCHED, blocks=["m_alpha"])
    wd, ww = 0.3, 3.0 * _sigma()
    idx = np.array([0, 7, 19, 40, 59])
    sub = F.FrequencyData(fdata.omega[idx], fdata.U[idx], fdata.Y[idx], fdata.sigma_Y[idx],
                          fdata.dt, fdata.period, fdata.n_periods, 1, fdata.bins[idx])
    res = F.gamma_full_block(F.build_forms(fm, sub, wd, ww))
    M = fm.discretize(sub.dt).response(sub.omega)
    for i in range(idx.size):
        def level(p):
            d = np.array([[p[0] + 1j * p[1]]])
            r = sub.Y[i] - _fu(M[i], d, 1, 1) @ sub.U[i]
            return max(abs(d[0, 0]) / wd, np.linalg.norm(r) / ww)
        grid = np.linspace(-1.5 * wd, 1.5 * wd, 121)
        vals = np.array([[level((a, b)) for b in grid] for a in grid])
        k = np.unravel_index(np.argmin(vals), vals.shape)
        best = minimize(level, [grid[k[0]], grid[k[1]]], method="Nelder-Mead",
                        options={"xatol": 1e-12, "fatol": 1e-14, "maxiter": 4000})
        brute = min(best.fun, vals.min())
        assert res.gamma[i] <= brute * (1 + 1e-6), (i, res.gamma[i], brute)
        assert res.gamma[i] >= brute * (1 - 1e-3), (i, res.gamma[i], brute)


def test_witness_reproduces_data(model, fdata):
    fm = F.frozen_model(model, SCHED)
    ww = 3.0 * _sigma()
    forms = F.build_forms(fm, fdata, 0.2, ww)
    res = F.gamma_full_block(forms)
    M = fm.discretize(fdata.dt).response(fdata.omega)
    for i in range(0, fdata.omega.size, 7):
        d = 0.2 * res.witness_delta[i]                      # physical Delta
        assert np.linalg.norm(res.witness_delta[i], 2) <= res.gamma_upper[i] * (1 + 1e-9)
        w = fdata.Y[i] - _fu(M[i], d, 2, 2) @ fdata.U[i]
        assert np.linalg.norm(w) / ww <= res.gamma_upper[i] * (1 + 1e-6)
    assert np.max(res.gap) <= 1e-4 * np.max(res.gamma)


def test_full_block_sdp_agrees_with_eigen_path(model, fdata):
    fm = F.frozen_model(model, SCHED)
    idx = np.arange(0, 60, 12)
    sub = F.FrequencyData(fdata.omega[idx], fdata.U[idx], fdata.Y[idx], fdata.sigma_Y[idx],
                          fdata.dt, fdata.period, fdata.n_periods, 1, fdata.bins[idx])
    forms = F.build_forms(fm, sub, 0.2, 3.0 * _sigma())
    fast = F.gamma_full_block(forms)
    sdp = F.gamma_sdp(forms, F.full_block(forms.structure), rtol=1e-5, witness=False,
                      upper=fast.gamma_upper * 1.5)
    np.testing.assert_allclose(sdp.gamma, fast.gamma, rtol=2e-4)


def test_structured_bounds_are_ordered_and_witness_is_structured(model, fdata):
    fm = F.frozen_model(model, SCHED)
    idx = np.array([2, 30, 55])
    sub = F.FrequencyData(fdata.omega[idx], fdata.U[idx], fdata.Y[idx], fdata.sigma_Y[idx],
                          fdata.dt, fdata.period, fdata.n_periods, 1, fdata.bins[idx])
    ww = 3.0 * _sigma()
    forms = F.build_forms(fm, sub, 0.2, ww)
    full = F.gamma_full_block(forms)
    st = F.gamma_sdp(forms, lower=full.gamma)
    assert np.all(st.gamma >= full.gamma * (1 - 1e-3))          # more structure, larger level
    assert np.all(st.gamma <= st.gamma_upper * (1 + 1e-3))      # certificate below witness
    M = fm.discretize(sub.dt).response(sub.omega)
    for i, d in enumerate(st.witness_delta):
        assert np.allclose(d, np.diag(np.diag(d)))              # diagonal
        assert np.allclose(np.diag(d).imag, 0, atol=1e-12)      # real scalars
        assert np.max(np.abs(np.diag(d))) <= st.gamma_upper[i] * (1 + 1e-6)
        w = sub.Y[i] - _fu(M[i], 0.2 * d, 2, 2) @ sub.U[i]
        assert np.linalg.norm(w) / ww <= st.gamma_upper[i] * (1 + 1e-6)


def test_frequency_data_recovers_transfer_function():
    # noise-free LTI system, multisine: Y/U equals the ZOH frequency response
    A = np.array([[-1.0, 1.0], [-4.0, -1.2]])
    B = np.array([[0.0], [2.0]])
    C = np.array([[0.0, 1.0]])
    D = np.zeros((1, 1))
    dt, N = 0.01, 500
    u = F.multisine(N, dt, np.arange(1, 40, 3), 0.1, seed=3, n_periods=6)
    y = cases.simulate_lti(A, B, C, D, u, dt)
    fd = F.frequency_data(u, y, dt, N, n_transient=3)   # transient bias ~ exp(-1.1 * 15 s)
    assert fd.bins.tolist() == list(range(1, 40, 3))
    Ad, Bd = cases.zoh(A, B, dt)
    z = np.exp(1j * fd.omega * dt)
    G = np.array([(C @ np.linalg.solve(zi * np.eye(2) - Ad, Bd))[0, 0] for zi in z])
    np.testing.assert_allclose(fd.Y[:, 0] / fd.U[:, 0], G, rtol=1e-6)
    # a cosine of amplitude a gives |U| = a/2
    t = np.arange(N * 3)
    x = 0.7 * np.cos(2 * np.pi * 5 * t / N + 0.3)
    fd2 = F.frequency_data(x, x, dt, N, n_transient=1, bins=[5])
    assert abs(fd2.U[0, 0] - 0.35 * np.exp(0.3j)) < 1e-12


def test_noise_std_estimate_and_coverage():
    rng = np.random.default_rng(5)
    N, P, sig = 400, 8, 0.1
    u = F.multisine(N, 0.01, np.arange(1, 101), 1.0, seed=1, n_periods=P)
    y = sig * rng.standard_normal(u.size)
    fd = F.frequency_data(u, y, 0.01, N, n_transient=0)
    true = sig / np.sqrt(N * P)
    ratio = np.sqrt(np.mean(fd.sigma_Y ** 2)) / true
    assert 0.9 < ratio < 1.1
    # coverage factor: fraction of records whose max over 100 bins exceeds c*sigma ~ alpha
    c = F.noise_coverage(100, alpha=0.2)
    n = (rng.standard_normal((3000, 100)) + 1j * rng.standard_normal((3000, 100))) / np.sqrt(2)
    frac = np.mean(np.abs(n).max(axis=1) > c)
    assert 0.12 < frac < 0.21          # union bound: <= alpha, close to it for small alpha


def test_bad_inputs_raise(model, fdata):
    fm = F.frozen_model(model, SCHED)
    with pytest.raises(ValueError, match="W_noise must be > 0"):
        F.build_forms(fm, fdata, 1.0, 0.0)
    with pytest.raises(DataError, match="period"):
        F.frequency_data(np.zeros(100), np.zeros(100), 0.01, 100, n_transient=1)
    with pytest.raises(DataError, match="scheduling"):
        F.frozen_model(model, {"mach": 0.6})
    with pytest.raises(ValueError, match="W_delta"):
        F.build_forms(fm, fdata, np.ones(3), 1.0)


from hypothesis import given, settings, strategies as st  # noqa: E402


def _forms_siso(G, U, Y, wd, ww):
    """Forms of y = G (u + wd xi) + ww w, eta = u, built by hand (no model)."""
    nf = G.size
    Lxi = np.zeros((nf, 1, 2), complex)
    Lxi[:, 0, 0] = 1
    Leta = np.zeros((nf, 1, 2), complex)
    Leta[:, 0, 1] = U
    Lw = np.zeros((nf, 1, 2), complex)
    Lw[:, 0, 0] = -G * wd / ww
    Lw[:, 0, 1] = (Y - G * U) / ww
    return F.Forms(Lxi, Leta, Lw, (F.BlockSpec("d", "complex_full", 1, 1),))


cplx = st.tuples(st.floats(-10, 10), st.floats(-10, 10)).map(lambda p: complex(*p))


@settings(max_examples=60, deadline=None)
@given(G=cplx, U=cplx, Y=cplx, wd=st.floats(1e-3, 10), ww=st.floats(1e-3, 10))
def test_property_closed_form_and_monotone(G, U, Y, wd, ww):
    if abs(U) < 1e-3 or abs(Y - G * U) < 1e-6:
        return
    arr = [np.array([v]) for v in (G, U, Y)]
    g = F.gamma_full_block(_forms_siso(*arr, wd, ww)).gamma[0]
    closed = abs(Y - G * U) / (abs(G) * wd * abs(U) + ww)
    assert g == pytest.approx(closed, rel=1e-6)
    # larger weights can only lower the level; scaling data and noise weight together: same level
    g2 = F.gamma_full_block(_forms_siso(*arr, 2 * wd, 1.5 * ww)).gamma[0]
    assert g2 <= g * (1 + 1e-9)
    g3 = F.gamma_full_block(_forms_siso(arr[0], 3 * arr[1], 3 * arr[2], wd, 3 * ww)).gamma[0]
    assert g3 == pytest.approx(g, rel=1e-6)


def _forms_real(G, U, Y, wd, ww):
    f = _forms_siso(G, U, Y, wd, ww)
    return F.Forms(f.Lxi, f.Leta, f.Lw, (F.BlockSpec("d", "real_scalar", 1, 1),))


def test_full_block_exact_where_the_multiplier_optimum_is_extreme():
    # issue 15: the golden-section search was fixed to logit(s) in [-25, 25] on unscaled forms;
    # with small data (rad) and a small noise bound the optimal multiplier lies outside and the
    # certified level came out low. Check against the closed form over data scales 1..1e-4,
    # Delta bounds 0.2..5 and noise bounds 1e-3..1e-8.
    rng = np.random.default_rng(7)
    nf = 40
    G = rng.standard_normal(nf) + 1j * rng.standard_normal(nf)
    U0 = rng.standard_normal(nf) + 1j * rng.standard_normal(nf)
    old_worst = 1.0
    for scale in (1.0, 1e-2, 1e-4):
        U = scale * U0
        for wd in (0.2, 1.0, 5.0):
            for ww in (1e-3, 1e-6, 1e-8):
                Y = G * U * (1.2 + 0.1j) + 0.3 * ww * (rng.standard_normal(nf)
                                                       + 1j * rng.standard_normal(nf))
                forms = _forms_siso(G, U, Y, wd, ww)
                res = F.gamma_full_block(forms)
                closed = np.abs(Y - G * U) / (np.abs(G) * wd * np.abs(U) + ww)
                # squared forms: double precision limits the agreement once the noise bound
                # is below 1e-7 of the data (2e-4 at 1e-8, still below the verdict tol 1e-3)
                rtol = 1e-6 if ww / scale >= 1e-6 else 3e-4
                np.testing.assert_allclose(res.gamma, closed, rtol=rtol,
                                           err_msg=f"scale {scale} wd {wd} ww {ww}")
                assert np.all(res.gamma_upper <= closed * (1 + max(rtol, 1e-5)))
                if scale == 1e-4 and ww == 1e-8:
                    # the old search on the same forms: best level over its bracket
                    Xi, H, W = (F.gram(L) for L in (forms.Lxi, forms.Leta, forms.Lw))
                    E = np.zeros_like(Xi)
                    E[:, -1, -1] = 1.0
                    best = np.full(nf, -np.inf)
                    for r in np.linspace(-25, 25, 501):
                        t = 1 / (1 + np.exp(-r))
                        best = np.maximum(best, F.pencil_level(t * Xi + (1 - t) * W,
                                                                t * H + (1 - t) * E)[0])
                    old_worst = min(old_worst, float(np.min(np.sqrt(np.maximum(best, 0))
                                                            / closed)))
    assert old_worst < 0.95, old_worst          # the old bracket could not reach the optimum


def test_real_scalar_closed_form_against_brute_force():
    # one real scalar outside the loop: gamma = min over REAL d of max(|d|, |eps + c d|)
    rng = np.random.default_rng(3)
    nf = 30
    G = rng.standard_normal(nf) + 1j * rng.standard_normal(nf)
    U = rng.standard_normal(nf) + 1j * rng.standard_normal(nf)
    Y = G * U * (1 + 0.3 * rng.standard_normal(nf) * np.exp(1j * rng.uniform(-1, 1, nf)))
    for wd, ww in ((0.2, 0.05), (1.0, 1e-4), (0.05, 2.0), (0.0, 0.3)):
        forms = _forms_real(G, U, Y, wd, ww)
        assert F.real_scalar_closed_form(forms)
        res = F.gamma_real_scalar(forms)
        d = np.linspace(-40, 40, 400001)
        for i in range(0, nf, 3):
            r = Y[i] - G[i] * U[i] * (1 + wd * d)
            brute = np.min(np.maximum(np.abs(d), np.abs(r) / ww))
            assert res.gamma[i] <= brute * (1 + 1e-9) + 1e-12
            assert res.gamma[i] >= brute * (1 - 1e-3)
            # the witness is real and reproduces the data at its level
            dn = res.witness_delta[i][0, 0]
            assert dn.imag == 0 and abs(dn) <= res.gamma[i] * (1 + 1e-9)
            w = Y[i] - G[i] * U[i] * (1 + wd * dn.real)
            assert abs(w) / ww <= res.gamma[i] * (1 + 1e-9)
        # real >= complex relaxation; and it agrees with the structured S-procedure bounds
        full = F.gamma_full_block(forms)
        assert np.all(res.gamma >= full.gamma * (1 - 1e-9))
    sdp = F.gamma_sdp(_forms_real(G[:4], U[:4], Y[:4], 0.2, 0.05), witness=True)
    exact = F.gamma_real_scalar(_forms_real(G[:4], U[:4], Y[:4], 0.2, 0.05)).gamma
    assert np.all(sdp.gamma <= exact * (1 + 2e-3)) and np.all(sdp.gamma_upper >= exact * (1 - 1e-6))


def _closed_loop_record(sig=2e-3, P=8, N=400, k=5.0, seed=2):
    """LTI plant under proportional feedback, periodic reference on 12 lines, output noise."""
    A = np.array([[-1.0, 1.0], [-4.0, -1.2]])
    B = np.array([[0.0], [2.0]])
    Ad, Bd = cases.zoh(A, B, 0.01)
    r = F.multisine(N, 0.01, np.arange(1, 13), 0.1, seed=1, n_periods=P)
    rng = np.random.default_rng(seed)
    x = np.zeros(2)
    u, y = np.empty(r.size), np.empty(r.size)
    for i in range(r.size):
        y[i] = x[1] + sig * rng.standard_normal()
        u[i] = k * (r[i] - y[i])
        x = Ad @ x + Bd[:, 0] * u[i]
    return u, y, N, P


def test_model_free_noise_and_excited_lines_in_closed_loop():
    u, y, N, P = _closed_loop_record()
    fd = F.frequency_data(u, y, 0.01, N, n_transient=1)
    # only the reference lines: the fed-back noise in the other bins is not "excitation"
    assert fd.bins.tolist() == list(range(1, 13))
    true = 2e-3 / np.sqrt(N * (P - 1))
    est = F.noise_sigma(fd)[:, 0]
    ratio = np.sqrt(np.mean(est ** 2)) / true
    assert 0.75 < ratio < 1.25, ratio
    # the scatter of Y alone sees the noise through the loop (|S| < 1 at these lines): low
    assert np.sqrt(np.mean(fd.sigma_Y[:, 0] ** 2)) / true < 0.8 * ratio
    # open loop (the same input every period) the model-free estimate equals sigma_Y
    rec = cases.synthetic_record(noise_std=2e-4, n_periods=4)
    fo = F.frequency_data(rec["u"], rec["y"], rec["dt"], rec["period"], 1)
    np.testing.assert_allclose(F.noise_sigma(fo), fo.sigma_Y, rtol=1e-6)


def test_detrend_removes_drift_and_keeps_periodic_signals():
    u, y, N, P = _closed_loop_record(sig=1e-4)
    ramp = 1e-3 * np.arange(u.size) * 0.01            # 1e-3 per s drift on both signals
    ref = F.frequency_data(u, y, 0.01, N, 1, bins=np.arange(1, 13))
    drift = F.frequency_data(u + ramp, y + 0.5 * ramp, 0.01, N, 1, bins=ref.bins)
    fixed = F.frequency_data(u + ramp, y + 0.5 * ramp, 0.01, N, 1, bins=ref.bins, detrend=True)
    err_drift = np.max(np.abs(drift.Y - ref.Y))
    err_fixed = np.max(np.abs(fixed.Y - ref.Y))
    assert err_fixed < 0.05 * err_drift and err_fixed < 3 * np.max(ref.sigma_Y)
    # an exactly periodic record is left unchanged (the period means do not drift)
    x = F.multisine(N, 0.01, [3, 5], 1.0, n_periods=4)
    a = F.frequency_data(x, x, 0.01, N, 1, bins=[3, 5])
    b = F.frequency_data(x, x, 0.01, N, 1, bins=[3, 5], detrend=True)
    np.testing.assert_allclose(b.U, a.U, atol=1e-15)
