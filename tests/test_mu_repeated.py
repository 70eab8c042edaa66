"""μ with repeated real scalars (lpv_design/synthesis/mu_repeated.py) and the D-K-D on them."""

import numpy as np
import pytest

from lpv_design.errors import SynthesisError
from lpv_design.lft import Block, LFTSystem
from lpv_design.synthesis.dfit import fit_scaling
from lpv_design.synthesis.dkd import analysis_blocks, dkd, mu_on_grid, scale_plant
from lpv_design.synthesis.mu import frequency_response, mu_bounds
from lpv_design.synthesis.mu_repeated import (has_repeated_real, sampled_lower_bound,
                                              split_repeated_real)
from lpv_design.synthesis.plant import GeneralizedPlant, open_uncertainty
from test_dkd import _static_controller

W = np.logspace(-2, 3, 30)


def repeated_plant(wu=0.5):
    """2-state scheduled plant with a repeated real parameter ``p`` (δ I_2) and input
    multiplicative complex uncertainty ``unc``.

    x' = A x + B_th w_th + B_p w_p + (u + w_D) terms + d terms (coupled, see the matrices;
    a decoupled version makes SLICOT ab13md loop forever on the split real channels),
    w_p = p z_p with z_p = [x1 + 0.2 x2, 0.3 x1 + x2];  z_D = wu u ;  e = [x2, 0.2 u] ;
    y = x2 + 0.1 n
    channels: inputs [w_th, w_p1, w_p2, w_D, d, n, u], outputs [z_th, z_p1, z_p2, z_D, e1, e2, y]
    """
    A = [[-1.0, 0.3], [1.0, -2.0]]
    B = [[0.8, -0.3, 0.1, 1.0, 1.0, 0.0, 1.0], [0.0, 0.2, -0.3, 0.3, 0.2, 0.0, 0.5]]
    C = [[1, 0], [1, 0.2], [0.3, 1], [0, 0], [0, 1], [0, 0], [0, 1]]
    D = np.zeros((7, 7))
    D[3, 6] = wu
    D[5, 6] = 0.2
    D[6, 5] = 0.1
    blocks = (Block.scheduling("th", 0.0, 1.0), Block.uncertainty("p", "real_scalar", 2),
              Block.uncertainty("unc", "complex_scalar", 1))
    lft = LFTSystem(A, B, np.array(C, float), D, blocks, ["d", "n", "u"], ["e1", "e2", "y"])
    return GeneralizedPlant(lft, ["d", "n"], ["u"], ["e1", "e2"], ["y"])


def _brute_mu(M, r):
    """μ of M for {δ I_r real, c complex 1x1 (last)} by a fine scan over δ: the smallest
    max(|δ|, |c|) with det(I - M diag(δ I, c)) = 0, where c = 1 / Fu(M, δ)."""
    M11, M12, M21, M22 = M[:r, :r], M[:r, r:], M[r:, :r], M[r:, r:]
    d = np.linspace(-20.0, 20.0, 400001)
    Q = np.eye(r)[None] - d[:, None, None] * M11[None]
    sing = np.abs(np.linalg.det(Q)) < 1e-14
    Q[sing] = np.eye(r)
    mc = M22[0, 0] + (M21[None] @ np.linalg.solve(Q, d[:, None, None] * M12[None]))[:, 0, 0]
    with np.errstate(divide="ignore"):
        norm = np.maximum(np.abs(d), 1.0 / np.abs(mc))
    norm[sing] = np.abs(d[sing])
    return 1.0 / norm.min()


def test_split_repeated_real():
    blocks = [("real_scalar", 3), ("complex_scalar", 1), ("real_scalar", 1),
              ("complex_full", (2, 1))]
    split, owner = split_repeated_real(blocks)
    assert [(b.kind, b.n_in, b.n_out) for b in split] == (
        [("real_scalar", 1, 1)] * 3 + [("complex_scalar", 1, 1), ("real_scalar", 1, 1),
                                       ("complex_full", 2, 1)])
    assert owner == (0, 0, 0, 1, 2, 3)
    assert has_repeated_real(blocks) and not has_repeated_real(split)


@pytest.mark.parametrize("seed", [1, 3])
def test_bounds_bracket_brute_force(seed):
    """sampled lower <= brute-force μ <= repeated-structure LMI upper <= split (ab13md) upper."""
    rng = np.random.default_rng(seed)
    M = rng.normal(size=(3, 3)) + 1j * rng.normal(size=(3, 3))
    blocks = [("real_scalar", 2), ("complex_scalar", 1)]
    mu = _brute_mu(M, 2)
    up_lmi = mu_bounds(M, blocks, method="lmi", lower=False).upper
    up_split = mu_bounds(M, split_repeated_real(blocks)[0], lower=False).upper
    lo, arg = sampled_lower_bound(M, blocks, up_split, n_random=0, n_t=200)
    assert lo <= mu * (1 + 1e-4)
    assert mu <= up_lmi * (1 + 1e-5)
    assert up_lmi <= up_split * (1 + 1e-5)
    assert lo >= 0.9 * mu           # the scan finds the destabilising real value
    # the reported sample does destabilise: det(I - M diag(t v I, c)) = 0 with |c| = 1/lo
    t, v = arg["t"], arg["v"][0]
    Q = np.eye(2) - t * v * M[:2, :2]
    mc = (M[2:, 2:] + M[2:, :2] @ np.linalg.solve(Q, t * v * M[:2, 2:]))[0, 0]
    assert min(1.0 / t, abs(mc)) == pytest.approx(lo, rel=1e-9)


def test_sampled_lower_needs_a_complex_block():
    with pytest.raises(SynthesisError, match="no complex block"):
        sampled_lower_bound(np.eye(2), [("real_scalar", 2)], 1.0)


def test_scaled_plant_repeated_block_pointwise():
    """D = h(s) I on δ I_2: the scaled plant equals h(jω) P(jω) h(jω)^-1 on p's channels."""
    gp = repeated_plant()
    w = W[::3]
    mag = 2.0 * np.sqrt((1 + (w / 0.5) ** 2) / (1 + (w / 5.0) ** 2))
    f = fit_scaling(w, mag, order=1)
    sp = scale_plant(gp, {"p": f})
    assert sp.lft.nstates == gp.lft.nstates + 4 * 1
    for th in (-1.0, 0.4):
        P = open_uncertainty(gp.ordered()).close({"th": th}, normalised=True)
        S = open_uncertainty(sp.ordered()).close({"th": th}, normalised=True)
        FP = frequency_response((P.A, P.B, P.C, P.D), W)
        FS = frequency_response((S.A, S.B, S.C, S.D), W)
        h = np.polyval(f.num, 1j * W) / np.polyval(f.den, 1j * W)
        expect = FP.copy()
        expect[:, 0:2, :] *= h[:, None, None]      # p's output rows (z_p) times h
        expect[:, :, 0:2] /= h[:, None, None]      # p's input columns (w_p) divided by h
        assert np.abs(FS - expect).max() <= 1e-9 * max(1.0, np.abs(expect).max())


def test_mu_on_grid_repeated_real_against_lmi():
    gp = repeated_plant()
    blocks, split = analysis_blocks(gp)
    assert split and len(blocks) == 4
    g = mu_on_grid(gp, _static_controller(gp), W, points=[[0.5]])
    assert g.all_stable
    k = int(np.argmax(g.results[0].upper))
    F = g.responses[0][k]
    true_blocks = list(gp.uncertainty_blocks) + [("complex_full", (2, 2))]
    up_lmi = mu_bounds(F, true_blocks, method="lmi", lower=False).upper
    assert up_lmi <= g.results[0].upper[k] * (1 + 1e-5)
    assert g.peaks_lower[0] <= up_lmi * (1 + 1e-5)
    assert g.peaks_lower[0] >= 0.5 * g.peaks_upper[0]


@pytest.mark.slow
def test_dkd_with_repeated_real_block():
    gp = repeated_plant()
    res = dkd(gp, iterations=2, omegas=W[::2], n_grid=2, fit_order=0)
    for it in res.history:
        assert it.mu_lower <= it.mu_upper * (1 + 1e-9)
        assert it.mu_upper <= it.gamma * (1 + 1e-3)
    if len(res.history) == 2:
        assert set(res.history[1].fit_orders) == {"p", "unc"}
