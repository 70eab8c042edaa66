"""μ upper bounds: the Fan–Tits–Doyle D-G bound by SLICOT ``AB13MD`` or an LMI, certified.

Every bound is recomputed from the returned scalings (:func:`cert_beta`), so the (D, G)
that come with it certify it; the method is in :mod:`lpv_design.synthesis.mu`.
"""

from __future__ import annotations

from typing import Any, Iterable, Sequence

import numpy as np
import scipy.linalg as sla

from lpv_design.errors import LPVError, SynthesisError
from lpv_design.synthesis.mu_structures import (TINY, MuBlock, Structure, as_blocks, check_matrix,
                                                structure_of)


# --------------------------------------------------------------------------- upper bound
def cert_beta(Mp: np.ndarray, P: np.ndarray, G: np.ndarray) -> float:
    """Smallest beta with Mp^H P Mp + j(G Mp - Mp^H G) <= beta^2 P for fixed P > 0, G."""
    A = Mp.conj().T @ P @ Mp + 1j * (G @ Mp - Mp.conj().T @ G)
    A = 0.5 * (A + A.conj().T)
    Ps = 0.5 * (P + P.conj().T)
    try:
        lam = sla.eigh(A, Ps, eigvals_only=True, subset_by_index=[A.shape[0] - 1, A.shape[0] - 1])
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise SynthesisError(f"mu certificate: scaling P is not positive definite "
                             f"(min eig {np.linalg.eigvalsh(Ps).min():.3e}): {exc}") from exc
    return float(np.sqrt(max(lam[-1], 0.0)))


def certified_upper(M: Any, blocks: Iterable[Any], d: Sequence[np.ndarray], g: Sequence[np.ndarray] | None = None) -> float:
    """Upper bound certified by given scalings: smallest beta for which the D-G LMI holds.

    Parameters
    ----------
    M : (p, m) complex
    blocks : block specs
    d : per-block D_i (P_i = D_i^H D_i, normally Hermitian so P_i = D_i^2)
    g : per-block G_i or None (zero)

    Returns
    -------
    float
    """
    bl = as_blocks(blocks)
    st = structure_of(bl)
    Mp = st.pad(check_matrix(M, st))
    P = st.assemble([np.atleast_2d(np.asarray(x)).conj().T @ np.atleast_2d(np.asarray(x)) for x in d])
    G = st.assemble(g) if g is not None else np.zeros_like(P)
    for b, sl in zip(bl, st.slices()):
        if b.kind != "real_scalar" and np.any(G[sl, sl] != 0):
            raise LPVError(f"G must be zero on {b.kind} blocks")
    return cert_beta(Mp, P, G)


def upper_ab13md(Mp: np.ndarray, st: Structure, x: np.ndarray | None):
    import slycot

    if st.n == 1 and st.itype[0] == 1:
        # slycot returns 0 for a 1x1 real block regardless of Z (documented quirk): exact value here.
        z = Mp[0, 0]
        if abs(z.imag) <= 1e-13 * max(abs(z), TINY):
            return abs(z.real), np.ones(1), np.zeros(1), None, abs(z.real)
        return 0.0, np.ones(1), np.array([abs(z) ** 2 / (2.0 * z.imag)]), None, 0.0
    try:
        if x is not None:
            mub, d, g, xo = slycot.ab13md(Mp, st.nblock, st.itype, x)
        else:
            mub, d, g, xo = slycot.ab13md(Mp, st.nblock, st.itype)
    except Exception as exc:  # slycot raises SlycotArithmeticError / ValueError
        raise SynthesisError(f"ab13md failed on a {st.n}x{st.n} matrix (nblock={st.nblock.tolist()}, "
                             f"itype={st.itype.tolist()}): {exc}") from exc
    return float(mub), np.asarray(d, float), np.asarray(g, float), xo, float(mub)


class _LMI:
    """Parametrised D-G feasibility SDP for one structure (DPP: M and beta^2 are parameters)."""

    def __init__(self, st: Structure, eps: float = 1e-7, gmax: float = 1e3):
        import cvxpy as cp

        self.cp = cp
        n = st.n
        self.Mr = cp.Parameter((n, n))
        self.Mi = cp.Parameter((n, n))
        self.b2 = cp.Parameter(nonneg=True)
        self.t = cp.Variable()
        Pblk, Gblk, cons, trace_terms = [], [], [], []
        self.pvars, self.gvars = [], []
        for b, sl in zip(st.blocks, st.slices()):
            k = sl.stop - sl.start
            if b.kind == "complex_full":
                p = cp.Variable(nonneg=True)
                self.pvars.append(p)
                Pblk.append(p * np.eye(k))
                Gblk.append(np.zeros((k, k)))
                self.gvars.append(None)
                cons += [p >= eps]
                trace_terms.append(k * p)
            else:
                # Hermitian r x r as real symmetric X + antisymmetric Y (P = X + jY)
                X = cp.Variable((k, k), symmetric=True)
                Y = cp.Variable((k, k)) if k > 1 else None
                self.pvars.append((X, Y))
                re_im = _herm_embed(X, Y, k, cp)
                cons += [re_im >> eps * np.eye(2 * k)]
                trace_terms.append(cp.trace(X))
                if Y is not None:
                    cons.append(Y == -Y.T)
                Pblk.append((X, Y))
                if b.kind == "real_scalar":
                    GX = cp.Variable((k, k), symmetric=True)
                    GY = cp.Variable((k, k)) if k > 1 else None
                    if GY is not None:
                        cons.append(GY == -GY.T)
                    gem = _herm_embed(GX, GY, k, cp)
                    cons += [gem << gmax * np.eye(2 * k), gem >> -gmax * np.eye(2 * k)]
                    self.gvars.append((GX, GY))
                    Gblk.append((GX, GY))
                else:
                    self.gvars.append(None)
                    Gblk.append(np.zeros((k, k)))
        Pr, Pi = _blockdiag_reim(Pblk, cp)
        Gr, Gi = _blockdiag_reim(Gblk, cp)
        Mr, Mi = self.Mr, self.Mi
        # N = j(G M - M^H G) = j*G M + (j G M)^H ; Re/Im parts of G M:
        GMr = Gr @ Mr - Gi @ Mi
        GMi = Gr @ Mi + Gi @ Mr
        # j*(GM) = -GMi + j GMr ; N = jGM + (jGM)^H  -> Re N = -GMi - GMi^T, Im N = GMr - GMr^T
        Nr = -GMi - GMi.T
        Ni = GMr - GMr.T
        # Schur form: [[b2 P - N + t I, M^H P], [P M, P]] >= 0
        PMr = Pr @ Mr - Pi @ Mi
        PMi = Pr @ Mi + Pi @ Mr
        Tr = self.b2 * Pr - Nr + self.t * np.eye(n)
        Ti = self.b2 * Pi - Ni
        Hr = cp.bmat([[Tr, PMr.T], [PMr, Pr]])
        Hi = cp.bmat([[Ti, -PMi.T], [PMi, Pi]])
        big = cp.bmat([[Hr, -Hi], [Hi, Hr]])
        big = 0.5 * (big + big.T)
        cons.append(big >> 0)
        cons.append(sum(trace_terms) == n)
        self.prob = cp.Problem(cp.Minimize(self.t), cons)
        self.st = st

    def solve(self, Mp: np.ndarray, beta: float):
        # here, not at the top: cvxpy costs 0.7 s to import and most mu calls need no SDP
        from lpv_design.sdp import SOLVED, solve_clarabel

        self.Mr.value = Mp.real.copy()
        self.Mi.value = Mp.imag.copy()
        self.b2.value = beta * beta
        # "optimal_inaccurate" is acceptable: every solution is re-certified by cert_beta;
        # any other status is an error (the min-t problem is always feasible)
        solve_clarabel(self.prob, f"mu LMI at beta={beta:.6g}", allowed=SOLVED)
        P_parts, G_parts = [], []
        for b, pv, gv in zip(self.st.blocks, self.pvars, self.gvars):
            if b.kind == "complex_full":
                P_parts.append(np.array([[float(pv.value)]]))
                G_parts.append(np.zeros((1, 1)))
            else:
                X, Y = pv
                Pm = X.value + (1j * Y.value if Y is not None else 0)
                P_parts.append(0.5 * (Pm + np.conj(Pm).T))
                if gv is None:
                    G_parts.append(np.zeros_like(Pm))
                else:
                    GX, GY = gv
                    Gm = GX.value + (1j * GY.value if GY is not None else 0)
                    G_parts.append(0.5 * (Gm + np.conj(Gm).T))
        return float(self.t.value), P_parts, G_parts


def _herm_embed(X, Y, k, cp):
    if Y is None:
        return cp.bmat([[X, np.zeros((k, k))], [np.zeros((k, k)), X]])
    return cp.bmat([[X, -Y], [Y, X]])


def _blockdiag_reim(parts, cp):
    re, im = [], []
    for q in parts:
        if isinstance(q, tuple):
            X, Y = q
            re.append(X)
            im.append(Y if Y is not None else np.zeros(X.shape))
        elif isinstance(q, np.ndarray):
            re.append(q)
            im.append(np.zeros_like(q))
        else:  # scalar-times-identity expression
            re.append(q)
            im.append(np.zeros(q.shape))
    return _bd(re, cp), _bd(im, cp)


def _bd(mats, cp):
    sizes = [m.shape[0] for m in mats]
    rows = []
    for i, mi in enumerate(mats):
        row = []
        for j, sj in enumerate(sizes):
            row.append(mi if i == j else np.zeros((sizes[i], sj)))
        rows.append(row)
    return cp.bmat(rows)


_LMI_CACHE: dict = {}


def _lmi_for(st: Structure) -> _LMI:
    key = tuple((b.kind, b.size, b.shape) for b in st.blocks)
    if key not in _LMI_CACHE:
        _LMI_CACHE[key] = _LMI(st)
    return _LMI_CACHE[key]


def split_structure(st: Structure) -> tuple[Structure, list]:
    """Structure with repeated scalars split into 1x1 blocks (a superset of perturbations)."""
    out = []
    for b in st.blocks:
        if b.kind == "complex_full" or b.size == 1:
            out.append(b)
        else:
            out.extend([MuBlock(b.kind, 1)] * b.size)
    return Structure.build(tuple(out)), out


def split_start(Mp: np.ndarray, st: Structure):
    """Feasible (P, G) for ``st`` from ab13md on the split structure (repeated scalars -> 1x1 blocks).

    Splitting enlarges the perturbation set, and its diagonal scalings are admissible
    for the repeated structure, so this is a certified starting upper bound.
    """
    sst, _ = split_structure(st)
    _, d, g, _, _ = upper_ab13md(Mp, sst, None)
    P_parts, G_parts = [], []
    pos = 0
    for b, sl in zip(st.blocks, st.slices()):
        k = sl.stop - sl.start
        if b.kind == "complex_full":
            P_parts.append(np.array([[d[pos] ** 2]], dtype=complex))
            G_parts.append(np.zeros((1, 1), complex))
        else:
            P_parts.append(np.diag(d[pos:pos + k] ** 2).astype(complex))
            G_parts.append(np.diag(g[pos:pos + k]).astype(complex) if b.kind == "real_scalar"
                           else np.zeros((k, k), complex))
        pos += k
    hi = cert_beta(Mp, st.assemble(P_parts), st.assemble(G_parts))
    return hi, P_parts, G_parts


def _upper_lmi(Mp: np.ndarray, st: Structure, lo: float, tol: float, start=None, max_iter: int = 60):
    """Bisection on beta for the D-G LMI; returns (beta_cert, P_parts, G_parts, iterations).

    Each SDP (on ``M / ||M||``) minimises t with ``M^H P M + j(GM - M^H G) - beta^2 P <= t I``,
    ``trace P = n``, ``P >= 1e-7 I``, ``|G| <= 1e3``; t < 0 means beta is achievable. The returned bound is
    certified from the best (P, G) found (``cert_beta``).
    """
    hi, P_parts, G_parts = start if start is not None else split_start(Mp, st)
    best = (hi, P_parts, G_parts)
    lmi = _lmi_for(st)
    lo = max(0.0, min(lo, hi))
    hi_b = hi
    scale = max(float(np.linalg.norm(Mp, 2)), TINY)
    it = 0
    while hi_b - lo > tol * max(hi_b, TINY) and it < max_iter:
        it += 1
        mid = 0.5 * (lo + hi_b)
        t, Pp, Gp = lmi.solve(Mp / scale, mid / scale)
        Gp = [scale * x for x in Gp]
        if t < 0:
            try:
                c = cert_beta(Mp, st.assemble(Pp), st.assemble(Gp))
            except SynthesisError:
                c = np.inf
            if c < best[0]:
                best = (c, Pp, Gp)
            hi_b = min(mid, c)
        else:
            lo = mid
    return best[0], best[1], best[2], it


def upper_bound(Mp, st, method, x, lo, tol, start=None):
    if method == "auto":
        method = "ab13md" if st.ab13md_ok else "lmi"
    if method == "ab13md":
        if not st.ab13md_ok:
            raise LPVError("method='ab13md' needs every real and complex scalar block of size 1; "
                           f"got {[(b.kind, b.size) for b in st.blocks]}")
        val, d, g, xo, eng = upper_ab13md(Mp, st, x)
        starts = list(st.starts)
        P_parts = [np.array([[v]], dtype=complex) for v in d[starts] ** 2]
        G_parts = [np.array([[v]], dtype=complex) for v in g[starts]]
        svd = None
        if st.n == 1 and st.itype[0] == 1:
            cert = val
        elif not np.any(g):
            # G = 0: certificate is sigma_max(D M D^-1); keep the SVD for the lower bound
            svd = np.linalg.svd((d[:, None] * Mp) / d[None, :])
            cert = float(svd[1][0])
        else:
            A = Mp.conj().T @ (d[:, None] ** 2 * Mp) + 1j * (g[:, None] * Mp - Mp.conj().T * g[None, :])
            A = A / (d[:, None] * d[None, :])
            cert = float(np.sqrt(max(np.linalg.eigvalsh(0.5 * (A + A.conj().T))[-1], 0.0)))
        return cert, P_parts, G_parts, xo, "ab13md", (eng, d, svd)
    if method == "lmi":
        c, P_parts, G_parts, _ = _upper_lmi(Mp, st, lo, tol, start=start)
        return c, P_parts, G_parts, None, "lmi", (c, None, None)
    raise LPVError(f"method must be 'auto', 'ab13md' or 'lmi', got method={method!r}")
