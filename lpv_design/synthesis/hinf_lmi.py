"""The synthesis LMIs of docs/method.md §2 as cvxpy constraints, and their solve-and-check helpers."""

from __future__ import annotations

import cvxpy as cp
import numpy as np
import scipy.linalg as sla

from lpv_design.errors import SynthesisError
from lpv_design.sdp import solve_clarabel
from lpv_design.synthesis.hinf_types import OK_STATUSES, PlantData, null_space


def sym(X):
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


def solve_checked(prob, what, tol=None, **extra):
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


def accept_scale_only(prob, status, what, rel=1e-6):
    """Accept 'optimal_inaccurate' for solves whose *value* is used only as a scale/bound.

    The relative constraint violation must still be below ``rel``; the solution
    matrices of such solves are never used as certificates.
    """
    if status in OK_STATUSES:
        return "optimal"
    if status == "optimal_inaccurate" and _worst_violation(prob, relative=True) <= rel:
        return "optimal_inaccurate"
    raise SynthesisError(f"{what}: solver CLARABEL returned status {status!r} (relative "
                         f"violation {_worst_violation(prob, relative=True) if prob.value is not None else float('nan'):.3g})")


def plant_scale(pd):
    return max(1.0, np.abs(pd.A).max(initial=0), np.abs(pd.B).max(initial=0),
               np.abs(pd.C).max(initial=0), np.abs(pd.D).max(initial=0))


# --------------------------------------------------------------------------- LMIs
class SynthesisLMIs:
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
            cons.append(sym(Q) << -eps * np.eye(N.shape[1]))
        ce = 0.0 if coupling_eps is None else coupling_eps
        if n:
            cons.append(sym(cp.bmat([[R, np.eye(n)], [np.eye(n), S - ce * np.eye(n)]])) >> 0)
        for Li, Ji in zip(self.L3, self.J3):
            r = Li.shape[0]
            cons.append(sym(cp.bmat([[Li, np.eye(r)], [np.eye(r), Ji - ce * np.eye(r)]])) >> 0)
        return cons

    def values(self):
        R = sym(self.R.value) if self.pd.n else np.zeros((0, 0))
        S = sym(self.S.value) if self.pd.n else np.zeros((0, 0))
        return (R, S, tuple(sym(v.value) for v in self.L3), tuple(sym(v.value) for v in self.J3))
