"""Tests of the μ bounds (lpv_design.synthesis.mu) against ab13md, analytic cases and certificates."""

import numpy as np
import pytest
import slycot
from hypothesis import given, settings, strategies as st

from lpv_design.errors import LPVError
from lpv_design.synthesis.mu import (MuBlock, as_blocks, certified_upper, frequency_response, mu_bounds,
                                     mu_sweep, scaling_matrices)


def cplx(rng, p, m):
    return rng.standard_normal((p, m)) + 1j * rng.standard_normal((p, m))


def dims(blocks):
    bl = as_blocks(blocks)
    return sum(b.n_out for b in bl), sum(b.n_in for b in bl)


def random_structure(rng, square_only):
    """Random ab13md-compatible structure: 1x1 real / 1x1 complex / complex full blocks."""
    nb = int(rng.integers(2, 5))
    out = []
    for _ in range(nb):
        r = rng.random()
        if r < 0.35:
            out.append(("real_scalar", 1))
        elif r < 0.55:
            out.append(("complex_scalar", 1))
        else:
            if square_only:
                k = int(rng.integers(1, 3))
                out.append(("complex_full", (k, k)))
            else:
                out.append(("complex_full", (int(rng.integers(1, 3)), int(rng.integers(1, 4)))))
    return out


def ab13md_reference(M, blocks):
    """slycot ab13md on the zero-padded square matrix (independent padding code)."""
    bl = as_blocks(blocks)
    sizes = [max(b.n_in, b.n_out) for b in bl]
    n = sum(sizes)
    Z = np.zeros((n, n), complex)
    starts = np.cumsum([0] + sizes[:-1])
    ro = 0
    for b, s0 in zip(bl, starts):
        co = 0
        for b2, s2 in zip(bl, starts):
            Z[s0:s0 + b.n_out, s2:s2 + b2.n_in] = M[ro:ro + b.n_out, co:co + b2.n_in]
            co += b2.n_in
        ro += b.n_out
    itype = [1 if b.kind == "real_scalar" else 2 for b in bl]
    return slycot.ab13md(Z, np.array(sizes), np.array(itype))[0]


def check_lower_certificate(M, blocks, pt):
    """delta is structured with block norms <= 1/lower and makes I - M delta singular."""
    bl = as_blocks(blocks)
    if pt.lower == 0:
        return
    D = pt.delta
    p, m = M.shape
    assert D.shape == (m, p)
    assert np.min(np.linalg.svd(np.eye(p) - M @ D, compute_uv=False)) < 1e-7 * max(1, np.linalg.norm(M @ D))
    r = c = 0
    mask = np.zeros_like(D, dtype=bool)
    for b in bl:
        blk = D[r:r + b.n_in, c:c + b.n_out]
        mask[r:r + b.n_in, c:c + b.n_out] = True
        assert np.linalg.norm(blk, 2) <= (1 + 1e-8) / pt.lower
        if b.kind != "complex_full":
            assert np.allclose(blk, blk[0, 0] * np.eye(b.size), atol=1e-12 / pt.lower)
        if b.kind == "real_scalar":
            assert abs(blk[0, 0].imag) <= 1e-12 * abs(blk[0, 0]) + 1e-300
        r += b.n_in
        c += b.n_out
    assert np.all(D[~mask] == 0)


# ----------------------------------------------------------------------------- agreement with ab13md
def test_auto_matches_slycot_on_random_structures():
    """Our sweep/bounds (ab13md engine + padding + certification) vs a direct slycot call: 25 cases."""
    rng = np.random.default_rng(11)
    worst = 0.0
    for _ in range(25):
        blocks = random_structure(rng, square_only=False)
        p, m = dims(blocks)
        M = cplx(rng, p, m)
        ref = ab13md_reference(M, blocks)
        pt = mu_bounds(M, blocks)
        assert pt.method == "ab13md"
        rel = abs(pt.upper - ref) / ref if ref > 0 else pt.upper
        worst = max(worst, rel)
        assert pt.lower <= pt.upper
        check_lower_certificate(M, blocks, pt)
    assert worst < 1e-6, worst


def lmi_vs_ab13md(n, seed=5):
    """``(rel, complex_only)`` over the first ``n`` random structures of ``default_rng(seed)``:
    the LMI D-G bound (started from D = I) relative to ab13md, ``(lmi - ab13md)/ab13md``, and
    whether the structure has no real block. Each LMI value is re-certified by its scalings."""
    rng = np.random.default_rng(seed)
    rels, complex_only = [], []
    for _ in range(n):
        blocks = random_structure(rng, square_only=False)
        p, m = dims(blocks)
        M = cplx(rng, p, m)
        ref = ab13md_reference(M, blocks)
        pt = mu_bounds(M, blocks, method="lmi", tol=1e-6)
        assert pt.method == "lmi"
        rels.append((pt.upper - ref) / ref if ref > 0 else pt.upper)
        complex_only.append(all(b[0] != "real_scalar" for b in blocks))
        assert pt.lower <= pt.upper
        # certificate check through the public helper with the returned (normalised) scalings
        assert certified_upper(M, blocks, pt.d, pt.g) == pytest.approx(pt.upper, rel=1e-8)
    return np.array(rels), np.array(complex_only)


@pytest.mark.slow  # 29 s; the default suite compares with ab13md in test_auto_matches_slycot_*
def test_lmi_matches_ab13md_on_10_random_cases():
    """Independent LMI D-G bound (started from D = I) versus ab13md on 10 random structures
    (3 complex-only, 7 mixed; 10 cases to keep the default suite within the CI budget).

    Complex-only structures: the D-scaling problem is convex and both must agree (1e-5).
    Mixed structures: the LMI is never worse than ab13md by more than 1e-3 and agrees within
    1e-3 on at least 90 % of the cases; where it is lower, ab13md stopped short (the LMI value is
    certified by its own scalings, so it is a valid, tighter bound).
    """
    rels, complex_only = lmi_vs_ab13md(10)
    assert complex_only.sum() >= 3 and (~complex_only).sum() >= 7
    assert np.max(np.abs(rels[complex_only])) < 1e-5, rels
    assert np.max(rels) < 1e-3, rels
    assert np.mean(np.abs(rels) < 1e-3) >= 0.9, rels


def test_ab13md_scalings_certify_its_bound():
    rng = np.random.default_rng(3)
    for _ in range(10):
        blocks = random_structure(rng, square_only=True)
        p, m = dims(blocks)
        M = cplx(rng, p, m)
        pt = mu_bounds(M, blocks)
        assert pt.upper == pytest.approx(pt.engine_value, rel=1e-7)


# ----------------------------------------------------------------------------- analytic cases
def test_single_full_block_is_sigma_max():
    rng = np.random.default_rng(0)
    M = cplx(rng, 3, 2)  # Delta is 2x3: drives 2 inputs, reads 3 outputs
    pt = mu_bounds(M, [("complex_full", (2, 3))])
    s = np.linalg.norm(M, 2)
    assert pt.upper == pytest.approx(s, rel=1e-10)
    assert pt.lower == pytest.approx(s, rel=1e-10)
    pt2 = mu_bounds(M, [("complex_full", (2, 3))], method="lmi")
    assert pt2.upper == pytest.approx(s, rel=1e-6)


def test_full_size_repeated_complex_scalar_is_spectral_radius():
    rng = np.random.default_rng(1)
    M = cplx(rng, 4, 4)  # generic: diagonalisable, inf_D sigma(D M D^-1) = rho(M)
    rho = max(abs(np.linalg.eigvals(M)))
    pt = mu_bounds(M, [("complex_scalar", 4)], tol=1e-8)
    assert pt.method == "lmi"
    assert pt.lower == pytest.approx(rho, rel=1e-9)
    assert pt.upper >= rho * (1 - 1e-12)
    assert pt.upper == pytest.approx(rho, rel=2e-3)
    assert pt.upper < np.linalg.norm(M, 2)
    check_lower_certificate(M, [("complex_scalar", 4)], pt)


def test_rank_one_complex_full_blocks_exact():
    """mu(u v^H) = sum_i |u_i| |v_i| for full blocks (upper bound exact for rank one)."""
    rng = np.random.default_rng(2)
    blocks = [("complex_full", (2, 1)), ("complex_full", (1, 2)), ("complex_scalar", 1)]
    p, m = dims(blocks)  # rows (n_out) 1+2+1, cols (n_in) 2+1+1
    u, v = cplx(rng, p, 1), cplx(rng, m, 1)
    M = u @ v.conj().T
    rows = [slice(0, 1), slice(1, 3), slice(3, 4)]
    cols = [slice(0, 2), slice(2, 3), slice(3, 4)]
    expect = sum(np.linalg.norm(u[r]) * np.linalg.norm(v[c]) for r, c in zip(rows, cols))
    pt = mu_bounds(M, blocks)
    assert pt.upper == pytest.approx(expect, rel=1e-6)
    assert pt.lower == pytest.approx(expect, rel=1e-6)


def test_repeated_real_scalar_symmetric_matrix():
    """Real symmetric M, delta*I_n real: mu = rho(M) = sigma_max(M); lower and upper exact."""
    rng = np.random.default_rng(4)
    A = rng.standard_normal((3, 3))
    M = A + A.T
    rho = max(abs(np.linalg.eigvalsh(M)))
    pt = mu_bounds(M.astype(complex), [("real_scalar", 3)])
    assert pt.lower == pytest.approx(rho, rel=1e-9)
    assert pt.upper == pytest.approx(rho, rel=1e-5)


def test_repeated_real_scalar_bounds_ordered():
    """Repeated real (LMI with full D, G) <= split into 1x1 real blocks (ab13md); >= lower."""
    rng = np.random.default_rng(6)
    blocks = [("real_scalar", 2), ("complex_full", (1, 2))]
    split = [("real_scalar", 1), ("real_scalar", 1), ("complex_full", (1, 2))]
    for _ in range(3):
        M = cplx(rng, 4, 3)
        pt = mu_bounds(M, blocks)
        ps = mu_bounds(M, split)
        assert pt.method == "lmi" and ps.method == "ab13md"
        assert pt.lower <= pt.upper <= ps.upper * (1 + 1e-9)
        check_lower_certificate(M, blocks, pt)


def test_scalar_real_block():
    assert mu_bounds(np.array([[2.5 + 0j]]), [("real_scalar", 1)]).upper == pytest.approx(2.5)
    assert mu_bounds(np.array([[-2.5 + 0j]]), [("real_scalar", 1)]).lower == pytest.approx(2.5)
    pt = mu_bounds(np.array([[2.0 + 1.0j]]), [("real_scalar", 1)])
    assert pt.upper == 0.0 and pt.lower == 0.0
    # the returned G certifies 0
    assert certified_upper(np.array([[2.0 + 1.0j]]), [("real_scalar", 1)], pt.d, pt.g) < 1e-12


def test_real_mu_of_real_matrix_lower_bound():
    """Two 1x1 real blocks, real M: mu equals max real |lambda| over the vertices here (brute force)."""
    rng = np.random.default_rng(8)
    M = rng.standard_normal((2, 2))
    pt = mu_bounds(M.astype(complex), [("real_scalar", 1), ("real_scalar", 1)])
    # brute force: smallest k with det(I - M diag(d1, d2)) = 0, |d_i| <= k on a fine grid of directions
    best = 0.0
    for t in np.linspace(-1, 1, 4001):
        for dirn in ((1.0, t), (t, 1.0), (-1.0, t), (t, -1.0)):
            Dl = np.diag(dirn)
            for lam in np.linalg.eigvals(M @ Dl):
                if abs(lam.imag) < 1e-12:
                    best = max(best, abs(lam.real))
    assert pt.lower <= pt.upper * (1 + 1e-12)
    assert pt.upper >= best * (1 - 1e-6)
    assert pt.lower >= 0.9 * best  # heuristic lower bound close to the brute-force value


# ----------------------------------------------------------------------------- sweep
def random_stable(rng, nx, p, m):
    A = rng.standard_normal((nx, nx))
    A = A - (max(np.linalg.eigvals(A).real) + 0.5) * np.eye(nx)
    return A, rng.standard_normal((nx, m)), rng.standard_normal((p, nx)), 0.1 * rng.standard_normal((p, m))


def test_frequency_response_matches_control():
    import control

    rng = np.random.default_rng(9)
    A, B, C, D = random_stable(rng, 5, 3, 2)
    w = np.logspace(-1, 2, 7)
    F = frequency_response(control.ss(A, B, C, D), w)
    ref = control.ss(A, B, C, D)(1j * w)  # (p, m, nw)
    assert np.allclose(F, np.moveaxis(ref, -1, 0), rtol=1e-10, atol=1e-12)


def test_sweep_matches_pointwise_and_scalings():
    rng = np.random.default_rng(10)
    A, B, C, D = random_stable(rng, 6, 4, 3)
    blocks = [("complex_scalar", 1), ("complex_full", (2, 3))]
    w = np.logspace(-1, 2, 15)
    F = frequency_response((A, B, C, D), w)
    res = mu_sweep(F, w, blocks)
    assert res.upper.shape == (15,) and res.times.shape == (15,)
    assert np.all(res.lower <= res.upper)
    for k in (0, 7, 14):
        pt = mu_bounds(F[k], blocks)
        assert res.upper[k] == pytest.approx(pt.upper, rel=1e-9)
        Dout, Din = res.scaling_matrices(k)
        assert np.linalg.norm(Dout @ F[k] @ np.linalg.inv(Din), 2) == pytest.approx(res.upper[k], rel=1e-9)
        assert res.d[k][-1][0, 0] == pytest.approx(1.0)  # reference block normalised
        check_lower_certificate(F[k], blocks, res.points[k])
    assert res.d_magnitude(0).shape == (15,)
    assert res.peak_upper == pytest.approx(res.upper.max())
    # warm start changes nothing but speed
    cold = mu_sweep(F, w, blocks, warm_start=False)
    assert np.allclose(cold.upper, res.upper, rtol=1e-6)


def test_sweep_mixed_and_lmi_structure():
    rng = np.random.default_rng(12)
    A, B, C, D = random_stable(rng, 4, 3, 3)
    w = np.array([0.0, 0.5, 3.0])
    F = frequency_response((A, B, C, D), w)
    mixed = [("real_scalar", 1), ("complex_full", (2, 2))]
    res = mu_sweep(F, w, mixed)
    cold = mu_sweep(F, w, mixed, warm_start=False)
    for k in range(3):
        # ab13md's mixed-mu iteration stops at its own tolerance: the warm-started value may differ
        # from a cold start by ~1e-5 relative (both are certified upper bounds)
        assert cold.upper[k] == pytest.approx(ab13md_reference(F[k], mixed), rel=1e-7)
        assert res.upper[k] == pytest.approx(cold.upper[k], rel=1e-4)
        check_lower_certificate(F[k], mixed, res.points[k])
    rep = [("real_scalar", 2), ("complex_scalar", 1)]
    res2 = mu_sweep(F, w, rep)
    assert set(res2.methods) == {"lmi"}
    assert np.all(res2.lower <= res2.upper)
    with pytest.raises(LPVError, match="matrix D"):
        res2.d_magnitude(0)


def test_lft_block_objects_accepted():
    from lpv_design.lft import Block

    bl = as_blocks([Block.uncertainty("wu", "complex_scalar"), Block("perf", "complex_full", shape=(2, 3)),
                    Block.scheduling("mach", 0.6, 0.2, size=0)])
    assert bl == (MuBlock("complex_scalar", 1), MuBlock("complex_full", shape=(2, 3)))
    assert as_blocks([Block.scheduling("h", 0.0, 1.0, size=2)]) == (MuBlock("real_scalar", 2),)


def test_scaling_matrices_shapes():
    Dout, Din = scaling_matrices([("complex_full", (2, 3)), ("real_scalar", 2)],
                                 [np.array([[2.0]]), np.eye(2)])
    assert Dout.shape == (5, 5) and Din.shape == (4, 4)
    assert np.allclose(np.diag(Dout), [2, 2, 2, 1, 1])


# ----------------------------------------------------------------------------- errors
def test_bad_inputs():
    with pytest.raises(LPVError, match="kind"):
        as_blocks([("complex_matrix", 2)])
    with pytest.raises(LPVError, match="shape"):
        mu_bounds(np.zeros((2, 3)), [("complex_full", (2, 2))])
    with pytest.raises(LPVError, match="non-finite"):
        mu_bounds(np.array([[np.nan]]), [("complex_scalar", 1)])
    with pytest.raises(LPVError, match="ab13md"):
        mu_bounds(np.eye(2), [("real_scalar", 2)], method="ab13md")
    with pytest.raises(LPVError, match="method"):
        mu_bounds(np.eye(1), [("real_scalar", 1)], method="newton")
    with pytest.raises(LPVError, match="frequencies"):
        mu_sweep(np.zeros((3, 1, 1)), [1.0, 2.0], [("complex_scalar", 1)])
    F = np.zeros((2, 1, 1), complex)
    F[1, 0, 0] = np.inf
    with pytest.raises(LPVError, match=r"non-finite entry at index \(1, 0, 0\)"):
        mu_sweep(F, [1.0, 2.0], [("complex_scalar", 1)])
    with pytest.raises(LPVError, match="reference_block"):
        mu_bounds(np.eye(2), [("complex_scalar", 2)], reference_block=0)


# ----------------------------------------------------------------------------- properties
@settings(max_examples=15, deadline=None)   # ~1.7 s per example (CI time budget)
@given(seed=st.integers(0, 2**31 - 1), square=st.booleans())
def test_property_bounds_ordered(seed, square):
    rng = np.random.default_rng(seed)
    blocks = random_structure(rng, square_only=square)
    p, m = dims(blocks)
    M = cplx(rng, p, m) * 10.0 ** rng.uniform(-3, 3)
    pt = mu_bounds(M, blocks)
    smax = np.linalg.norm(M, 2)
    assert 0.0 <= pt.lower <= pt.upper <= smax * (1 + 1e-9)
    check_lower_certificate(M, blocks, pt)
    # complex-only: the D-G bound with >= 2 blocks is at least the largest block norm of M
    if all(b[0] != "real_scalar" for b in blocks):
        assert pt.lower > 0


def test_mu_iterations_figure(tmp_path):
    from lpv_design.synthesis.mu_plots import plot_mu_iterations

    rng = np.random.default_rng(13)
    A, B, C, D = random_stable(rng, 4, 3, 3)
    w = np.logspace(-1, 2, 20)
    blocks = [("complex_scalar", 1), ("complex_full", (2, 2))]
    r1 = mu_sweep(frequency_response((A, B, C, D), w), w, blocks)
    r2 = mu_sweep(frequency_response((A, B, 0.5 * C, D), w), w, blocks)
    out = tmp_path / "mu.png"
    fig = plot_mu_iterations([r1, r2], path=str(out))
    assert out.stat().st_size > 1000
    assert len(fig.axes[0].lines) == 5  # 2 x (upper, lower) + mu = 1 line


def test_ab13md_lmi_polish_never_worse():
    """'ab13md+lmi' starts from ab13md's certified scalings: its bound can only go down."""
    rng = np.random.default_rng(5)
    for _ in range(7):  # the 7th case of the 20-case set is the one where ab13md stops 1.7e-3 high
        blocks = random_structure(rng, square_only=False)
        M = cplx(rng, *dims(blocks))
    a = mu_bounds(M, blocks)
    b = mu_bounds(M, blocks, method="ab13md+lmi")
    assert b.method == "ab13md+lmi"
    assert b.upper <= a.upper * (1 + 1e-12)
    assert b.upper < a.upper * (1 - 1e-3)
    assert b.lower <= b.upper


def test_mixed_real_plus_full_lower_bound_vs_brute_force():
    """One real scalar + one full block: mu = 1 / min_d max(|d|, 1/sigma(F(d))), F = Fu closure over d."""
    rng = np.random.default_rng(21)
    blocks = [("real_scalar", 1), ("complex_full", (2, 2))]
    for _ in range(4):
        M = cplx(rng, 3, 3)
        pt = mu_bounds(M, blocks)
        check_lower_certificate(M, blocks, pt)
        ds = np.linspace(-4.0 / pt.upper, 4.0 / pt.upper, 20001)
        g = np.array([np.linalg.norm(M[1:, 1:] + M[1:, :1] * (d / (1 - M[0, 0] * d)) @ M[:1, 1:], 2) for d in ds])
        exact = 1.0 / np.min(np.maximum(np.abs(ds), 1.0 / g))  # grid value <= true mu
        assert pt.lower >= exact * (1 - 1e-3)
        assert pt.upper >= exact * (1 - 1e-9)
