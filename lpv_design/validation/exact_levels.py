"""Exact validation levels, vectorised over frequencies: the full complex block (pencil
eigenvalues, with an explicit witness) and one real scalar outside any loop (closed form).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from lpv_design.validation.forms import full_block, gram

__all__ = ["pencil_level", "GammaResult", "gamma_full_block", "real_scalar_closed_form",
           "gamma_real_scalar"]


# ---------------------------------------------------------------------------
# full block: exact, vectorised over frequencies
# ---------------------------------------------------------------------------
def pencil_level(A, B, rtol=1e-12):
    """sup{g >= 0 : A - g B > 0} for stacks of Hermitian A, B (B >= 0).

    Returns ``(level, x)``: ``x`` spans the direction where ``A - level B``
    becomes singular. Where ``A`` is not positive definite the level is
    replaced by ``lambda_min(A)/trace(A) - 1 < 0`` (no certificate; the
    continuation keeps the function quasi-concave in the multiplier, so the
    golden-section search is not misled by a flat region). Computed after a
    diagonal (Jacobi) congruence, which leaves the level unchanged.
    """
    d = np.sqrt(np.maximum(np.real(np.diagonal(A, axis1=1, axis2=2)), 1e-300))
    T = 1.0 / d
    As = A * T[:, :, None] * T[:, None, :]
    Bs = B * T[:, :, None] * T[:, None, :]
    lam, V = np.linalg.eigh(As)
    ok = lam[:, 0] > rtol * np.maximum(np.abs(lam[:, -1]), 1e-300)
    lamc = np.where(ok[:, None], lam, 1.0)
    isq = (V / np.sqrt(lamc)[:, None, :]) @ np.conj(np.swapaxes(V, 1, 2))
    C = isq @ Bs @ isq
    mu, W = np.linalg.eigh(C)
    top = mu[:, -1]
    g = np.where(top > 0, 1.0 / np.where(top > 0, top, 1.0), np.inf)
    trace = np.sum(lam, axis=1)
    g = np.where(ok, g, lam[:, 0] / np.where(trace > 0, trace, 1.0) - 1.0)
    x = (isq @ W[:, :, -1:])[:, :, 0] * T
    return g, x


@dataclass(frozen=True)
class GammaResult:
    """Validation levels per frequency.

    Attributes
    ----------
    omega : ndarray (nf,)
        Frequencies [rad/s].
    gamma : ndarray (nf,)
        Certified lower bound: for every ``g < gamma`` the S-procedure
        certificate proves no admissible ``(Delta, w)`` explains the data.
    gamma_upper : ndarray (nf,)
        Level of an explicit witness ``(Delta, w)`` that reproduces the data
        (``inf`` when none was found).
    method : str
    solve_time_s : float
    witness_delta : list of ndarray
        Per frequency the witness ``Delta_n`` (normalised by the weights).
    """

    omega: np.ndarray
    gamma: np.ndarray
    gamma_upper: np.ndarray
    method: str
    solve_time_s: float
    witness_delta: tuple = ()
    n_solves: int = 0
    n_failed: int = 0

    @property
    def gap(self):
        """``gamma_upper - gamma`` per frequency (0 means the bound is exact)."""
        return self.gamma_upper - self.gamma


def _witness_level(forms, x, structure=None, deltas=True):
    """Level of the explicit witness ``x = [xi; t]`` (rescaled to t = 1).

    Returns ``(level, deltas)``; ``deltas`` (the ``Delta_n`` matrices) is
    ``None`` when not requested.
    """
    nf = x.shape[0]
    t = x[:, -1]
    good = np.abs(t) > 1e-12 * np.linalg.norm(x, axis=1)
    x = x / np.where(good, t, 1.0)[:, None]
    xi = np.einsum("fij,fj->fi", forms.Lxi, x)
    eta = np.einsum("fij,fj->fi", forms.Leta, x)
    w = np.einsum("fij,fj->fi", forms.Lw, x)
    structure = forms.structure if structure is None else structure
    level = np.linalg.norm(w, axis=1)
    i0 = j0 = 0
    blocks = []
    for b in structure:
        sx, se = slice(i0, i0 + b.n_xi), slice(j0, j0 + b.n_eta)
        i0, j0 = i0 + b.n_xi, j0 + b.n_eta
        nx = np.linalg.norm(xi[:, sx], axis=1)
        ne = np.linalg.norm(eta[:, se], axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            r = np.where(nx <= 1e-300, 0.0, nx / ne)
        level = np.maximum(level, r)
        blocks.append((sx, se))
    level = np.where(good, level, np.inf)
    if not deltas:
        return level, None
    out = []
    for f in range(nf):
        d = np.zeros((xi.shape[1], eta.shape[1]), complex)
        for sx, se in blocks:
            ne2 = np.vdot(eta[f, se], eta[f, se]).real
            if ne2 > 0:
                d[sx, se] = np.outer(xi[f, sx], np.conj(eta[f, se])) / ne2
        out.append(d)
    return level, tuple(out)


def _best_witness(forms, x0, others, gamma):
    """Smallest explicit full-block witness level among ``x0`` and combinations.

    At an optimum where both constraints are active the singular direction
    of the pencil jumps (a kink of the level in the multiplier): the
    eigenvector on either side satisfies one constraint only, and the exact
    witness is a combination. Where the one-sided eigenvectors leave a gap
    above ``gamma``, the combinations ``xa + c xb`` are tried on a grid of
    complex ``c``; every candidate is an explicit ``(Delta, w)`` reproducing
    the data, so the smallest level is a valid upper bound.
    """
    structure = full_block(forms.structure)
    best, _ = _witness_level(forms, x0, structure, deltas=False)
    xbest = x0.copy()
    xa, xb = others

    def consider(x, idx):
        sub = forms.subset(idx)
        lev, _ = _witness_level(sub, x, structure, deltas=False)
        upd = lev < best[idx]
        best[idx[upd]] = lev[upd]
        xbest[idx[upd]] = x[upd]

    every = np.arange(best.size)
    consider(xa, every)
    consider(xb, every)
    idx = np.where(best > gamma * (1 + 1e-6))[0]
    if idx.size:
        for rho in np.logspace(-3, 3, 13):
            for th in np.linspace(0, 2 * np.pi, 8, endpoint=False):
                consider(xa[idx] + rho * np.exp(1j * th) * xb[idx], idx)
    return best, xbest


def _polish_witness(forms, f, x, target):
    """Nelder-Mead on ``xi`` from the witness ``x`` (frequency ``f``), full block.

    Used where the eigenvector witness is inaccurate: with a tiny noise
    bound the noise constraint needs ``xi`` to a relative accuracy the
    eigenvector of the badly scaled pencil does not carry. The level is
    computed directly from the affine maps, so every candidate is exact.
    """
    from scipy.optimize import minimize

    x = x / x[-1]
    xi0 = x[:-1]
    n = xi0.size
    scale = max(np.linalg.norm(xi0), 1e-300)
    Lx, Le, Lw = forms.Lxi[f], forms.Leta[f], forms.Lw[f]

    def cand(p):
        return np.concatenate([xi0 + scale * (p[:n] + 1j * p[n:]), [1.0]])

    def level(p):
        v = cand(p)
        xi, eta, w = Lx @ v, Le @ v, Lw @ v
        ne = np.linalg.norm(eta)
        nx = np.linalg.norm(xi)
        r = 0.0 if nx == 0 else (nx / ne if ne > 0 else np.inf)
        return max(r, np.linalg.norm(w))

    p = np.zeros(2 * n)
    best = level(p)
    step = 1e-3
    for _ in range(6):
        res = minimize(level, p, method="Nelder-Mead",
                       options={"xatol": 1e-15, "fatol": 1e-16 * best, "maxiter": 400,
                                "initial_simplex": np.vstack([p] + [p + step * e for e in
                                                                    np.eye(2 * n)])})
        if res.fun < best:
            best, p = float(res.fun), res.x
        if best <= target * (1 + 1e-7):
            break
        step *= 1e-2
    return best, cand(p)


def gamma_full_block(forms, iters=80):
    """Exact full-block validation level at every frequency (vectorised).

    ``gamma^2 = max_{s in (0,1)} sup{g : s(Xi - g H) + (1-s)(W - g E) > 0}``
    by golden-section search on ``logit(s)`` (the inner level is a
    generalised eigenvalue, the outer function is quasi-concave); the
    eigenvector at the optimum is the explicit witness.

    Each constraint is first scaled by its own size (the uncertainty pair by
    ``sqrt(tr Xi tr H)``, the noise pair by ``sqrt(tr W tr E)``): a positive
    scaling of a constraint leaves the certificate set unchanged but centres
    the optimal multiplier. Where the optimum still lies at an end of the
    bracket (extreme noise / uncertainty ratios), the bracket is moved
    outward and the search repeated until the optimum is interior or the
    multiplier reaches ``logit(s) = +-700`` (one constraint alone).

    Parameters
    ----------
    forms : Forms
        From :func:`build_forms`.
    iters : int
        Golden-section iterations per bracket (a bracket of width 60 shrinks
        by 0.618 each).

    Returns
    -------
    GammaResult
    """
    from scipy.special import expit

    t0 = time.perf_counter()
    Xi = gram(forms.Lxi)
    H = gram(forms.Leta)
    W = gram(forms.Lw)
    nf, m = Xi.shape[0], forms.m
    tr = [np.real(np.trace(X, axis1=1, axis2=2)) for X in (Xi, H, W)]
    a = np.sqrt(np.maximum(tr[0], 1e-300) * np.maximum(tr[1], 1e-300))[:, None, None]
    b = np.sqrt(np.maximum(tr[2], 1e-300))[:, None, None]          # tr E = 1
    Xi, H = Xi / a, H / a
    W = W / b
    E = np.zeros((nf, m, m))
    E[:, -1, -1] = 1.0
    E = E / b

    def level(r, idx):
        s = expit(r)[:, None, None]
        return pencil_level(s * Xi[idx] + (1 - s) * W[idx], s * H[idx] + (1 - s) * E[idx])

    def search(lo, hi, idx):
        phi = (math.sqrt(5) - 1) / 2
        xa = hi - phi * (hi - lo)
        xb = lo + phi * (hi - lo)
        fa, _ = level(xa, idx)
        fb, _ = level(xb, idx)
        for _ in range(iters):
            left = fa >= fb           # maximum in [lo, xb]
            hi = np.where(left, xb, hi)
            lo = np.where(left, lo, xa)
            na = hi - phi * (hi - lo)
            nb = lo + phi * (hi - lo)
            fn, _ = level(np.where(left, na, nb), idx)
            xa, xb, fa, fb = (np.where(left, na, xb), np.where(left, xa, nb),
                              np.where(left, fn, fb), np.where(left, fa, fn))
        return np.where(fa >= fb, xa, xb)

    limit = 700.0
    every = np.arange(nf)
    r_best = search(np.full(nf, -30.0), np.full(nf, 30.0), every)
    # optimum at an end of the bracket: scan outward on a geometric grid (the level is
    # quasi-concave in the multiplier), then search again between the neighbours of the
    # best grid point
    edge = np.abs(r_best) > 29.0
    if edge.any():
        idx = every[edge]
        sign = np.sign(r_best[idx])
        offs = np.concatenate([[0.0], 2.0 ** np.arange(0, 10)])
        pts = np.clip(r_best[idx][:, None] + sign[:, None] * offs[None, :], -limit, limit)
        vals = np.stack([level(pts[:, j], idx)[0] for j in range(offs.size)], axis=1)
        k = np.argmax(vals, axis=1)
        rows = np.arange(idx.size)
        a = pts[rows, np.maximum(k - 1, 0)]
        b = np.where(k + 1 < offs.size, pts[rows, np.minimum(k + 1, offs.size - 1)],
                     sign * limit)
        r_best[idx] = search(np.minimum(a, b), np.maximum(a, b), idx)
    best_g = np.full(nf, -np.inf)
    best_x = np.zeros((nf, m), complex)
    # the end points (one multiplier only) as candidates too
    for r in (r_best, np.full(nf, -limit), np.full(nf, limit)):
        g, x = level(r, every)
        upd = g > best_g
        best_g = np.where(upd, g, best_g)
        best_x = np.where(upd[:, None], x, best_x)
    gamma = np.sqrt(np.maximum(best_g, 0.0))
    upper, xw = _best_witness(forms, best_x, [level(r_best + h, every)[1]
                                              for h in (-1e-3, 1e-3)], gamma)
    for f in np.where(upper > gamma * (1 + 1e-6))[0]:
        lev, x = _polish_witness(forms, f, xw[f], gamma[f])
        if lev < upper[f]:
            upper[f], xw[f] = lev, x
    upper, deltas = _witness_level(forms, xw, full_block(forms.structure))
    return GammaResult(np.asarray([]), gamma, np.maximum(upper, gamma), "full-block-eig",
                       time.perf_counter() - t0, deltas)


# ---------------------------------------------------------------------------
# one real scalar block outside any loop: exact closed form
# ---------------------------------------------------------------------------
def real_scalar_closed_form(forms):
    """True when the structure is one real scalar channel with ``M11 = 0``.

    That is a real parameter outside any feedback loop of the model (e.g.
    an input-multiplicative effectiveness ``G (1 + delta)``); the real
    level then has the closed form of :func:`gamma_real_scalar`.
    """
    st = forms.structure
    return (len(st) == 1 and st[0].kind == "real_scalar" and st[0].n_xi == 1
            and bool(np.all(forms.Leta[:, 0, 0] == 0)))


def gamma_real_scalar(forms):
    """Exact level for one real scalar block outside any loop (vectorised).

    With ``M11 = 0`` the block sees ``eta = b`` (data only), so ``xi = d b``
    with a *real* normalised ``d`` and the normalised noise is the affine
    ``w(d) = eps + c d``. The level is

        gamma = min_{d real} max(|d|, ||eps + c d||),

    a one-dimensional convex problem: its minimum lies at ``d = 0``, at the
    least-squares point ``d = -Re(c^H eps)/||c||^2`` or where the two terms
    cross (roots of ``(||c||^2 - 1) d^2 + 2 Re(c^H eps) d + ||eps||^2``);
    all candidates are evaluated. Certified and attained: ``gamma_upper ==
    gamma`` and ``d`` is the witness.

    Parameters
    ----------
    forms : Forms
        With :func:`real_scalar_closed_form` true.

    Returns
    -------
    GammaResult
    """
    t0 = time.perf_counter()
    if not real_scalar_closed_form(forms):
        raise ValueError("gamma_real_scalar needs one real scalar block with M11 = 0")
    b = forms.Leta[:, 0, 1]                                 # eta (nf,)
    c = forms.Lw[:, :, 0] * b[:, None]                      # (nf, ny)
    eps = forms.Lw[:, :, 1]
    cc = np.sum(np.abs(c) ** 2, axis=1)
    ce = np.real(np.sum(np.conj(c) * eps, axis=1))
    ee = np.sum(np.abs(eps) ** 2, axis=1)
    cands = [np.zeros_like(cc), np.where(cc > 0, -ce / np.where(cc > 0, cc, 1.0), 0.0)]
    a2 = cc - 1.0
    disc = ce ** 2 - a2 * ee
    sq = np.sqrt(np.maximum(disc, 0.0))
    lin = np.abs(a2) < 1e-14
    for sgn in (1.0, -1.0):
        with np.errstate(divide="ignore", invalid="ignore"):
            r = np.where(lin, np.where(ce != 0, -ee / (2 * np.where(ce != 0, ce, 1.0)), 0.0),
                         (-ce + sgn * sq) / np.where(lin, 1.0, a2))
        cands.append(np.where(disc >= 0, r, 0.0))
    D = np.stack(cands, axis=1)                             # (nf, 6)
    wn = np.linalg.norm(eps[:, None, :] + c[:, None, :] * D[:, :, None], axis=2)
    val = np.maximum(np.abs(D), wn)
    k = np.argmin(val, axis=1)
    rows = np.arange(D.shape[0])
    gamma = val[rows, k]
    d = D[rows, k]
    deltas = tuple(np.array([[complex(x)]]) for x in d)
    return GammaResult(np.asarray([]), gamma, gamma.copy(), "real-scalar-exact",
                       time.perf_counter() - t0, deltas)
