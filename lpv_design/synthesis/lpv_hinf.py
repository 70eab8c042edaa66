"""Gain-scheduled H∞ synthesis for LFT-LPV plants (Apkarian & Gahinet 1995).

Matrix-level core (no LFT objects needed). The plant is partitioned as in
docs/method.md §2::

    inputs  (columns of B, D) = [dθ (Σ r_i) | d (n_d) | u (n_u)]
    outputs (rows of C, D)    = [eθ (Σ r_i) | e (n_e) | y (n_y)]

with ``dθ = Θ eθ``, ``Θ = blockdiag(θ_i I_{r_i})``, ``|θ_i| <= 1``. Uncertainty
(Δ) channels, if any, are part of ``d``/``e`` (treated as unscaled performance
channels, docs/file_format.md, "Channel order and signal roles"); a D-K-D caller scales them on the plant before calling.

Normalisation (see docs/synthesis.md and docs/decisions.md)
------------------------------------------------------------
The default ``normalization="envelope"`` certifies: for every θ(t) with
|θ_i(t)| <= 1 (arbitrarily fast), the closed loop is exponentially stable and
the L2 gain d -> e is below γ. It uses the scaled bounded-real lemma with the
input weight ``diag(L, γ I)`` and output weight ``diag(L, γ^-1 I)`` (L commuting
with Θ). γ then enters the LMIs *linearly* so "minimise γ" is one SDP (no
generalised-eigenvalue problem). ``normalization="spec"`` is docs/method.md §2's
single-γ form (‖Θ‖ <= 1/γ, scaled gain of *all* channels < γ); there γ
multiplies the scalings, so it is minimised by bisection on feasibility SDPs.

Algorithm
---------
1. minimise γ subject to the two projected LMIs (null-space bases N_R, N_S by
   SVD, any rank of D12 / D21) and the couplings [R I; I S] >= 0,
   [L3 I; I J3] >= 0 (one full symmetric block per parameter);
2. re-solve at γ_rec = (1 + δ) γ_opt for a well-conditioned (R, S, L3, J3):
   first the smallest bound t on ‖R‖, ‖S‖, ‖L3‖, ‖J3‖, then, with those bounds
   relaxed to ``bound_relax·t``, the largest ε with S - R^-1 >= ε I and
   J3 - L3^-1 >= ε I (this keeps I - RS far from singular);
3. form the augmented plant P_a (controller scheduling loop as extra I/O),
   X_cl and L_cl from (R, S) and (L3, J3) per parameter;
4. solve the (affine) scaled bounded-real LMI of Fl(P_a, K_a) for
   Ω = [A_K B_K; C_K D_K] with the smallest ‖Ω‖₂ (so the controller poles are
   bounded by ‖A_K‖₂ <= ‖Ω‖₂); optionally ‖Ω‖₂ <= ``omega_bound``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import cvxpy as cp
import numpy as np
import scipy.linalg as sla

from lpv_design.errors import InfeasibleError, SynthesisError
from lpv_design.sdp import solve_clarabel

__all__ = [
    "PlantData",
    "GammaResult",
    "ControllerData",
    "SynthesisResult",
    "minimize_gamma",
    "reconstruct_controller",
    "lpv_hinf",
    "augmented_plant",
    "closed_loop_matrices",
    "null_space",
]

SOLVER = "CLARABEL"
_OK = ("optimal",)


# --------------------------------------------------------------------------- data
@dataclass(frozen=True)
class PlantData:
    """Partitioned LFT-LPV generalised plant (continuous time).

    Parameters
    ----------
    A : (n, n) ndarray
    B : (n, rθ + n_d + n_u) ndarray
        Columns ordered [dθ | d | u].
    C : (rθ + n_e + n_y, n) ndarray
        Rows ordered [eθ | e | y].
    D : (rθ + n_e + n_y, rθ + n_d + n_u) ndarray
    theta_sizes : tuple of int
        Repetitions r_i of each scheduling parameter, in channel order
        (rθ = Σ r_i). Empty for a plain LTI problem.
    n_d, n_u, n_e, n_y : int
        Exogenous inputs, control inputs, performance outputs, measurements.
    theta_names : tuple of str, optional
        Parameter names (used only in messages and controller metadata).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    theta_sizes: tuple
    n_d: int
    n_u: int
    n_e: int
    n_y: int
    theta_names: tuple = ()

    def __post_init__(self):
        A = np.atleast_2d(np.asarray(self.A, dtype=float))
        n = A.shape[0] if A.size else 0
        A = A.reshape(n, n)
        sizes = tuple(int(r) for r in self.theta_sizes)
        rt = sum(sizes)
        nin = rt + int(self.n_d) + int(self.n_u)
        nout = rt + int(self.n_e) + int(self.n_y)
        B = np.asarray(self.B, dtype=float).reshape(n, nin)
        C = np.asarray(self.C, dtype=float).reshape(nout, n)
        D = np.asarray(self.D, dtype=float)
        if D.shape != (nout, nin):
            raise SynthesisError(f"PlantData: D has shape {D.shape}, expected {(nout, nin)} "
                                 f"(theta_sizes={sizes}, n_d={self.n_d}, n_u={self.n_u}, "
                                 f"n_e={self.n_e}, n_y={self.n_y})")
        if any(r <= 0 for r in sizes):
            raise SynthesisError(f"PlantData: theta_sizes must be positive, got {sizes}")
        for name, M in (("A", A), ("B", B), ("C", C), ("D", D)):
            if not np.all(np.isfinite(M)):
                raise SynthesisError(f"PlantData: {name} has non-finite entries")
        if self.n_u <= 0 or self.n_y <= 0:
            raise SynthesisError(f"PlantData: need n_u >= 1 and n_y >= 1, got n_u={self.n_u}, "
                                 f"n_y={self.n_y}")
        names = tuple(self.theta_names) or tuple(f"theta{i}" for i in range(len(sizes)))
        if len(names) != len(sizes):
            raise SynthesisError(f"PlantData: {len(names)} theta_names for {len(sizes)} sizes")
        object.__setattr__(self, "A", A)
        object.__setattr__(self, "B", B)
        object.__setattr__(self, "C", C)
        object.__setattr__(self, "D", D)
        object.__setattr__(self, "theta_sizes", sizes)
        object.__setattr__(self, "theta_names", names)
        for k in ("n_d", "n_u", "n_e", "n_y"):
            object.__setattr__(self, k, int(getattr(self, k)))

    @property
    def n(self):
        return self.A.shape[0]

    @property
    def rt(self):
        return sum(self.theta_sizes)

    def parts(self):
        """Return the docs/method.md §2 sub-matrices as a dict (keys 'A', 'Bt', 'B1', ..., 'D22')."""
        rt, nd, nu, ne, ny = self.rt, self.n_d, self.n_u, self.n_e, self.n_y
        ci = [slice(0, rt), slice(rt, rt + nd), slice(rt + nd, rt + nd + nu)]
        ro = [slice(0, rt), slice(rt, rt + ne), slice(rt + ne, rt + ne + ny)]
        tags_in, tags_out = ("t", "1", "2"), ("t", "1", "2")
        p = {"A": self.A}
        for j, cj in zip(tags_in, ci):
            p["B" + j] = self.B[:, cj]
        for i, ri in zip(tags_out, ro):
            p["C" + i] = self.C[ri, :]
            for j, cj in zip(tags_in, ci):
                p["D" + i + j] = self.D[ri, cj]
        return p

    def frozen(self, theta):
        """LTI (A, B, C, D) from d to e/y ... with Θ closed at ``theta`` (len = #params).

        Returns
        -------
        tuple of ndarray
            (A, B, C, D) of the plant with the scheduling channels closed; inputs
            [d, u], outputs [e, y].
        """
        Th = theta_matrix(self.theta_sizes, theta)
        return close_upper(self.A, self.B, self.C, self.D, Th)


@dataclass(frozen=True)
class GammaResult:
    """Outcome of the γ minimisation (step 1)."""

    gamma: float
    R: np.ndarray
    S: np.ndarray
    L3: tuple
    J3: tuple
    method: str
    normalization: str
    solve_time_s: float
    n_solves: int
    history: tuple = ()
    status: str = "optimal"


@dataclass(frozen=True)
class ControllerData:
    """LTI part of the scheduled controller K_a (scheduled by the same Θ).

    Inputs ordered [yθ (Σ r_i) | y (n_y)], outputs [uθ (Σ r_i) | u (n_u)]
    (block channels first, the lpv-lft/1 convention); the scheduled controller
    is the upper LFT Fu(K_a, Θ) with yθ = Θ uθ.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    theta_sizes: tuple
    n_y: int
    n_u: int

    def frozen(self, theta):
        """(A, B, C, D) of the frozen controller y -> u at ``theta``."""
        Th = theta_matrix(self.theta_sizes, theta)
        return close_upper(self.A, self.B, self.C, self.D, Th)


@dataclass(frozen=True)
class SynthesisResult:
    """Result of :func:`lpv_hinf`.

    Attributes
    ----------
    controller : ControllerData
    gamma : float
        Level certified by the reconstruction LMI, γ_rec = (1 + δ) γ_opt.
    gamma_opt : float
        Minimal γ of the LMI conditions.
    delta : float
    normalization : str
    cond_xcl, cond_lcl : float
        Condition numbers of the closed-loop Lyapunov matrix and scaling.
    omega_norm : float
        ‖[A_K B_K; C_K D_K]‖₂ (bounds the controller's LTI-part poles).
    fastest_pole : float
        max |p| over the eigenvalues of A_K (LTI part; frozen values are checked
        by :mod:`lpv_design.synthesis.verify`), rad/s.
    times : dict
        Seconds spent in 'gamma', 'conditioning', 'controller', 'total'.
    X_cl, L_cl : ndarray
        Closed-loop certificate (state Lyapunov matrix, scaling on the
        augmented scheduling channels ordered per parameter [plant r_i, ctrl r_i], in the
        coordinates of :func:`balance_theta_channels`).
    """

    controller: ControllerData
    gamma: float
    gamma_opt: float
    delta: float
    normalization: str
    cond_xcl: float
    cond_lcl: float
    omega_norm: float
    fastest_pole: float
    times: dict
    X_cl: np.ndarray
    L_cl: np.ndarray
    solver: str = SOLVER
    gamma_result: GammaResult | None = None
    status: str = "optimal"
    extra: dict = field(default_factory=dict)


# --------------------------------------------------------------------------- helpers
def theta_matrix(sizes, theta):
    """Θ = blockdiag(θ_i I_{r_i}) as a dense (Σr, Σr) array."""
    theta = np.atleast_1d(np.asarray(theta, dtype=float))
    if theta.shape != (len(sizes),):
        raise SynthesisError(f"theta has shape {theta.shape}, expected ({len(sizes)},)")
    return np.diag(np.repeat(theta, sizes)) if sizes else np.zeros((0, 0))


def close_upper(A, B, C, D, Th):
    """Close the first ``Th.shape[0]`` channels of (A,B,C,D) with w = Th z (upper LFT)."""
    r = Th.shape[0]
    if r == 0:
        return A, B, C, D
    B1, B2 = B[:, :r], B[:, r:]
    C1, C2 = C[:r], C[r:]
    D11, D12, D21, D22 = D[:r, :r], D[:r, r:], D[r:, :r], D[r:, r:]
    Mw = np.eye(r) - Th @ D11
    if np.linalg.cond(Mw) > 1e12:
        from lpv_design.errors import WellPosednessError
        raise WellPosednessError(f"I - Theta*D_blk is singular (cond {np.linalg.cond(Mw):.3g})")
    K = np.linalg.solve(Mw, Th)  # (I - Θ D11)^-1 Θ
    return (A + B1 @ K @ C1, B2 + B1 @ K @ D12, C2 + D21 @ K @ C1, D22 + D21 @ K @ D12)


def null_space(M, rtol=1e-9):
    """Orthonormal basis of Ker M by SVD (columns); handles empty and rank-deficient M.

    Parameters
    ----------
    M : (p, q) ndarray
    rtol : float
        Singular values below ``rtol * max(1, σ_max)`` count as zero.

    Returns
    -------
    (q, q - rank) ndarray
    """
    M = np.asarray(M, dtype=float)
    q = M.shape[1]
    if M.shape[0] == 0 or q == 0:
        return np.eye(q)
    _, s, vh = np.linalg.svd(M)
    tol = rtol * max(1.0, s[0] if s.size else 0.0)
    rank = int(np.sum(s > tol))
    return vh[rank:].T.copy()


def _sym(X):
    return (X + X.T) / 2


def _bmat(rows):
    """cp.bmat that skips zero-size block rows/columns (rows: list of lists of (expr or array))."""
    keep_r = [i for i, row in enumerate(rows) if _rows(row) > 0]
    keep_c = [j for j in range(len(rows[0])) if _cols(rows, j) > 0]
    return cp.bmat([[rows[i][j] for j in keep_c] for i in keep_r])


def _rows(row):
    for x in row:
        return x.shape[0]
    return 0


def _cols(rows, j):
    return rows[0][j].shape[1]


def _blkdiag_expr(blocks):
    """Block diagonal of cvxpy square expressions."""
    if not blocks:
        return np.zeros((0, 0))
    if len(blocks) == 1:
        return blocks[0]
    sizes = [b.shape[0] for b in blocks]
    rows = []
    for i, bi in enumerate(blocks):
        rows.append([bi if i == j else np.zeros((sizes[i], sizes[j])) for j in range(len(blocks))])
    return cp.bmat(rows)


def _solve(prob, what, tol=None, **extra):
    """Solve with Clarabel; return the status.

    'optimal_inaccurate' is turned into 'optimal' only when every constraint is
    verified numerically to within ``tol`` (half the strictness margin, so the
    strict LMIs still hold); otherwise it is returned unchanged (callers raise).
    """
    status = solve_clarabel(prob, what, **extra)
    if status == "optimal_inaccurate" and tol is not None:
        if _worst_violation(prob) <= tol:
            return "optimal"
    return status


def _worst_violation(prob, relative=False):
    """Largest constraint violation (absolute, or relative to the constraint's magnitude)."""
    worst = 0.0
    for c in prob.constraints:
        try:
            v = float(np.max(c.violation()))
        except ValueError:          # no values (the solver returned none)
            return float("inf")
        if relative:
            mag = max(1.0, float(np.max(np.abs(c.args[0].value))))
            v /= mag
        worst = max(worst, v)
    return worst


def _accept_scale_only(prob, status, what, rel=1e-6):
    """Accept 'optimal_inaccurate' for solves whose *value* is used only as a scale/bound.

    The relative constraint violation must still be below ``rel``; the solution
    matrices of such solves are never used as certificates.
    """
    if status in _OK:
        return "optimal"
    if status == "optimal_inaccurate" and _worst_violation(prob, relative=True) <= rel:
        return "optimal_inaccurate"
    raise SynthesisError(f"{what}: solver CLARABEL returned status {status!r} (relative "
                         f"violation {_worst_violation(prob, relative=True) if prob.value is not None else float('nan'):.3g})")


def _scale(pd):
    return max(1.0, np.abs(pd.A).max(initial=0), np.abs(pd.B).max(initial=0),
               np.abs(pd.C).max(initial=0), np.abs(pd.D).max(initial=0))


# --------------------------------------------------------------------------- LMIs
class _LMIs:
    """The synthesis LMIs of docs/method.md §2 as cvxpy constraints (γ a Variable or a float)."""

    def __init__(self, pd: PlantData, normalization: str, margin: float):
        self.pd = pd
        self.normalization = normalization
        p = pd.parts()
        self.p = p
        n, rt = pd.n, pd.rt
        if np.abs(p["D22"]).max(initial=0) > 0:
            raise SynthesisError(f"D22 must be 0 (docs/method.md §2), max |D22| = {np.abs(p['D22']).max():.3g}")
        if rt and np.abs(p["Dt2"]).max(initial=0) > 0 and np.abs(p["D2t"]).max(initial=0) > 0:
            raise SynthesisError("docs/method.md §2 needs Dθ2 = 0 or D2θ = 0 (causal scheduled controller); "
                                 f"max|Dθ2| = {np.abs(p['Dt2']).max():.3g}, "
                                 f"max|D2θ| = {np.abs(p['D2t']).max():.3g}")
        # N_R spans Ker [B2' Dθ2' D12'] (acting on (x, eθ, e)); N_S spans Ker [C2 D2θ D21]
        self.WR = null_space(np.hstack([p["B2"].T, p["Dt2"].T, p["D12"].T]))
        self.WS = null_space(np.hstack([p["C2"], p["D2t"], p["D21"]]))
        self.margin = margin
        self.R = cp.Variable((n, n), symmetric=True, name="R")
        self.S = cp.Variable((n, n), symmetric=True, name="S")
        self.L3 = [cp.Variable((r, r), symmetric=True, name=f"L3_{i}") for i, r in enumerate(pd.theta_sizes)]
        self.J3 = [cp.Variable((r, r), symmetric=True, name=f"J3_{i}") for i, r in enumerate(pd.theta_sizes)]

    def constraints(self, gamma, coupling_eps=None):
        pd, p, n, rt = self.pd, self.p, self.pd.n, self.pd.rt
        nd, ne = pd.n_d, pd.n_e
        R, S = self.R, self.S
        L = _blkdiag_expr(self.L3)
        J = _blkdiag_expr(self.J3)
        gd = ge = gamma
        Z = np.zeros
        A, Bt, B1, Ct, C1 = p["A"], p["Bt"], p["B1"], p["Ct"], p["C1"]
        Dtt, Dt1, D1t, D11 = p["Dtt"], p["Dt1"], p["D1t"], p["D11"]
        I_e, I_d = np.eye(ne), np.eye(nd)
        # --- R-LMI, order (x, eθ, e, dθ, d)
        if self.normalization == "envelope":
            JB = [Bt @ J, B1]
            row_t = [Ct @ R, -J, Z((rt, ne)), Dtt @ J, Dt1]
            row_e = [C1 @ R, Z((ne, rt)), -ge * I_e, D1t @ J, D11]
            row_dt = [J @ Bt.T, J @ Dtt.T, J @ D1t.T, -J, Z((rt, nd))]
            row_d = [B1.T, Dt1.T, D11.T, Z((nd, rt)), -gd * I_d]
        else:
            # single-γ form: [AR+RA', RCΘ', BΘ JΘ; CΘR, -γJΘ, DΘΘ JΘ; JΘBΘ', JΘDΘΘ', -γJΘ]
            JB = [Bt @ J, B1]
            row_t = [Ct @ R, -gamma * J, Z((rt, ne)), Dtt @ J, Dt1]
            row_e = [C1 @ R, Z((ne, rt)), -gamma * I_e, D1t @ J, D11]
            row_dt = [J @ Bt.T, J @ Dtt.T, J @ D1t.T, -gamma * J, Z((rt, nd))]
            row_d = [B1.T, Dt1.T, D11.T, Z((nd, rt)), -gamma * I_d]
        row_x = [A @ R + R @ A.T, R @ Ct.T, R @ C1.T] + JB
        MR = _bmat([row_x, row_t, row_e, row_dt, row_d])
        NR = sla.block_diag(self.WR, np.eye(rt + nd))
        # --- S-LMI, order (x, dθ, d, eθ, e)
        if self.normalization == "envelope":
            g_t = 1.0
        else:
            g_t = gamma
        srow_x = [A.T @ S + S @ A, S @ Bt, S @ B1, Ct.T @ L, C1.T]
        srow_t = [Bt.T @ S, -g_t * L, Z((rt, nd)), Dtt.T @ L, D1t.T]
        srow_d = [B1.T @ S, Z((nd, rt)), -gd * I_d, Dt1.T @ L, D11.T]
        srow_et = [L @ Ct, L @ Dtt, L @ Dt1, -g_t * L, Z((rt, ne))]
        srow_e = [C1, D1t, D11, Z((ne, rt)), -ge * I_e]
        MS = _bmat([srow_x, srow_t, srow_d, srow_et, srow_e])
        NS = sla.block_diag(self.WS, np.eye(rt + ne))
        eps = self.margin
        cons = []
        for N, M in ((NR, MR), (NS, MS)):
            if N.shape[1] == 0:
                continue
            Q = N.T @ M @ N
            cons.append(_sym(Q) << -eps * np.eye(N.shape[1]))
        ce = 0.0 if coupling_eps is None else coupling_eps
        if n:
            cons.append(_sym(cp.bmat([[R, np.eye(n)], [np.eye(n), S - ce * np.eye(n)]])) >> 0)
        for Li, Ji in zip(self.L3, self.J3):
            r = Li.shape[0]
            cons.append(_sym(cp.bmat([[Li, np.eye(r)], [np.eye(r), Ji - ce * np.eye(r)]])) >> 0)
        return cons

    def values(self):
        R = _sym(self.R.value) if self.pd.n else np.zeros((0, 0))
        S = _sym(self.S.value) if self.pd.n else np.zeros((0, 0))
        return (R, S, tuple(_sym(v.value) for v in self.L3), tuple(_sym(v.value) for v in self.J3))


def balance_matrices(A, B, C, iterations=20, max_log2=16):
    """Diagonal state scaling ``x = T x_b`` (powers of 2) equalising row/column norms.

    Off-diagonal row norms of ``[A B]`` and column norms of ``[A; C]`` are
    equalised state by state; each scale stays within ``2**+-max_log2``.

    Returns
    -------
    (A_b, B_b, C_b, t)
        Balanced matrices and the diagonal ``t`` of ``T``.
    """
    A, B, C = A.copy(), B.copy(), C.copy()
    n = A.shape[0]
    t = np.ones(n)
    for _ in range(iterations):
        changed = False
        for i in range(n):
            r = np.linalg.norm(np.r_[np.delete(A[i], i), B[i]])
            c = np.linalg.norm(np.r_[np.delete(A[:, i], i), C[:, i]])
            if r == 0 or c == 0:
                continue
            f = 2.0 ** np.round(0.5 * np.log2(r / c))
            f = float(np.clip(f * t[i], 2.0 ** -max_log2, 2.0 ** max_log2) / t[i])
            if f != 1.0:
                # x_i = f x_b,i: row i of A, B divided by f, column i of A, C times f
                A[i] /= f
                B[i] /= f
                A[:, i] *= f
                C[:, i] *= f
                t[i] *= f
                changed = True
        if not changed:
            break
    return A, B, C, t


def balance_states(pd: PlantData, iterations=20):
    """Diagonal state scaling x = T x_b (powers of 2) equalising row/column norms of [A B; C].

    γ and the controller do not depend on the plant's state coordinates, but the
    LMIs' numerical conditioning does (e.g. a 20.2/(s + 20.2) actuator feeding
    M_δe ≈ -12 gives an entry ≈ -240 in A next to weights with poles at 0.02).

    Returns
    -------
    (PlantData, ndarray)
        The balanced plant and the diagonal of T.
    """
    if pd.n == 0:
        return pd, np.ones(0)
    A, B, C, t = balance_matrices(pd.A, pd.B, pd.C, iterations)
    return PlantData(A, B, C, pd.D, pd.theta_sizes, pd.n_d, pd.n_u, pd.n_e, pd.n_y,
                     pd.theta_names), t


def balance_theta_channels(pd: PlantData, iterations=20, max_log2=30):
    """Scale each scheduling channel j: its input by f_j, its output by 1/f_j (powers of 2).

    ``diag(f)`` commutes with ``Θ = diag(θ_i I)``, so the plant as a function of θ (and
    every controller for it) is unchanged; the row norm of the channel's output
    ``[C_θ D_θ·]`` and the column norm of its input ``[B_θ; D_·θ]`` are equalised. A
    narrow envelope box gives channels of size 1e-2 in and 1e2 out, on which the
    synthesis LMIs fail numerically.

    Returns
    -------
    (PlantData, ndarray)
        The balanced plant and ``f``.
    """
    rt = pd.rt
    B, C, D = pd.B.copy(), pd.C.copy(), pd.D.copy()
    f = np.ones(rt)
    for _ in range(iterations):
        changed = False
        for j in range(rt):
            r = np.linalg.norm(np.r_[C[j], np.delete(D[j], j)])
            c = np.linalg.norm(np.r_[B[:, j], np.delete(D[:, j], j)])
            if r == 0 or c == 0:
                continue
            g = 2.0 ** np.round(0.5 * np.log2(r / c))
            g = float(np.clip(g * f[j], 2.0 ** -max_log2, 2.0 ** max_log2) / f[j])
            if g != 1.0:
                B[:, j] *= g
                D[:, j] *= g
                C[j] /= g
                D[j] /= g
                f[j] *= g
                changed = True
        if not changed:
            break
    return PlantData(pd.A, B, C, D, pd.theta_sizes, pd.n_d, pd.n_u, pd.n_e, pd.n_y,
                     pd.theta_names), f


def scaled_theta_plant(pd: PlantData, r):
    """Plant with the dθ columns of B and D multiplied by ``r`` (scheduling range |θ| <= r)."""
    B, D = pd.B.copy(), pd.D.copy()
    B[:, :pd.rt] *= r
    D[:, :pd.rt] *= r
    return PlantData(pd.A, B, pd.C, D, pd.theta_sizes, pd.n_d, pd.n_u, pd.n_e, pd.n_y,
                     pd.theta_names)


def _spec_fixed_point(pd, margin, gamma_max, rtol, progress):
    """Single-γ (``normalization="spec"``) γ_opt by a Dinkelbach-type iteration on direct SDPs.

    The single-γ condition at γ (scaled gain of all channels < γ, ‖Θ‖ <= 1/γ) is
    equivalent to the envelope condition at γ for the plant whose scheduling
    range is 1/γ (dθ columns / γ, scalings L/γ). With g(γ) = γ_env(plant with
    range 1/γ) — one SDP — γ_spec = inf{γ : g(γ) <= γ}; h(γ) = g(γ) - γ is
    decreasing, so the root is found by the update γ <- g(γ) (Dinkelbach-type)
    safeguarded by an Illinois regula falsi on log γ. A final single-γ
    feasibility SDP at the returned γ provides (R, S, L3, J3).
    """
    say = progress or (lambda m: None)
    t0 = time.perf_counter()
    history = []
    nsolve = 0

    def h(gv):
        nonlocal nsolve
        nsolve += 1
        try:
            g = minimize_gamma(scaled_theta_plant(pd, 1.0 / gv), method="sdp", margin=margin,
                               gamma_max=gamma_max, refine=False).gamma
        except InfeasibleError:
            g = float("inf")
        history.append((gv, g))
        say(f"fixed point: gamma {gv:.6g} -> envelope gamma at range 1/gamma: {g:.6g}")
        return g - gv, g

    # bracket: start at γ = 1 and follow the update
    a = 1.0
    ha, ga = h(a)
    if not np.isfinite(ga):
        b = a
        while True:
            b *= 4.0
            if b > gamma_max:
                raise InfeasibleError(f"single-gamma (spec) LMIs infeasible for all gamma <= {gamma_max:g}")
            hb, gb = h(b)
            if np.isfinite(gb):
                break
        a, ha = b / 4.0, float("inf")
    else:
        b, (hb, gb) = ga, h(ga)
    # make sure h(a) > 0 >= h(b) with a < b
    if ha <= 0:          # γ = 1 already feasible: search downwards
        b, hb = a, ha
        a = b
        while ha <= 0 and a > 1e-8:
            a = a / 4.0
            ha, _ = h(a)
    while hb > 0:
        a, ha = b, hb
        b = max(gb, 1.5 * b) if np.isfinite(gb) else 4 * b
        hb, gb = h(b)
        if b > gamma_max:
            raise InfeasibleError(f"single-gamma (spec) LMIs infeasible for all gamma <= {gamma_max:g}")
    # Illinois regula falsi on log γ
    side = 0
    while (b - a) > rtol * b and nsolve < 60:
        la, lb = np.log(a), np.log(b)
        if np.isfinite(ha):
            lc = lb - hb * (lb - la) / (hb - ha)
            lc = min(max(lc, la + 0.01 * (lb - la)), lb - 0.01 * (lb - la))
        else:
            lc = 0.5 * (la + lb)
        c = float(np.exp(lc))
        hc, _ = h(c)
        if hc <= 0:
            b, hb = c, hc
            if side == -1 and np.isfinite(ha):
                ha /= 2
            side = -1
        else:
            a, ha = c, hc
            if side == 1:
                hb /= 2
            side = 1
    gamma = b * (1 + 0.5 * rtol)
    lm = _LMIs(pd, "spec", (1e-7 * _scale(pd)) if margin is None else float(margin))
    prob = cp.Problem(cp.Minimize(0), lm.constraints(gamma))
    nsolve += 1
    status = _solve(prob, f"spec feasibility at gamma={gamma:.6g}", tol=0.5 * lm.margin)
    if status not in _OK:
        raise SynthesisError(f"fixed point: single-gamma feasibility at the final gamma={gamma:.6g} "
                             f"returned status {status!r}")
    R, S, L3, J3 = lm.values()
    return GammaResult(gamma, R, S, L3, J3, "fixed-point", "spec", time.perf_counter() - t0,
                       nsolve, tuple(history), status)


def _contragredient(R, S):
    """T with T R T' = T^-T S T^-1 = Σ (diagonal), for x_new = T x."""
    Ls = np.linalg.cholesky(_sym(S))
    Lr = np.linalg.cholesky(_sym(R))
    U, sig, _ = np.linalg.svd(Ls.T @ Lr)
    return (U / np.sqrt(sig)).T @ Ls.T


def minimize_gamma(pd: PlantData, method="sdp", normalization="envelope", margin=None,
                   gamma_max=1e6, rtol=1e-4, bound=None, refine=True, progress=None):
    """Minimise γ of the gain-scheduled H∞ LMI conditions (docs/method.md §2).

    Parameters
    ----------
    pd : PlantData
    method : {'sdp', 'bisection', 'fixed-point'}
        'sdp' minimises γ directly (``normalization='envelope'`` only);
        'bisection' bisects on feasibility SDPs (both normalisations);
        'fixed-point' (``normalization='spec'``): Dinkelbach-type iteration on
        direct envelope SDPs (see :func:`_spec_fixed_point`).
    normalization : {'envelope', 'spec'}
    margin : float, optional
        Strictness margin ε (LMI <= -ε I); default 1e-7 times the plant scale.
    gamma_max : float
        Upper end of the γ range searched; infeasible there -> InfeasibleError.
    rtol : float
        Relative tolerance of the bisection.
    bound : float, optional
        Upper bound on ‖R‖, ‖S‖, ‖L3‖, ‖J3‖ (default none).
    refine : bool
        'sdp' only: re-solve once in the contragredient state coordinates of the
        first solution and keep the smaller γ (conditioning; same LMIs).
    progress : callable(str), optional
        Receives progress messages (e.g. print to stderr).

    Returns
    -------
    GammaResult

    Raises
    ------
    InfeasibleError
        No γ <= ``gamma_max`` satisfies the LMIs.
    SynthesisError
        Solver failure or unexpected status.
    """
    if normalization not in ("envelope", "spec"):
        raise SynthesisError(f"normalization must be 'envelope' or 'spec', got {normalization!r}")
    if method not in ("sdp", "bisection", "fixed-point"):
        raise SynthesisError(f"method must be 'sdp', 'bisection' or 'fixed-point', got {method!r}")
    if method == "fixed-point":
        if normalization != "spec":
            raise SynthesisError("method='fixed-point' is for normalization='spec' "
                                 "(use method='sdp' for 'envelope')")
        return _spec_fixed_point(pd, margin, gamma_max, rtol, progress)
    if method == "sdp" and normalization != "envelope":
        raise SynthesisError("method='sdp' needs normalization='envelope' (γ enters the 'spec' "
                             "form bilinearly); use method='bisection'")
    eps = (1e-7 * _scale(pd)) if margin is None else float(margin)
    say = progress or (lambda msg: None)
    t0 = time.perf_counter()
    lm = _LMIs(pd, normalization, eps)
    extra_cons = []
    if bound is not None:
        for X in [lm.R, lm.S] * (pd.n > 0) + lm.L3 + lm.J3:
            extra_cons.append(X << bound * np.eye(X.shape[0]))
    if method == "sdp":
        g = cp.Variable(name="gamma")
        prob = cp.Problem(cp.Minimize(g), lm.constraints(g) + extra_cons + [g <= gamma_max])
        status = _solve(prob, "gamma minimisation", tol=0.5 * eps)
        if status in ("infeasible", "infeasible_inaccurate"):
            raise InfeasibleError(f"gain-scheduled H∞ LMIs infeasible for all gamma <= {gamma_max:g} "
                                  f"(solver CLARABEL status {status!r}, margin {eps:.3g})")
        status = _accept_scale_only(prob, status, "gamma minimisation")
        gamma = float(g.value)
        R, S, L3, J3 = lm.values()
        history = [(gamma, True, status)]
        nsolve = 1
        if refine and pd.n:
            # second pass in the contragredient coordinates of the first solution
            # (x_new = T x with T R T' = T^-T S T^-1 diagonal): the same LMIs, much better
            # conditioned when the optimum needs a large R or S (slow or near-integrating
            # weights); the smaller of the two feasible levels is kept
            try:
                T = _contragredient(R, S)
                Ti = np.linalg.inv(T)
                p2 = PlantData(T @ pd.A @ Ti, T @ pd.B, pd.C @ Ti, pd.D, pd.theta_sizes, pd.n_d,
                               pd.n_u, pd.n_e, pd.n_y, pd.theta_names)
                lm2 = _LMIs(p2, normalization, eps)
                g2 = cp.Variable(name="gamma")
                cons2 = lm2.constraints(g2) + [g2 <= gamma_max]
                if bound is not None:
                    cons2 += [X << bound * np.eye(X.shape[0]) for X in [lm2.R, lm2.S] + lm2.L3 + lm2.J3]
                prob2 = cp.Problem(cp.Minimize(g2), cons2)
                st2 = _solve(prob2, "gamma minimisation (refined)", tol=0.5 * eps)
                nsolve += 1
                st2 = _accept_scale_only(prob2, st2, "gamma minimisation (refined)")
                history.append((float(g2.value), True, st2))
                if float(g2.value) < gamma:
                    gamma, status = float(g2.value), st2
                    R2, S2, L3, J3 = lm2.values()
                    R, S = _sym(Ti @ R2 @ Ti.T), _sym(T.T @ S2 @ T)
            except (SynthesisError, np.linalg.LinAlgError) as exc:
                history.append((float("nan"), False, f"refinement failed: {exc}"))
        say(f"gamma_opt = {gamma:.6g} ({nsolve} SDP(s), status {status})")
        return GammaResult(gamma, R, S, L3, J3, "sdp", normalization,
                           time.perf_counter() - t0, nsolve, tuple(history), status)
    # bisection on feasibility
    gpar = cp.Parameter(nonneg=True, name="gamma")
    prob = cp.Problem(cp.Minimize(0), lm.constraints(gpar) + extra_cons)
    history = []
    nsolve = 0

    def feasible(gv):
        nonlocal nsolve
        gpar.value = gv
        nsolve += 1
        try:
            status = _solve(prob, f"feasibility at gamma={gv:.6g}", tol=0.5 * eps)
        except SynthesisError:
            # numerical failure (typically right at the feasibility boundary): counted as
            # infeasible, which can only make the returned gamma larger (every returned gamma
            # has a verified feasible solution); recorded in the history and the progress
            status = "solver_failure"
        if status in _OK:
            ok = True
        elif status in ("infeasible", "infeasible_inaccurate", "solver_failure", "optimal_inaccurate"):
            ok = False
        else:
            raise SynthesisError(f"feasibility at gamma={gv:.6g}: solver CLARABEL returned "
                                 f"status {status!r}")
        history.append((gv, ok, status))
        say(f"gamma {gv:.6g}: {'feasible' if ok else 'infeasible'} ({status})")
        return ok

    hi = 1.0
    while not feasible(hi):
        hi *= 4.0
        if hi > gamma_max:
            raise InfeasibleError(f"gain-scheduled H∞ LMIs infeasible for all tried gamma up to "
                                  f"{hi / 4:g} (gamma_max={gamma_max:g}, margin {eps:.3g})")
    sol = lm.values()
    lo = hi / 4.0 if nsolve > 1 else 0.0
    if nsolve == 1:  # search downwards for a lower bracket
        lo = hi / 4.0
        while lo > 1e-8 and feasible(lo):
            hi, sol = lo, lm.values()
            lo /= 4.0
        if lo <= 1e-8:
            lo = 0.0
    while hi - lo > rtol * hi:
        mid = 0.5 * (lo + hi)
        if feasible(mid):
            hi, sol = mid, lm.values()
        else:
            lo = mid
    R, S, L3, J3 = sol
    return GammaResult(hi, R, S, L3, J3, "bisection", normalization,
                       time.perf_counter() - t0, nsolve, tuple(history))


# --------------------------------------------------------------------------- reconstruction
def _complete(top_primal, top_dual):
    """Return X (2k x 2k) with X[:k,:k] = top_primal and inv(X)[:k,:k] = top_dual.

    docs/method.md §2 step 2, X = [[I, S], [0, N']] [[R, I], [M', 0]]^-1 with
    M N' = I - R S, for the particular factorisation N = G^{1/2} S^{1/2},
    M = -R G N'^-1, G = S - R^-1 (R = top_dual, S = top_primal). It gives
    X = [[S, N], [N', S]]: both diagonal blocks have the scale of S, which
    keeps cond(X) near the intrinsic ~ ‖R‖ ‖S‖. Returns (X, cond(I - R S)).
    """
    S, R = top_primal, top_dual
    k = S.shape[0]
    G = _sym(S - np.linalg.inv(R))
    w, V = np.linalg.eigh(G)
    if w.min() <= 0:
        raise SynthesisError(f"reconstruction: S - R^-1 not positive definite (min eig {w.min():.3g}); "
                             "the coupling [R I; I S] > 0 is not strict")
    Gh = _sym((V * np.sqrt(w)) @ V.T)
    ws, Vs = np.linalg.eigh(_sym(S))
    Sh = _sym((Vs * np.sqrt(ws)) @ Vs.T)
    N = Gh @ Sh
    X = np.block([[S, N], [N.T, _sym(S)]])
    # check the defining property inv(X)[:k,:k] == R
    err = np.abs(np.linalg.inv(X)[:k, :k] - R).max() / max(1.0, np.abs(R).max())
    if err > 1e-6:
        raise SynthesisError(f"reconstruction: completion of (S, R) inaccurate (relative error "
                             f"{err:.3g}, cond(S - R^-1) = {w.max() / w.min():.3g})")
    return _sym(X), float(np.linalg.cond(np.eye(k) - R @ S))


def augmented_plant(pd: PlantData):
    """Augmented plant P_a of docs/method.md §2 step 1.

    Returns
    -------
    dict with 'A', 'B1', 'B2', 'C1', 'C2', 'D11', 'D12', 'D21' and 'perm' info:
    exogenous inputs [wθa (2 rθ, per parameter [plant r_i, controller r_i]) | d],
    control inputs [u | uθ], performance outputs [zθa | e], measurements [y | yθ].
    """
    p = pd.parts()
    n, rt, nd, nu, ne, ny = pd.n, pd.rt, pd.n_d, pd.n_u, pd.n_e, pd.n_y
    # index of plant / controller θ channels inside the 2rθ augmented block
    plant_idx, ctrl_idx = [], []
    off_p = 0
    off = 0
    for r in pd.theta_sizes:
        plant_idx += list(range(off, off + r))
        ctrl_idx += list(range(off + r, off + 2 * r))
        off += 2 * r
        off_p += r
    plant_idx, ctrl_idx = np.array(plant_idx, int), np.array(ctrl_idx, int)
    nw, nz = 2 * rt + nd, 2 * rt + ne
    B1a = np.zeros((n, nw))
    B1a[:, plant_idx] = p["Bt"]
    B1a[:, 2 * rt:] = p["B1"]
    B2a = np.hstack([p["B2"], np.zeros((n, rt))])
    C1a = np.zeros((nz, n))
    C1a[plant_idx] = p["Ct"]
    C1a[2 * rt:] = p["C1"]
    C2a = np.vstack([p["C2"], np.zeros((rt, n))])
    D11a = np.zeros((nz, nw))
    D11a[np.ix_(plant_idx, plant_idx)] = p["Dtt"]
    D11a[np.ix_(plant_idx, np.arange(2 * rt, nw))] = p["Dt1"]
    D11a[np.ix_(np.arange(2 * rt, nz), plant_idx)] = p["D1t"]
    D11a[2 * rt:, 2 * rt:] = p["D11"]
    D12a = np.zeros((nz, nu + rt))
    D12a[plant_idx, :nu] = p["Dt2"]
    D12a[ctrl_idx, nu:] = np.eye(rt)
    D12a[2 * rt:, :nu] = p["D12"]
    D21a = np.zeros((ny + rt, nw))
    D21a[:ny, plant_idx] = p["D2t"]
    D21a[:ny, 2 * rt:] = p["D21"]
    D21a[ny:, ctrl_idx] = np.eye(rt)
    return {"A": p["A"], "B1": B1a, "B2": B2a, "C1": C1a, "C2": C2a, "D11": D11a,
            "D12": D12a, "D21": D21a, "plant_idx": plant_idx, "ctrl_idx": ctrl_idx}


def closed_loop_matrices(Pa, Omega, nk):
    """Closed loop of the augmented plant with K_a = Omega ([x_K; y_a] -> [x_K'; u_a]).

    Returns (A_cl, B_cl, C_cl, D_cl); Omega may be a cvxpy expression (result affine).
    """
    n = Pa["A"].shape[0]
    nw, nua, nya = Pa["B1"].shape[1], Pa["B2"].shape[1], Pa["C2"].shape[0]
    nz = Pa["C1"].shape[0]
    A0 = sla.block_diag(Pa["A"], np.zeros((nk, nk)))
    Bb = np.block([[np.zeros((n, nk)), Pa["B2"]], [np.eye(nk), np.zeros((nk, nua))]])
    Cc = np.block([[np.zeros((nk, n)), np.eye(nk)], [Pa["C2"], np.zeros((nya, nk))]])
    B0 = np.vstack([Pa["B1"], np.zeros((nk, nw))])
    Dc21 = np.vstack([np.zeros((nk, nw)), Pa["D21"]])
    C0 = np.hstack([Pa["C1"], np.zeros((nz, nk))])
    Db12 = np.hstack([np.zeros((nz, nk)), Pa["D12"]])
    return (A0 + Bb @ Omega @ Cc, B0 + Bb @ Omega @ Dc21, C0 + Db12 @ Omega @ Cc,
            Pa["D11"] + Db12 @ Omega @ Dc21)


def reconstruct_controller(pd: PlantData, R, S, L3, J3, gamma, normalization="envelope",
                           margin=None, omega_bound=None):
    """docs/method.md §2 steps 1-4: the scheduled controller from (R, S, L3, J3) at level γ.

    Parameters
    ----------
    pd : PlantData
    R, S : (n, n) ndarray
    L3, J3 : sequences of (r_i, r_i) ndarray
    gamma : float
        Level for the closed-loop LMI (should exceed the γ (R, S, L3, J3) were
        computed for, or equal it if they satisfy the LMIs strictly).
    normalization : {'envelope', 'spec'}
    margin : float, optional
        Strictness margin of the closed-loop LMI.
    omega_bound : float, optional
        Hard bound ‖Ω‖₂ <= omega_bound (controller poles then |p| <= omega_bound).

    Returns
    -------
    (ControllerData, dict)
        The controller and diagnostics ('X_cl', 'L_cl', 'cond_xcl', 'cond_lcl',
        'cond_M', 'omega_norm', 'time_s').
    """
    t0 = time.perf_counter()
    n, rt = pd.n, pd.rt
    Pa = augmented_plant(pd)
    Tb = np.eye(n)
    if n:
        # balance the plant state coordinates so that R and S become equal and diagonal
        # (contragredient transform T R T' = T^-T S T^-1 = Σ); X_cl is then far better
        # conditioned. The controller does not depend on the plant's state coordinates.
        Ls = np.linalg.cholesky(_sym(S))
        Lr = np.linalg.cholesky(_sym(R))
        U, sig, _ = np.linalg.svd(Ls.T @ Lr)
        Tb = (U / np.sqrt(sig)).T @ Ls.T
        Tbi = np.linalg.inv(Tb)
        Pa = dict(Pa, A=Tb @ Pa["A"] @ Tbi, B1=Tb @ Pa["B1"], B2=Tb @ Pa["B2"],
                  C1=Pa["C1"] @ Tbi, C2=Pa["C2"] @ Tbi)
        S, R = _sym(Tbi.T @ S @ Tbi), _sym(Tb @ R @ Tb.T)
    X, condM = _complete(S, R) if n else (np.zeros((0, 0)), 1.0)
    Lblocks = []
    for Li, Ji in zip(L3, J3):
        Lc, _ = _complete(Li, Ji)
        Lblocks.append(Lc)
    Lcl = sla.block_diag(*Lblocks) if Lblocks else np.zeros((0, 0))
    if n and np.linalg.eigvalsh(X).min() <= 0:
        raise SynthesisError(f"reconstruction: X_cl not positive definite (min eig "
                             f"{np.linalg.eigvalsh(X).min():.3g}); cond(I-RS) = {condM:.3g}")
    if Lblocks and np.linalg.eigvalsh(Lcl).min() <= 0:
        raise SynthesisError(f"reconstruction: L_cl not positive definite (min eig "
                             f"{np.linalg.eigvalsh(Lcl).min():.3g})")
    Jcl = np.linalg.inv(Lcl) if Lblocks else np.zeros((0, 0))
    Jcl = _sym(Jcl)
    nk = n
    nua, nya = Pa["B2"].shape[1], Pa["C2"].shape[0]
    Om = cp.Variable((nk + nua, nk + nya), name="Omega")
    Acl, Bcl, Ccl, Dcl = closed_loop_matrices(Pa, Om, nk)
    nd, ne = pd.n_d, pd.n_e
    if normalization == "envelope":
        P = sla.block_diag(Lcl, gamma * np.eye(nd))
        Qi = sla.block_diag(Jcl, gamma * np.eye(ne))
    else:
        P = gamma * sla.block_diag(Lcl, np.eye(nd))
        Qi = gamma * sla.block_diag(Jcl, np.eye(ne))
    nw, nz = P.shape[0], Qi.shape[0]
    # scale-invariant margin: BRL <= -mu * blockdiag(X_cl, P, Q^-1), imposed after the
    # congruence T = blockdiag(X, P, Q^-1)^{-1/2} (numerically balanced LMI)
    W = sla.block_diag(X, P, Qi)
    wv, wV = np.linalg.eigh(W)
    T = (wV / np.sqrt(wv)) @ wV.T
    BRL = cp.bmat([[Acl.T @ X + X @ Acl, X @ Bcl, Ccl.T],
                   [Bcl.T @ X, -P, Dcl.T],
                   [Ccl, Dcl, -Qi]])
    BRL = _sym(T @ BRL @ T)
    ntot = 2 * n + nw + nz
    I_tot = np.eye(ntot)
    lam_min = 1.0
    norm_cons = []
    t = cp.Variable(name="omega_norm")
    # ‖Ω‖_F <= t (a second-order cone; it also bounds ‖Ω‖₂ and hence every |pole| of A_K)
    norm_cons = [cp.norm(cp.vec(Om, order="F"), 2) <= t]
    if omega_bound is not None:
        norm_cons.append(t <= omega_bound)
    def max_eig(Ov):
        """Numerical check of a candidate Ω: largest eigenvalue of the normalised BRL."""
        Om.value = Ov
        return float(np.linalg.eigvalsh(_sym(np.asarray(BRL.value))).max())

    omega_minimised = True
    O_a = None
    if margin is None:
        # (a) the largest strictness margin the closed-loop LMI admits (capped) ...
        mu = cp.Variable(name="margin")
        cap = 1e-2
        prob = cp.Problem(cp.Maximize(mu), [BRL << -mu * I_tot, mu <= cap] + norm_cons)
        status = _solve(prob, "controller LMI margin")
        if status == "optimal_inaccurate" and mu.value is not None and mu.value > 0:
            # the margin is only used as a target; the final solve below is verified
            status = _accept_scale_only(prob, status, "controller LMI margin", rel=1e-4)
        if status not in ("optimal", "optimal_inaccurate") or mu.value is None or mu.value <= 0:
            raise SynthesisError(
                f"controller LMI infeasible at gamma={gamma:.6g} (solver CLARABEL status "
                f"{status!r}, best margin {None if mu.value is None else float(mu.value):.3g}, "
                f"cond X_cl={np.linalg.cond(X) if n else 1:.3g}"
                + (f", omega_bound={omega_bound:g}" if omega_bound else "") + "); increase delta")
        eps = 0.5 * float(mu.value)
        O_a = np.asarray(Om.value).copy()
    else:
        eps = float(margin)
    # (b) ... then the smallest ||Omega|| keeping half of it
    prob = cp.Problem(cp.Minimize(t), [BRL << -eps * I_tot] + norm_cons)
    try:
        status = _solve(prob, "controller LMI", tol=0.5 * eps * lam_min)
    except SynthesisError:
        status = "solver_failure"
    O = None
    if status in _OK:
        O = np.asarray(Om.value).copy()
    elif status == "optimal_inaccurate" and max_eig(np.asarray(Om.value)) <= -0.1 * eps:
        O = np.asarray(Om.value).copy()          # numerically verified strict solution
    elif O_a is not None and max_eig(O_a) < 0:
        # the norm minimisation did not converge: keep the max-margin solution of (a),
        # numerically verified (reported as omega_minimised = False)
        O, omega_minimised = O_a, False
    if O is None:
        raise SynthesisError(f"controller LMI: solver CLARABEL returned status {status!r} at "
                             f"gamma={gamma:.6g} (margin {eps:.3g}); increase delta")
    if max_eig(O) >= 0:
        raise SynthesisError(f"controller LMI: solution fails the numerical check (max eig "
                             f"{max_eig(O):.3g}) at gamma={gamma:.6g}; increase delta")
    nu, ny = pd.n_u, pd.n_y
    AK, BKa, CKa, DKa = O[:nk, :nk], O[:nk, nk:], O[nk:, :nk], O[nk:, nk:]
    # reorder to the lpv-lft convention: inputs [yθ | y], outputs [uθ | u]
    in_perm = np.r_[np.arange(ny, ny + rt), np.arange(ny)]
    out_perm = np.r_[np.arange(nu, nu + rt), np.arange(nu)]
    ctrl = ControllerData(AK, BKa[:, in_perm], CKa[out_perm], DKa[np.ix_(out_perm, in_perm)],
                          pd.theta_sizes, ny, nu)
    Tfull = sla.block_diag(Tb, np.eye(nk))
    info = {"X_cl": _sym(Tfull.T @ X @ Tfull), "L_cl": Lcl,
            "cond_xcl": float(np.linalg.cond(X)) if n else 1.0,
            "cond_lcl": float(np.linalg.cond(Lcl)) if Lblocks else 1.0, "cond_M": float(condM),
            "omega_norm": float(np.linalg.norm(O, 2)), "time_s": time.perf_counter() - t0,
            "omega_minimised": omega_minimised, "controller_lmi_margin": -max_eig(O),
            "Omega": O}
    return ctrl, info


def tightened_plant(pd: PlantData, alpha, beta):
    """Plant with A + αI and the scheduling range enlarged by (1 + β) (dθ columns scaled).

    Any (R, S, L3, J3) feasible for the tightened plant at γ_c satisfies the
    original LMIs at γ > γ_c with genuine slack: a decay-rate margin α in the
    state block and (1 - (1+β)^-2) L in the scheduling block (docs/synthesis.md).
    """
    B = pd.B.copy()
    D = pd.D.copy()
    rt = pd.rt
    B[:, :rt] *= 1.0 + beta
    D[:, :rt] *= 1.0 + beta
    return PlantData(pd.A + alpha * np.eye(pd.n), B, pd.C, D, pd.theta_sizes, pd.n_d, pd.n_u,
                     pd.n_e, pd.n_y, pd.theta_names)


def _conditioned_solution(pd, gamma_rec, gamma_opt, normalization, margin, ref_mats=(),
                          bound_relax=2.0, progress=None):
    """Step 2: well-conditioned (R, S, L3, J3) with slack for the reconstruction at γ_rec.

    Solves the LMIs of a *tightened* plant (:func:`tightened_plant`, α and β
    shrunk tenfold up to three times if infeasible) at γ_c = (γ_opt + γ_rec)/2,
    maximising ε with S - R^-1 >= ε I and J3 - L3^-1 >= ε I (keeps I - RS far
    from singular) under the bounds R, S, L3, J3 <= ``bound_relax`` times the
    largest eigenvalue of a central feasible point of the same LMIs.
    """
    say = progress or (lambda m: None)
    eps = (1e-7 * _scale(pd)) if margin is None else float(margin)
    gamma_c = 0.5 * (gamma_opt + gamma_rec)
    rel = (gamma_rec - gamma_opt) / max(gamma_opt, 1e-12)
    alpha0 = 1e-3 * max(1.0, float(np.abs(np.linalg.eigvals(pd.A)).max(initial=0.0))) if pd.n else 0.0
    beta0 = 0.25 * rel
    last = None
    for k in range(4):
        alpha, beta = alpha0 / 10 ** k, beta0 / 10 ** k
        pt = tightened_plant(pd, alpha, beta)
        # a central feasible point (zero objective: the interior-point solver stops near the
        # analytic centre); its size, times bound_relax, bounds R, S, L3, J3 below
        lm1 = _LMIs(pt, normalization, eps)
        prob = cp.Problem(cp.Minimize(0), lm1.constraints(gamma_c))
        try:
            _accept_scale_only(prob, _solve(prob, "tightened feasibility"), "tightened feasibility")
        except SynthesisError as exc:
            last = str(exc)
            say(f"tightened LMIs (alpha={alpha:.3g}, beta={beta:.3g}) not solved at gamma "
                f"{gamma_c:.6g}; shrinking the margins")
            continue
        tb = bound_relax * max([float(np.linalg.eigvalsh(_sym(X.value)).max()) for X in
                                ([lm1.R, lm1.S] if pd.n else []) + lm1.L3 + lm1.J3] + [1e-12])
        lm2 = _LMIs(pt, normalization, eps)
        mats = ([lm2.R, lm2.S] if pd.n else []) + lm2.L3 + lm2.J3
        ce = cp.Variable(name="coupling_eps")
        cons = lm2.constraints(gamma_c, coupling_eps=ce) + \
            [X << tb * np.eye(X.shape[0]) for X in mats]
        prob = cp.Problem(cp.Maximize(ce), cons + [ce <= tb])
        try:
            status = _solve(prob, f"coupling margin at gamma={gamma_c:.6g}", tol=0.5 * eps)
            # a small relative violation of the *tightened* LMIs is harmless: the tightening
            # gives the original LMIs at gamma_rec real slack, and the controller LMI is
            # verified itself
            status = _accept_scale_only(prob, status, f"coupling margin at gamma={gamma_c:.6g}")
        except SynthesisError as exc:   # numerical failure or infeasible: shrink the margins
            last = str(exc)
            say(f"tightened LMIs (alpha={alpha:.3g}, beta={beta:.3g}) failed at gamma "
                f"{gamma_c:.6g}; shrinking the margins")
            continue
        if ce.value is not None and ce.value > 0:
            # numerical check of the strict couplings S - R^-1 > 0, J3 - L3^-1 > 0
            vals = lm2.values()
            pairs = ([(vals[1], vals[0])] if pd.n else []) + list(zip(vals[3], vals[2]))
            worst = min(float(np.linalg.eigvalsh(_sym(Sx - np.linalg.inv(Rx))).min())
                        for Sx, Rx in pairs) if pairs else 1.0
            if worst > 0:
                break
            last = f"coupling not strict after the solve (min eig {worst:.3g})"
        else:
            last = f"coupling margin {ce.value}"
        say(f"tightened LMIs (alpha={alpha:.3g}, beta={beta:.3g}): {last}; shrinking the margins")
    else:
        raise SynthesisError(f"conditioning: tightened LMIs failed at gamma_c={gamma_c:.6g} "
                             f"even with alpha={alpha:.3g}, beta={beta:.3g} ({last}); "
                             "increase delta")
    return lm2.values(), {"bound": tb, "alpha": alpha, "beta": beta, "gamma_c": gamma_c,
                          "coupling_eps": float(ce.value)}


def lpv_hinf(pd: PlantData, delta=0.03, normalization="envelope", method="sdp", margin=None,
             omega_bound=None, gamma_max=1e6, progress=None):
    """Gain-scheduled H∞ controller for an LFT-LPV plant (docs/method.md §2).

    Parameters
    ----------
    pd : PlantData
        Partitioned plant (block channels first, see :class:`PlantData`).
    delta : float
        Back-off: the controller is reconstructed at γ = (1 + delta) γ_opt (>= 0).
    normalization : {'envelope', 'spec'}
        See the module docstring; 'envelope' certifies |θ_i| <= 1 with gain < γ.
    method : {'sdp', 'bisection'}
        How γ is minimised.
    margin : float, optional
        LMI strictness margin.
    omega_bound : float, optional
        Hard bound on ‖[A_K B_K; C_K D_K]‖₂ (so controller LTI-part poles are
        within |p| <= omega_bound rad/s); None: minimised but unbounded.
    gamma_max : float
    progress : callable(str), optional

    Returns
    -------
    SynthesisResult

    Raises
    ------
    InfeasibleError, SynthesisError
    """
    if not (delta >= 0 and np.isfinite(delta)):
        raise SynthesisError(f"delta must be >= 0, got {delta!r}")
    say = progress or (lambda m: None)
    t0 = time.perf_counter()
    pd_orig = pd
    pd, tscale = balance_states(pd)
    pd, _ = balance_theta_channels(pd)
    gr = minimize_gamma(pd, method=method, normalization=normalization, margin=margin,
                        gamma_max=gamma_max, progress=progress)
    t1 = time.perf_counter()
    grec = (1.0 + delta) * gr.gamma
    T_total = np.diag(1.0 / tscale)          # x_work = T_total x
    R0, S0 = gr.R, gr.S
    if delta > 0:
        say(f"conditioning at gamma = (1+{delta:g}) gamma_opt = {grec:.6g}")
        ref = ([gr.R, gr.S] if pd.n else []) + list(gr.L3) + list(gr.J3)
        (R, S, L3, J3), cinfo = _conditioned_solution(pd, grec, gr.gamma, normalization, margin,
                                                      ref_mats=ref, progress=progress)
    else:
        R, S, L3, J3 = R0, S0, gr.L3, gr.J3
        cinfo = {}
    t2 = time.perf_counter()
    say("solving the controller LMI")
    ctrl, info = reconstruct_controller(pd, R, S, L3, J3, grec, normalization=normalization,
                                        margin=None, omega_bound=omega_bound)
    t3 = time.perf_counter()
    poles = np.linalg.eigvals(ctrl.A) if ctrl.A.size else np.zeros(0)
    fastest = float(np.abs(poles).max(initial=0.0))
    say(f"controller: order {ctrl.A.shape[0]}, |Omega| = {info['omega_norm']:.4g}, "
        f"fastest LTI-part pole {fastest:.4g} rad/s, cond X_cl = {info['cond_xcl']:.3g}")
    Tfull = sla.block_diag(T_total, np.eye(ctrl.A.shape[0]))
    X_orig = _sym(Tfull.T @ info["X_cl"] @ Tfull)
    del pd_orig
    return SynthesisResult(
        controller=ctrl, gamma=grec, gamma_opt=gr.gamma, delta=float(delta),
        normalization=normalization, cond_xcl=info["cond_xcl"], cond_lcl=info["cond_lcl"],
        omega_norm=info["omega_norm"], fastest_pole=fastest,
        times={"gamma": t1 - t0, "conditioning": t2 - t1, "controller": t3 - t2,
               "total": t3 - t0},
        X_cl=X_orig, L_cl=info["L_cl"], gamma_result=gr,
        extra={**cinfo, "cond_M": info["cond_M"], "omega_minimised": info["omega_minimised"],
               "controller_lmi_margin": info["controller_lmi_margin"]})
