"""Controller reconstruction (docs/method.md §2 steps 1-4) and the conditioned LMI solution it starts from."""

from __future__ import annotations

import time

import cvxpy as cp
import numpy as np
import scipy.linalg as sla

from lpv_design.errors import SynthesisError
from lpv_design.synthesis.hinf_lmi import (SynthesisLMIs, accept_scale_only, plant_scale,
                                           solve_checked, sym)
from lpv_design.synthesis.hinf_types import ControllerData, OK_STATUSES, PlantData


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
    G = sym(S - np.linalg.inv(R))
    w, V = np.linalg.eigh(G)
    if w.min() <= 0:
        raise SynthesisError(f"reconstruction: S - R^-1 not positive definite (min eig {w.min():.3g}); "
                             "the coupling [R I; I S] > 0 is not strict")
    Gh = sym((V * np.sqrt(w)) @ V.T)
    ws, Vs = np.linalg.eigh(sym(S))
    Sh = sym((Vs * np.sqrt(ws)) @ Vs.T)
    N = Gh @ Sh
    X = np.block([[S, N], [N.T, sym(S)]])
    # check the defining property inv(X)[:k,:k] == R
    err = np.abs(np.linalg.inv(X)[:k, :k] - R).max() / max(1.0, np.abs(R).max())
    if err > 1e-6:
        raise SynthesisError(f"reconstruction: completion of (S, R) inaccurate (relative error "
                             f"{err:.3g}, cond(S - R^-1) = {w.max() / w.min():.3g})")
    return sym(X), float(np.linalg.cond(np.eye(k) - R @ S))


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
        Ls = np.linalg.cholesky(sym(S))
        Lr = np.linalg.cholesky(sym(R))
        U, sig, _ = np.linalg.svd(Ls.T @ Lr)
        Tb = (U / np.sqrt(sig)).T @ Ls.T
        Tbi = np.linalg.inv(Tb)
        Pa = dict(Pa, A=Tb @ Pa["A"] @ Tbi, B1=Tb @ Pa["B1"], B2=Tb @ Pa["B2"],
                  C1=Pa["C1"] @ Tbi, C2=Pa["C2"] @ Tbi)
        S, R = sym(Tbi.T @ S @ Tbi), sym(Tb @ R @ Tb.T)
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
    Jcl = sym(Jcl)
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
    BRL = sym(T @ BRL @ T)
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
        return float(np.linalg.eigvalsh(sym(np.asarray(BRL.value))).max())

    omega_minimised = True
    O_a = None
    if margin is None:
        # (a) the largest strictness margin the closed-loop LMI admits (capped) ...
        mu = cp.Variable(name="margin")
        cap = 1e-2
        prob = cp.Problem(cp.Maximize(mu), [BRL << -mu * I_tot, mu <= cap] + norm_cons)
        status = solve_checked(prob, "controller LMI margin")
        if status == "optimal_inaccurate" and mu.value is not None and mu.value > 0:
            # the margin is only used as a target; the final solve below is verified
            status = accept_scale_only(prob, status, "controller LMI margin", rel=1e-4)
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
        status = solve_checked(prob, "controller LMI", tol=0.5 * eps * lam_min)
    except SynthesisError:
        status = "solver_failure"
    O = None
    if status in OK_STATUSES:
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
    info = {"X_cl": sym(Tfull.T @ X @ Tfull), "L_cl": Lcl,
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


def conditioned_solution(pd, gamma_rec, gamma_opt, normalization, margin, ref_mats=(),
                          bound_relax=2.0, progress=None):
    """Step 2: well-conditioned (R, S, L3, J3) with slack for the reconstruction at γ_rec.

    Solves the LMIs of a *tightened* plant (:func:`tightened_plant`, α and β
    shrunk tenfold up to three times if infeasible) at γ_c = (γ_opt + γ_rec)/2,
    maximising ε with S - R^-1 >= ε I and J3 - L3^-1 >= ε I (keeps I - RS far
    from singular) under the bounds R, S, L3, J3 <= ``bound_relax`` times the
    largest eigenvalue of a central feasible point of the same LMIs.
    """
    say = progress or (lambda m: None)
    eps = (1e-7 * plant_scale(pd)) if margin is None else float(margin)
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
        lm1 = SynthesisLMIs(pt, normalization, eps)
        prob = cp.Problem(cp.Minimize(0), lm1.constraints(gamma_c))
        try:
            accept_scale_only(prob, solve_checked(prob, "tightened feasibility"), "tightened feasibility")
        except SynthesisError as exc:
            last = str(exc)
            say(f"tightened LMIs (alpha={alpha:.3g}, beta={beta:.3g}) not solved at gamma "
                f"{gamma_c:.6g}; shrinking the margins")
            continue
        tb = bound_relax * max([float(np.linalg.eigvalsh(sym(X.value)).max()) for X in
                                ([lm1.R, lm1.S] if pd.n else []) + lm1.L3 + lm1.J3] + [1e-12])
        lm2 = SynthesisLMIs(pt, normalization, eps)
        mats = ([lm2.R, lm2.S] if pd.n else []) + lm2.L3 + lm2.J3
        ce = cp.Variable(name="coupling_eps")
        cons = lm2.constraints(gamma_c, coupling_eps=ce) + \
            [X << tb * np.eye(X.shape[0]) for X in mats]
        prob = cp.Problem(cp.Maximize(ce), cons + [ce <= tb])
        try:
            status = solve_checked(prob, f"coupling margin at gamma={gamma_c:.6g}", tol=0.5 * eps)
            # a small relative violation of the *tightened* LMIs is harmless: the tightening
            # gives the original LMIs at gamma_rec real slack, and the controller LMI is
            # verified itself
            status = accept_scale_only(prob, status, f"coupling margin at gamma={gamma_c:.6g}")
        except SynthesisError as exc:   # numerical failure or infeasible: shrink the margins
            last = str(exc)
            say(f"tightened LMIs (alpha={alpha:.3g}, beta={beta:.3g}) failed at gamma "
                f"{gamma_c:.6g}; shrinking the margins")
            continue
        if ce.value is not None and ce.value > 0:
            # numerical check of the strict couplings S - R^-1 > 0, J3 - L3^-1 > 0
            vals = lm2.values()
            pairs = ([(vals[1], vals[0])] if pd.n else []) + list(zip(vals[3], vals[2]))
            worst = min(float(np.linalg.eigvalsh(sym(Sx - np.linalg.inv(Rx))).min())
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
