"""γ search: the smallest γ of the synthesis LMIs (one SDP, bisection or the single-γ fixed point)."""

from __future__ import annotations

import time

import cvxpy as cp
import numpy as np

from lpv_design.errors import InfeasibleError, SynthesisError
from lpv_design.synthesis.hinf_conditioning import scaled_theta_plant
from lpv_design.synthesis.hinf_lmi import (SynthesisLMIs, accept_scale_only, plant_scale,
                                           solve_checked, sym)
from lpv_design.synthesis.hinf_types import GammaResult, OK_STATUSES, PlantData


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
    lm = SynthesisLMIs(pd, "spec", (1e-7 * plant_scale(pd)) if margin is None else float(margin))
    prob = cp.Problem(cp.Minimize(0), lm.constraints(gamma))
    nsolve += 1
    status = solve_checked(prob, f"spec feasibility at gamma={gamma:.6g}", tol=0.5 * lm.margin)
    if status not in OK_STATUSES:
        raise SynthesisError(f"fixed point: single-gamma feasibility at the final gamma={gamma:.6g} "
                             f"returned status {status!r}")
    R, S, L3, J3 = lm.values()
    return GammaResult(gamma, R, S, L3, J3, "fixed-point", "spec", time.perf_counter() - t0,
                       nsolve, tuple(history), status)


def _contragredient(R, S):
    """T with T R T' = T^-T S T^-1 = Σ (diagonal), for x_new = T x."""
    Ls = np.linalg.cholesky(sym(S))
    Lr = np.linalg.cholesky(sym(R))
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
    eps = (1e-7 * plant_scale(pd)) if margin is None else float(margin)
    say = progress or (lambda msg: None)
    t0 = time.perf_counter()
    lm = SynthesisLMIs(pd, normalization, eps)
    extra_cons = []
    if bound is not None:
        for X in [lm.R, lm.S] * (pd.n > 0) + lm.L3 + lm.J3:
            extra_cons.append(X << bound * np.eye(X.shape[0]))
    if method == "sdp":
        g = cp.Variable(name="gamma")
        prob = cp.Problem(cp.Minimize(g), lm.constraints(g) + extra_cons + [g <= gamma_max])
        status = solve_checked(prob, "gamma minimisation", tol=0.5 * eps)
        if status in ("infeasible", "infeasible_inaccurate"):
            raise InfeasibleError(f"gain-scheduled H∞ LMIs infeasible for all gamma <= {gamma_max:g} "
                                  f"(solver CLARABEL status {status!r}, margin {eps:.3g})")
        status = accept_scale_only(prob, status, "gamma minimisation")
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
                lm2 = SynthesisLMIs(p2, normalization, eps)
                g2 = cp.Variable(name="gamma")
                cons2 = lm2.constraints(g2) + [g2 <= gamma_max]
                if bound is not None:
                    cons2 += [X << bound * np.eye(X.shape[0]) for X in [lm2.R, lm2.S] + lm2.L3 + lm2.J3]
                prob2 = cp.Problem(cp.Minimize(g2), cons2)
                st2 = solve_checked(prob2, "gamma minimisation (refined)", tol=0.5 * eps)
                nsolve += 1
                st2 = accept_scale_only(prob2, st2, "gamma minimisation (refined)")
                history.append((float(g2.value), True, st2))
                if float(g2.value) < gamma:
                    gamma, status = float(g2.value), st2
                    R2, S2, L3, J3 = lm2.values()
                    R, S = sym(Ti @ R2 @ Ti.T), sym(T.T @ S2 @ T)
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
            status = solve_checked(prob, f"feasibility at gamma={gv:.6g}", tol=0.5 * eps)
        except SynthesisError:
            # numerical failure (typically right at the feasibility boundary): counted as
            # infeasible, which can only make the returned gamma larger (every returned gamma
            # has a verified feasible solution); recorded in the history and the progress
            status = "solver_failure"
        if status in OK_STATUSES:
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
