"""S-procedure certificates of the validation level by SDP (CVXPY + Clarabel): the
full-block reference and the structured test (D/G multipliers), bisected per frequency.
"""

from __future__ import annotations

import math
import time

import numpy as np

from lpv_design.errors import SynthesisError
from lpv_design.validation.exact_levels import GammaResult
from lpv_design.validation.forms import gram
from lpv_design.validation.witnesses import structured_witness

__all__ = ["ValidationSolverError", "gamma_sdp"]


class ValidationSolverError(SynthesisError):
    """An SDP of the validation test failed (status named in the message)."""


class _ClarabelStopped(ValidationSolverError):
    """Clarabel stopped without a status (the certificate restarts once, then counts it)."""


# ---------------------------------------------------------------------------
# SDP (CVXPY) certificates: full block reference and structured test
# ---------------------------------------------------------------------------
def _herm_basis(r):
    out = []
    for i in range(r):
        e = np.zeros((r, r), complex)
        e[i, i] = 1
        out.append(e)
    for i in range(r):
        for j in range(i + 1, r):
            e = np.zeros((r, r), complex)
            e[i, j] = e[j, i] = 1
            out.append(e)
            e = np.zeros((r, r), complex)
            e[i, j], e[j, i] = 1j, -1j
            out.append(e)
    return out


def _embed(P):
    """Real symmetric embedding of Hermitian P (..., m, m) -> (..., 2m, 2m)."""
    re, im = P.real, P.imag
    top = np.concatenate([re, -im], axis=-1)
    bot = np.concatenate([im, re], axis=-1)
    out = np.concatenate([top, bot], axis=-2)
    return 0.5 * (out + np.swapaxes(out, -1, -2))


def _terms(forms, structure):
    """Multiplier terms: list of (kind, block index, Pxi-part, Peta-part) per frequency.

    Returns a list of dicts with arrays ``P0`` (nf, m, m) and ``P1`` (nf, m, m):
    the term's form is ``P0 - g P1``; ``sign`` is ``"pos"`` (multiplier >= 0,
    possibly through a block LMI) or ``"free"``; ``group`` ties D-scale
    entries of one block (for the D >= 0 constraint).
    """
    terms = []
    i0 = j0 = 0
    for k, b in enumerate(structure):
        Lx = forms.Lxi[:, i0:i0 + b.n_xi, :]
        Le = forms.Leta[:, j0:j0 + b.n_eta, :]
        i0, j0 = i0 + b.n_xi, j0 + b.n_eta
        if b.kind == "complex_full" or b.n_xi == 1:
            terms.append(dict(P0=gram(Lx), P1=gram(Le), sign="pos", group=None, basis=None))
        else:
            for a, Bm in enumerate(_herm_basis(b.n_xi)):
                LxH = np.conj(np.swapaxes(Lx, 1, 2))
                LeH = np.conj(np.swapaxes(Le, 1, 2))
                terms.append(dict(P0=LxH @ Bm @ Lx, P1=LeH @ Bm @ Le, sign="D", group=k,
                                  basis=Bm))
        if b.kind == "real_scalar":
            basis = [np.ones((1, 1), complex)] if b.n_xi == 1 else _herm_basis(b.n_xi)
            for Bm in basis:
                LxH = np.conj(np.swapaxes(Lx, 1, 2))
                LeH = np.conj(np.swapaxes(Le, 1, 2))
                G = 1j * (LeH @ Bm @ Lx - LxH @ Bm @ Le)
                terms.append(dict(P0=G, P1=np.zeros_like(G), sign="free", group=None, basis=None))
    W = gram(forms.Lw)
    m = forms.m
    E = np.zeros((m, m))
    E[-1, -1] = 1.0
    terms.append(dict(P0=W, P1=np.broadcast_to(E, W.shape).astype(complex), sign="pos",
                      group=None, basis=None))
    return terms


class _CertificateSDP:
    """CVXPY problem ``max t : sum_a x_a P_a(g) >= t I`` (normalised multipliers).

    Built once with parameters and re-solved per frequency / level (or
    rebuilt each time when ``reuse=False``, the naive baseline). The
    certificate exists iff ``t* > margin`` (strictly positive definite
    combination, as in the eigenvalue path). Multipliers of the inequality
    constraints (and the traces of the D-scales) sum to one; the free
    G-scale multipliers are boxed by ``G_BOX``.
    """

    G_BOX = 1e3
    MARGIN = 1e-9

    def __init__(self, terms, m, reuse=True):
        import cvxpy as cp

        self.cp = cp
        self.terms = terms
        self.m = m
        self.reuse = reuse
        self.n_solves = 0
        self.n_inaccurate = 0
        self.n_failed = 0
        self._scale = {}
        if reuse:
            self._build()

    def _build(self):
        cp = self.cp
        n2 = 2 * self.m
        T = len(self.terms)
        self.x = cp.Variable(T)
        self.t = cp.Variable()
        self.params = [cp.Parameter((n2, n2), symmetric=True) for _ in range(T)]
        S = sum(self.x[a] * self.params[a] for a in range(T)) - self.t * np.eye(n2)
        cons = [0.5 * (S + S.T) >> 0]
        groups = {}
        norm = []
        for a, t in enumerate(self.terms):
            if t["sign"] == "pos":
                cons.append(self.x[a] >= 0)
                norm.append(self.x[a])
            elif t["sign"] == "D":
                groups.setdefault(t["group"], []).append(a)
                if np.allclose(t["basis"], np.diag(np.diag(t["basis"]))):
                    norm.append(self.x[a])       # diagonal basis element: trace part
            else:
                cons.append(cp.abs(self.x[a]) <= self.G_BOX)
        for idx in groups.values():
            Dm = sum(self.x[a] * _embed(self.terms[a]["basis"]) for a in idx)
            cons.append(0.5 * (Dm + Dm.T) >> 0)
        cons.append(sum(norm) == 1)
        self.prob = cp.Problem(cp.Maximize(self.t), cons)

    def margin(self, f, g, passes=4):
        """Optimal ``t*`` at frequency index f and level g (= gamma^2).

        The certificate cone is invariant under a diagonal congruence of the
        coordinates and a positive rescaling of each multiplier, but the
        margin ``t`` is not: after each solve both scalings are updated from
        the solution's multipliers and the problem is re-solved (up to
        ``passes`` times) until the margin is clearly signed. A positive
        margin at any pass is a valid certificate.
        """
        # here, not at the top: cvxpy (0.7 s to import) loads only when an SDP is built
        from lpv_design.sdp import SOLVED, solve_clarabel

        cp = self.cp
        raw = [t["P0"][f] - g * t["P1"][f] for t in self.terms]
        w, d = self._scale.get(f, (None, None))
        if w is None:
            w = np.array([1.0 / max(np.linalg.norm(P), 1e-300) for P in raw])
        best = -np.inf
        retried = False
        for _ in range(passes + 1):
            if d is None:
                dsum = np.sum([wa * np.abs(np.diag(P)) for wa, P in zip(w, raw)], axis=0)
                d = 1.0 / np.sqrt(np.maximum(dsum, 1e-300 + 1e-12 * dsum.max()))
            mats = [_embed(wa * P * d[:, None] * d[None, :]) for wa, P in zip(w, raw)]
            if not self.reuse:
                self._build()
            for p, v in zip(self.params, mats):
                p.value = v
            what = f"certificate SDP at frequency index {f}, gamma^2={g:.6g}"
            try:
                # an "optimal_inaccurate" status is counted below
                st = solve_clarabel(self.prob, what, error=_ClarabelStopped)
            except _ClarabelStopped:
                # CLARABEL stops with "insufficient progress" on nearly degenerate
                # instances (close to the level): restart once from the norm
                # scaling; a second failure counts as "no certificate", which
                # keeps the bisection result a proven lower bound (counted in
                # n_failed and reported).
                self.n_failed += 1
                if retried:
                    break
                retried = True
                w = np.array([1.0 / max(np.linalg.norm(P), 1e-300) for P in raw])
                d = None
                continue
            self.n_solves += 1
            if st not in SOLVED:
                raise ValidationSolverError(f"{what}: solver CLARABEL returned status {st!r}")
            self.n_inaccurate += st == cp.OPTIMAL_INACCURATE
            t = float(self.t.value)
            best = max(best, t)
            if abs(t) > 1e-6 or best > self.MARGIN:
                break
            x = np.abs(np.asarray(self.x.value, float))
            x = np.maximum(x, 1e-9 * x.max())
            w = w * x
            w = w / w.max()
            d = None
        self._scale[f] = (w, None)
        return best

    def certified(self, f, g):
        """True iff the S-procedure certificate exists (margin > MARGIN)."""
        return self.margin(f, g) > self.MARGIN


def _bisect(cert, f, lo, hi, rtol):
    """Largest certified g in [lo, hi] (lo certified or 0, hi not certified)."""
    if hi <= lo:
        return lo
    if lo <= 0:
        lo = 0.0
        if not cert.certified(f, hi * 1e-12):
            return 0.0
        lo = hi * 1e-12
    while hi - lo > rtol * hi:
        mid = math.sqrt(lo * hi) if lo > 0 else 0.5 * hi
        if cert.certified(f, mid):
            lo = mid
        else:
            hi = mid
    return lo


def gamma_sdp(forms, structure=None, rtol=1e-4, reuse=True, lower=None, upper=None,
              witness=True, bar=None):
    """Validation level by S-procedure SDPs (CVXPY + CLARABEL), frequency by frequency.

    Parameters
    ----------
    forms : Forms
    structure : tuple of BlockSpec, optional
        Multiplier structure; default the model's blocks (structured test).
        Pass ``full_block(forms.structure)`` for the full-block SDP.
    rtol : float
        Relative bisection tolerance on ``gamma^2``.
    reuse : bool
        Build the CVXPY problem once (parameters) and re-solve; ``False``
        rebuilds it for every solve (the naive baseline).
    lower, upper : ndarray (nf,), optional
        Known bracket of ``gamma`` (e.g. the full-block level and a witness).
    witness : bool
        Search an explicit structured witness (upper bound).
    bar : tqdm, optional
        A progress bar (:func:`lpv_design.progress.progress_bar`) advanced by one per
        frequency bisected.

    Returns
    -------
    GammaResult
        ``gamma`` is the certified level (lower bound; exact for a single
        full block), ``gamma_upper`` the witness level.
    """
    t0 = time.perf_counter()
    structure = forms.structure if structure is None else tuple(structure)
    if sum(b.n_xi for b in structure) != forms.Lxi.shape[1]:
        raise ValueError("structure does not match the number of uncertainty channels")
    nf = forms.Lxi.shape[0]
    deltas = ()
    if upper is not None:
        up = np.asarray(upper, float).copy()
    elif witness:
        # explicit witness from the projected full-block witness and zero (no random
        # starts): a tight upper bracket for the bisection
        up, deltas = structured_witness(forms, structure, n_starts=0)
    else:
        up = np.full(nf, np.inf)
    if lower is None:
        lower = np.zeros(nf)
    terms = _terms(forms, structure)
    cert = _CertificateSDP(terms, forms.m, reuse=reuse)
    gam = np.zeros(nf)
    for f in range(nf):
        hi = float(up[f]) ** 2 * (1 + 10 * rtol) if np.isfinite(up[f]) else None
        if hi is None:
            hi = max(float(lower[f]) ** 2, 1.0) * 4.0
            while cert.certified(f, hi):
                hi *= 4.0
                if hi > 1e12:
                    raise ValidationSolverError(f"frequency index {f}: certificate exists up to "
                                                f"gamma^2 = {hi:.3g}; data inconsistent with any level")
        lo = float(lower[f]) ** 2 * (1 - 10 * rtol)
        gam[f] = math.sqrt(_bisect(cert, f, lo, hi, rtol))
        if bar is not None:
            bar.update(1)
    if witness:
        # random restarts only where the witness is not yet at the certified level
        open_ = np.where(up > gam * (1 + 1e-3))[0]
        if open_.size:
            sub = forms.subset(open_)
            wl, dl = structured_witness(sub, structure, n_starts=2, target=gam[open_], seed=1)
            deltas = list(deltas)
            for j, f in enumerate(open_):
                if wl[j] < up[f]:
                    up[f] = wl[j]
                    deltas[f] = dl[j]
            deltas = tuple(deltas)
    name = "full-block-sdp" if (len(structure) == 1 and structure[0].kind == "complex_full") \
        else "structured-sdp"
    return GammaResult(np.asarray([]), gam, np.maximum(up, gam), name,
                       time.perf_counter() - t0, deltas, cert.n_solves, cert.n_failed)
