"""A small LMI program builder that hands Clarabel its conic form directly.

Every matrix expression is affine in one decision vector x: ``E(x) = c + Σ_k x_k E_k``,
stored as a sparse coefficient matrix (row-major vec of E by variable) plus a constant.
Terms ``L V R`` of a matrix variable V are formed with Kronecker products, so building a
few hundred LMIs costs milliseconds (a general modelling layer spends minutes on the same
expression trees). Used by the rate-bounded synthesis and analysis.

Constraints ``E(x) ⪰ 0`` become rows of ``A x + s = b``, ``s`` in Clarabel's
PSD-triangle cone (upper triangle, column-major, off-diagonal entries scaled by √2).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from lpv_design.errors import SynthesisError

__all__ = ["LMIProgram", "Affine", "Variable"]

_SQRT2 = np.sqrt(2.0)


def _widen(G, m):
    """G with zero columns appended up to m columns (variables declared later)."""
    G = G.tocsr(copy=True)
    G.resize((G.shape[0], m))
    return G


@dataclass(frozen=True)
class Variable:
    """A matrix decision variable: ``index[i, j]`` is the entry's position in x."""

    index: np.ndarray
    symmetric: bool

    @property
    def shape(self):
        return self.index.shape


class Affine:
    """Affine matrix expression ``c + G x`` (``G``: sparse, rows = row-major entries)."""

    __slots__ = ("shape", "G", "c")

    def __init__(self, shape, G, c):
        self.shape = tuple(shape)
        self.G = G.tocsr()
        self.c = np.asarray(c, dtype=float).reshape(self.shape)

    def __add__(self, other):
        if isinstance(other, Affine):
            if other.shape != self.shape:
                raise SynthesisError(f"adding expressions of shapes {self.shape} and "
                                     f"{other.shape}")
            a, b = self.G, other.G
            if a.shape[1] != b.shape[1]:        # a variable was declared in between
                m = max(a.shape[1], b.shape[1])
                a, b = (_widen(G, m) for G in (a, b))
            return Affine(self.shape, a + b, self.c + other.c)
        return Affine(self.shape, self.G, self.c + np.asarray(other, dtype=float))

    __radd__ = __add__

    def __sub__(self, other):
        return self + (-1.0) * other

    def __rmul__(self, a):
        return Affine(self.shape, self.G * float(a), self.c * float(a))

    def __neg__(self):
        return (-1.0) * self

    @property
    def T(self):
        p, q = self.shape
        perm = np.arange(p * q).reshape(p, q).T.ravel()
        return Affine((q, p), self.G[perm], self.c.T)

    def lmul(self, L):
        """``L @ self``."""
        L = np.atleast_2d(np.asarray(L, dtype=float))
        q = self.shape[1]
        K = sp.kron(sp.csr_matrix(L), sp.identity(q, format="csr"), format="csr")
        return Affine((L.shape[0], q), K @ self.G, L @ self.c)

    def rmul(self, R):
        """``self @ R``."""
        R = np.atleast_2d(np.asarray(R, dtype=float))
        p = self.shape[0]
        K = sp.kron(sp.identity(p, format="csr"), sp.csr_matrix(R.T), format="csr")
        return Affine((p, R.shape[1]), K @ self.G, self.c @ R)

    def value(self, x):
        """Numerical value at the decision vector ``x``."""
        return self.c + (self.G @ x[:self.G.shape[1]]).reshape(self.shape)


def bmat(rows):
    """Block matrix of Affine expressions and constant arrays (``None``: zeros)."""
    nvar = max(e.G.shape[1] for row in rows for e in row if isinstance(e, Affine))
    heights = []
    for row in rows:
        h = {(e.shape[0] if isinstance(e, Affine) else np.atleast_2d(e).shape[0])
             for e in row if e is not None}
        heights.append(h.pop())
    widths = []
    for j in range(len(rows[0])):
        w = {(row[j].shape[1] if isinstance(row[j], Affine) else np.atleast_2d(row[j]).shape[1])
             for row in rows if row[j] is not None}
        widths.append(w.pop())
    P, Q = sum(heights), sum(widths)
    c = np.zeros((P, Q))
    Gs, offsets_r = [], np.cumsum([0] + heights)
    offsets_c = np.cumsum([0] + widths)
    for i, row in enumerate(rows):
        for j, e in enumerate(row):
            if e is None:
                continue
            r0, c0 = offsets_r[i], offsets_c[j]
            h, w = heights[i], widths[j]
            if isinstance(e, Affine):
                c[r0:r0 + h, c0:c0 + w] = e.c
                G = _widen(e.G, nvar).tocoo()
                rr, cc = np.divmod(G.row, w)
                Gs.append(sp.csr_matrix((G.data, ((r0 + rr) * Q + c0 + cc, G.col)),
                                        shape=(P * Q, nvar)))
            else:
                c[r0:r0 + h, c0:c0 + w] = np.atleast_2d(np.asarray(e, dtype=float))
    G = sum(Gs[1:], Gs[0]) if Gs else sp.csr_matrix((P * Q, nvar))
    return Affine((P, Q), G, c)


class LMIProgram:
    """Decision variables, LMIs and a linear objective, solved by Clarabel.

    Declare every variable first (:meth:`variable`), then build expressions
    (:meth:`expr`, :meth:`term`) and constraints (:meth:`psd`), then :meth:`solve`.
    """

    def __init__(self):
        self.n = 0
        self._vars = []
        self._rows, self._b, self._cones = [], [], []

    # ------------------------------------------------------------ variables
    def variable(self, shape, symmetric=False):
        p, q = (shape, 1) if np.isscalar(shape) else shape
        if symmetric:
            if p != q:
                raise SynthesisError(f"symmetric variable must be square, got {shape}")
            iu = np.triu_indices(p)
            idx = np.zeros((p, p), dtype=int)
            k = np.arange(self.n, self.n + len(iu[0]))
            idx[iu] = k
            idx[(iu[1], iu[0])] = k
            self.n += len(iu[0])
        else:
            idx = np.arange(self.n, self.n + p * q).reshape(p, q)
            self.n += p * q
        v = Variable(idx, symmetric)
        self._vars.append(v)
        return v

    def expr(self, v: Variable, weight=1.0):
        """``weight * V`` as an Affine expression."""
        p, q = v.shape
        G = sp.csr_matrix((np.full(p * q, float(weight)), (np.arange(p * q), v.index.ravel())),
                          shape=(p * q, self.n))
        return Affine((p, q), G, np.zeros((p, q)))

    def combo(self, weights, variables):
        """``Σ w_j V_j`` (terms with w_j = 0 skipped)."""
        p, q = variables[0].shape
        rows, cols, vals = [], [], []
        for w, v in zip(weights, variables):
            if w != 0.0:
                rows.append(np.arange(p * q))
                cols.append(v.index.ravel())
                vals.append(np.full(p * q, float(w)))
        if not rows:
            return Affine((p, q), sp.csr_matrix((p * q, self.n)), np.zeros((p, q)))
        G = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                          shape=(p * q, self.n))
        return Affine((p, q), G, np.zeros((p, q)))

    def scalar_eye(self, v: Variable, m, weight=1.0):
        """``weight * s * I_m`` for a 1x1 variable ``s``."""
        diag = np.arange(m) * (m + 1)
        G = sp.csr_matrix((np.full(m, float(weight)), (diag, np.full(m, v.index[0, 0]))),
                          shape=(m * m, self.n))
        return Affine((m, m), G, np.zeros((m, m)))

    def const(self, M):
        M = np.atleast_2d(np.asarray(M, dtype=float))
        return Affine(M.shape, sp.csr_matrix((M.size, self.n)), M)

    # ------------------------------------------------------------ constraints
    def psd(self, E: Affine, margin=0.0):
        """Constrain ``(E + Eᵀ)/2 ⪰ margin·I``."""
        m = E.shape[0]
        if E.shape != (m, m):
            raise SynthesisError(f"LMI must be square, got {E.shape}")
        iu_r, iu_c = [], []
        for j in range(m):                      # upper triangle, column-major
            iu_r.extend(range(j + 1))
            iu_c.extend([j] * (j + 1))
        iu_r, iu_c = np.array(iu_r), np.array(iu_c)
        scale = np.where(iu_r == iu_c, 1.0, _SQRT2)
        up = iu_r * m + iu_c
        lo = iu_c * m + iu_r
        G = E.G
        Gs = (G[up] + G[lo]) * 0.5
        Gs = sp.diags(scale) @ Gs
        cs = 0.5 * (E.c[iu_r, iu_c] + E.c[iu_c, iu_r]) - margin * (iu_r == iu_c)
        # s = b - A x = E_sym(x) - margin I  =>  A = -G_sym, b = c_sym
        self._rows.append(-Gs)
        self._b.append(scale * cs)
        self._cones.append(m)

    # ------------------------------------------------------------ solve
    def solve(self, objective, what, quadratic=None, tolerance=None, allow_stalled=False,
              verbose=False):
        """Minimise ``objective · x`` (+ ``½ xᵀ quadratic x``); returns (status, x).

        ``objective`` is a list of (index, coefficient); ``quadratic`` a sparse PSD matrix
        (or None); ``tolerance`` relaxes Clarabel's duality-gap tolerances (default
        1e-8) for solves whose exact optimum does not matter. ``allow_stalled`` returns
        'stalled' with the last iterate instead of raising when Clarabel stops making
        progress or reports a numerical error: for callers that verify the iterate
        themselves.

        Status is 'optimal', 'optimal_inaccurate' (Clarabel AlmostSolved), 'infeasible'
        or 'unbounded'; other outcomes raise SynthesisError naming ``what``.
        """
        import clarabel

        # row blocks built before later variables existed are padded with zero columns
        A = sp.vstack([_widen(r, self.n) for r in self._rows], format="csc")
        b = np.concatenate(self._b)
        q = np.zeros(self.n)
        for idx, coef in objective:
            q[idx] += coef
        settings = clarabel.DefaultSettings()
        settings.verbose = verbose
        settings.chordal_decomposition_enable = False
        if tolerance is not None:           # objective accuracy only; feasibility stays tight
            settings.tol_gap_abs = settings.tol_gap_rel = float(tolerance)
        P = sp.csc_matrix((self.n, self.n)) if quadratic is None else \
            sp.triu(sp.csc_matrix(quadratic), format="csc")
        solver = clarabel.DefaultSolver(P, q, A, b,
                                        [clarabel.PSDTriangleConeT(m) for m in self._cones],
                                        settings)
        sol = solver.solve()
        st = str(sol.status)
        x = np.asarray(sol.x, dtype=float)
        if st.endswith("AlmostSolved"):
            return "optimal_inaccurate", x
        if st.endswith("Solved"):
            return "optimal", x
        if "PrimalInfeasible" in st:
            return "infeasible", x
        if "DualInfeasible" in st:
            return "unbounded", x
        if allow_stalled and any(s in st for s in ("InsufficientProgress", "MaxIterations",
                                                   "NumericalError")):
            return "stalled", x
        raise SynthesisError(f"{what}: Clarabel stopped with status {st} "
                             f"(after {sol.iterations} iterations)")

    def worst_violation(self, x):
        """Most negative eigenvalue over the PSD constraints at x (>= 0: all hold)."""
        worst = np.inf
        off = 0
        A = sp.vstack([_widen(r, self.n) for r in self._rows], format="csr")
        s = np.concatenate(self._b) - A @ x
        for m in self._cones:
            k = m * (m + 1) // 2
            S = np.zeros((m, m))
            r, c = np.triu_indices(m)
            order = np.lexsort((r, c))          # column-major upper triangle
            r, c = r[order], c[order]
            vals = s[off:off + k] / np.where(r == c, 1.0, _SQRT2)
            S[r, c] = vals
            S[c, r] = vals
            worst = min(worst, float(np.linalg.eigvalsh(S).min()))
            off += k
        return worst
