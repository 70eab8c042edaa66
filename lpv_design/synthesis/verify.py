"""Verification of a synthesised gain-scheduled controller (independent of the synthesis).

Given a generalised plant and a controller (two LFTs, e.g. read from files),
form the closed loop ``Fl(P, K)`` with :func:`lpv_design.lft.star` and check

1. frozen-parameter closed loops are stable on a dense θ grid (vertices
   included) and their H∞ norm from (Δ-inputs, d) to (Δ-outputs, e) is <= γ;
2. an independent *analysis* LMI on the closed-loop LFT (constant scaling
   commuting with Θ, one full symmetric block per parameter, bounded-real
   lemma in the envelope normalisation of :mod:`lpv_hinf`): the smallest
   γ_analysis, plus a max-margin feasibility certificate at γ·(1 + rtol)
   re-checked with numpy eigenvalues;
3. a time-varying simulation with θ(t) switching randomly and fast inside
   the envelope: the state stays bounded and the analysis Lyapunov function
   V = x'Xx never increases over a switching segment (zero input).
"""

from __future__ import annotations

import itertools
import time
from dataclasses import dataclass, field

import cvxpy as cp
import numpy as np
import scipy.linalg as sla

from lpv_design.errors import SynthesisError
from lpv_design.lft import LFTSystem
from lpv_design.sdp import solve_clarabel
from lpv_design.synthesis.lpv_hinf import balance_matrices, close_upper, theta_matrix
from lpv_design.synthesis.plant import GeneralizedPlant, closed_loop, open_uncertainty
from lpv_design.synthesis.riccati import hinf_norm

__all__ = ["VerificationReport", "verify_controller", "analysis_lmi", "frozen_grid_check",
           "switching_simulation"]


@dataclass(frozen=True)
class VerificationReport:
    """Outcome of :func:`verify_controller` (all numbers measured, none copied).

    Attributes
    ----------
    gamma : float
        Level being verified.
    grid_points : int
    all_stable : bool
    max_frozen_gain : float
        Largest frozen-point H∞ norm over the grid.
    worst_point : dict
        Normalised θ where it occurs.
    max_closed_loop_pole : float
        Largest |λ| of the frozen closed-loop A over the grid (rad/s).
    max_controller_pole : float
        Largest |λ| of the frozen controller A over the grid (rad/s).
    analysis_gamma : float
        Smallest γ certified by the analysis LMI (bisection, rtol).
    analysis_certified : bool
        Max-margin feasibility of the analysis LMI at γ (1 + rtol), re-checked
        with numpy eigenvalues.
    analysis_margin : float
        -max eig of the analysis LMI matrix at the certificate (absolute).
    sim_max_growth : float
        max_t ‖x(t)‖ / ‖x(0)‖ in the switching simulation.
    sim_v_monotone : bool
        V = x' X x non-increasing on every segment (relative slack 1e-9).
    passed : bool
    """

    gamma: float
    grid_points: int
    all_stable: bool
    max_frozen_gain: float
    worst_point: dict
    max_closed_loop_pole: float
    max_controller_pole: float
    analysis_gamma: float
    analysis_certified: bool
    analysis_margin: float
    sim_max_growth: float
    sim_final_ratio: float
    sim_v_monotone: bool
    rtol: float
    times: dict = field(default_factory=dict)
    simulated: bool = True

    @property
    def passed(self):
        return bool(self.all_stable and self.max_frozen_gain <= self.gamma * (1 + self.rtol)
                    and self.analysis_gamma <= self.gamma * (1 + self.rtol)
                    and self.analysis_certified and self.sim_v_monotone
                    and (np.isfinite(self.sim_max_growth) or not self.simulated))

    def as_dict(self):
        return {"gamma": self.gamma, "grid_points": self.grid_points,
                "all_stable": self.all_stable, "max_frozen_gain": self.max_frozen_gain,
                "worst_point": self.worst_point, "max_closed_loop_pole": self.max_closed_loop_pole,
                "max_controller_pole": self.max_controller_pole,
                "analysis_gamma": self.analysis_gamma,
                "analysis_certified": self.analysis_certified,
                "analysis_margin": self.analysis_margin, "sim_max_growth": self.sim_max_growth,
                "sim_final_ratio": self.sim_final_ratio, "sim_v_monotone": self.sim_v_monotone,
                "passed": self.passed, "times": self.times}


def _theta_grid(k, n):
    pts = np.linspace(-1.0, 1.0, n)
    return [np.array(p) for p in itertools.product(pts, repeat=k)] if k else [np.zeros(0)]


def _close(sys: LFTSystem, theta):
    """Frozen (A, B, C, D) of an LFT whose blocks are all scheduling, at normalised θ."""
    if not sys.blocks:
        return sys.A, sys.B, sys.C, sys.D
    f = sys.close({b.name: float(t) for b, t in zip(sys.blocks, theta)}, normalised=True)
    return f.A, f.B, f.C, f.D


def frozen_grid_check(cl: LFTSystem, controller: LFTSystem | None = None, n=9):
    """Frozen closed loops on an ``n^k`` grid of normalised θ (k scheduling blocks).

    Parameters
    ----------
    cl : LFTSystem
        Closed loop whose blocks are all scheduling (uncertainty opened).
    controller : LFTSystem, optional
        For the largest frozen controller pole.
    n : int
        Points per parameter (odd n includes the centre; ±1 always included).

    Returns
    -------
    dict with grid_points, all_stable, max_gain, worst_point, max_cl_pole, max_k_pole
    """
    names = [b.name for b in cl.blocks]
    worst, where, stable = -np.inf, None, True
    max_cl, max_k = 0.0, 0.0
    grid = _theta_grid(len(names), n)
    for th in grid:
        A, B, C, D = _close(cl, th)
        ev = np.linalg.eigvals(A) if A.size else np.zeros(0)
        max_cl = max(max_cl, float(np.abs(ev).max(initial=0.0)))
        if ev.size and ev.real.max() >= 0:
            stable = False
            g = np.inf
        else:
            g = hinf_norm(A, B, C, D)
        if g > worst:
            worst, where = g, dict(zip(names, th.tolist()))
        if controller is not None and controller.nstates:
            Ak = _close(controller, th)[0]
            max_k = max(max_k, float(np.abs(np.linalg.eigvals(Ak)).max(initial=0.0)))
    return {"grid_points": len(grid), "all_stable": stable, "max_gain": float(worst),
            "worst_point": where, "max_cl_pole": max_cl, "max_k_pole": max_k}


def _analysis_matrix(A, B, C, D, sizes, X, Ls, gamma, nd, ne):
    """The analysis LMI matrix (cvxpy or numpy, depending on X/Ls)."""
    rt = sum(sizes)
    lib = cp if isinstance(X, cp.Expression) else None
    if lib is None:
        L = sla.block_diag(*Ls) if Ls else np.zeros((0, 0))
    else:
        L = cp.bmat([[Ls[i] if i == j else np.zeros((sizes[i], sizes[j]))
                      for j in range(len(sizes))] for i in range(len(sizes))]) if Ls else None
    Bt, B1 = B[:, :rt], B[:, rt:]
    Ct, C1 = C[:rt], C[rt:]
    Dtt, Dt1, D1t, D11 = D[:rt, :rt], D[:rt, rt:], D[rt:, :rt], D[rt:, rt:]
    n = A.shape[0]
    Z = np.zeros
    blocks = [
        [A.T @ X + X @ A, X @ Bt, X @ B1, Ct.T @ L if rt else Z((n, 0)), C1.T],
        [Bt.T @ X, -L if rt else Z((0, 0)), Z((rt, nd)), Dtt.T @ L if rt else Z((0, 0)), D1t.T],
        [B1.T @ X, Z((nd, rt)), -gamma * np.eye(nd), Dt1.T @ L if rt else Z((nd, 0)), D11.T],
        [L @ Ct if rt else Z((0, n)), L @ Dtt if rt else Z((0, 0)), L @ Dt1 if rt else Z((0, nd)),
         -L if rt else Z((0, 0)), Z((rt, ne))],
        [C1, D1t, D11, Z((ne, rt)), -gamma * np.eye(ne)],
    ]
    keep = [i for i, s in enumerate([n, rt, nd, rt, ne]) if s > 0]
    rows = [[blocks[i][j] for j in keep] for i in keep]
    if lib is None:
        return np.block(rows)
    return cp.bmat(rows)


def _coordinates(A, B, C):
    """State transform T (x = T x_b) for the analysis SDP: square-root balanced realisation
    of (A, B, C) when A is Hurwitz and the Gramians are definite, else diagonal balancing."""
    n = A.shape[0]
    if n and np.linalg.eigvals(A).real.max() < 0:
        try:
            Wc = sla.solve_continuous_lyapunov(A, -B @ B.T)
            Wo = sla.solve_continuous_lyapunov(A.T, -C.T @ C)
            Lc = np.linalg.cholesky((Wc + Wc.T) / 2)
            Lo = np.linalg.cholesky((Wo + Wo.T) / 2)
            _, sv, vt = np.linalg.svd(Lo.T @ Lc)
            if sv.min() > 1e-12 * sv.max():
                T = Lc @ vt.T @ np.diag(sv ** -0.5)
                Ti = np.linalg.inv(T)
                return Ti @ A @ T, Ti @ B, C @ T, T
        except np.linalg.LinAlgError:
            pass
    Ab, Bb, Cb, t = balance_matrices(A, B, C, max_log2=20)
    return Ab, Bb, Cb, np.diag(t)


def _certificate(A, B, C, D, sizes, gamma, nd, ne):
    """Max-margin analysis LMI at fixed γ; returns (certified, margin, X, L) re-checked by numpy."""
    n = A.shape[0]
    mu = cp.Variable()
    X = cp.Variable((n, n), symmetric=True)
    Ls = [cp.Variable((r, r), symmetric=True) for r in sizes]
    M = _analysis_matrix(A, B, C, D, sizes, X, Ls, gamma, nd, ne)
    N = M.shape[0]
    cons = [(M + M.T) / 2 << -mu * np.eye(N), mu <= 1.0, X >> 0]
    cons += [Li >> 0 for Li in Ls]
    prob = cp.Problem(cp.Maximize(mu), cons)
    try:
        solve_clarabel(prob, f"analysis LMI at gamma={gamma:.6g}")
    except SynthesisError:
        return False, float("nan"), None, None
    if prob.status not in ("optimal", "optimal_inaccurate") or mu.value is None:
        return False, float("nan"), None, None
    Xv = (X.value + X.value.T) / 2
    Lv = [(Li.value + Li.value.T) / 2 for Li in Ls]
    Mv = _analysis_matrix(A, B, C, D, sizes, Xv, Lv, gamma, nd, ne)
    top = float(np.linalg.eigvalsh((Mv + Mv.T) / 2).max())
    pos = min([float(np.linalg.eigvalsh(Xv).min())] +
              [float(np.linalg.eigvalsh(l).min()) for l in Lv])
    return bool(top < 0 and pos > 0), -top, Xv, Lv


def analysis_lmi(cl: LFTSystem, gamma_check, lower=0.0, rtol=5e-3, max_expand=12):
    """Scaled bounded-real analysis of a closed-loop LFT (all blocks scheduling).

    Certifies γ when X > 0 and L = blockdiag(L_i) (L_i full symmetric, r_i x r_i,
    > 0) exist with

    ``[[A'X+XA, XBθ, XB1, Cθ'L, C1'], [., -L, 0, Dθθ'L, D1θ'], [., ., -γI, Dθ1'L, D11'],
    [., ., ., -L, 0], [., ., ., ., -γI]] < 0``,

    i.e. for every θ(t) with |θ_i(t)| <= 1 the loop is exponentially stable and the
    L2 gain inputs -> outputs is below γ. Each test solves the max-margin
    feasibility problem at fixed γ with Clarabel and re-checks the solution with
    numpy eigenvalues (a failed or inaccurate solve counts as "not certified").
    The smallest certified γ is found by bisection between ``lower`` (e.g. the
    largest frozen-point gain, a valid lower bound) and ``gamma_check``.

    Parameters
    ----------
    cl : LFTSystem
    gamma_check : float
        Level to certify first (the claim, with its tolerance).
    lower : float
        Known lower bound of the analysis γ.
    rtol : float
        Relative accuracy of the bisection.
    max_expand : int
        If ``gamma_check`` is not certified, γ is multiplied by 1.5 up to this
        many times to report the level that is.

    Returns
    -------
    dict with 'gamma' (smallest certified γ, inf if none), 'certified' (at
    gamma_check), 'cert_margin', 'X' (Lyapunov matrix of the certificate at
    gamma_check in the original state coordinates, or None), 'solves'.
    """
    if any(not b.is_scheduling for b in cl.blocks):
        raise SynthesisError("analysis_lmi: open the uncertainty blocks first (open_uncertainty)")
    sizes = [b.size for b in cl.blocks]
    # well-conditioned state coordinates x = T x_b (numerics only; the LMI is solved from
    # scratch there and X is mapped back): balanced realisation of the θ = 0 loop
    A, B, C, T = _coordinates(cl.A, cl.B, cl.C)
    D = cl.D
    nd, ne = cl.ninputs, cl.noutputs
    Ti = np.linalg.inv(T).T        # V = x_b' X_b x_b = x' T^-T X_b T^-1 x
    solves = 1
    ok, margin, X, _ = _certificate(A, B, C, D, sizes, gamma_check, nd, ne)
    out = {"certified": ok, "cert_margin": margin, "X": Ti @ X @ Ti.T if ok else None}
    if ok:
        hi, lo = gamma_check, max(0.0, float(lower))
    else:
        lo, hi = gamma_check, gamma_check
        for _ in range(max_expand):
            hi *= 1.5
            solves += 1
            if _certificate(A, B, C, D, sizes, hi, nd, ne)[0]:
                break
        else:
            return {**out, "gamma": float("inf"), "solves": solves}
    while hi - lo > rtol * hi:
        mid = 0.5 * (lo + hi)
        solves += 1
        if _certificate(A, B, C, D, sizes, mid, nd, ne)[0]:
            hi = mid
        else:
            lo = mid
    return {**out, "gamma": float(hi), "solves": solves}


def switching_simulation(cl: LFTSystem, X=None, t_end=5.0, dwell=0.02, seed=0, n_init=2):
    """Zero-input response with θ(t) piecewise constant, switching every ``dwell`` s.

    Each segment uses a fresh uniform random θ in [-1, 1]^k (vertices with
    probability 1/2), propagated exactly with the matrix exponential.

    Returns
    -------
    dict with 'max_growth' (max ‖x(t)‖/‖x(0)‖ at switching instants, worst over
    initial states), 'final_ratio', 'v_monotone' (V = x'Xx non-increasing per
    segment, if X given), 'segments'.
    """
    rng = np.random.default_rng(seed)
    k = len(cl.blocks)
    sizes = tuple(b.size for b in cl.blocks)
    nseg = int(np.ceil(t_end / dwell))
    max_growth, final, mono = 0.0, 0.0, True
    for _ in range(n_init):
        x = rng.standard_normal(cl.nstates)
        x0n = np.linalg.norm(x)
        for _s in range(nseg):
            if rng.random() < 0.5:
                th = rng.choice([-1.0, 1.0], size=k)
            else:
                th = rng.uniform(-1.0, 1.0, size=k)
            A = close_upper(cl.A, cl.B, cl.C, cl.D, theta_matrix(sizes, th))[0]
            Phi = sla.expm(A * dwell)
            xn = Phi @ x
            if X is not None:
                v0, v1 = x @ X @ x, xn @ X @ xn
                if v1 > v0 * (1 + 1e-9) + 1e-300:
                    mono = False
            x = xn
            max_growth = max(max_growth, np.linalg.norm(x) / x0n)
        final = max(final, np.linalg.norm(x) / x0n)
    return {"max_growth": float(max_growth), "final_ratio": float(final), "v_monotone": mono,
            "segments": nseg * n_init}


def verify_controller(plant: GeneralizedPlant, controller: LFTSystem, gamma, n_grid=9, rtol=1e-3,
                      simulate=True, seed=0, theta_range=1.0, progress=None):
    """Verify a scheduled controller on its generalised plant (public entry point).

    Parameters
    ----------
    plant : GeneralizedPlant
    controller : LFTSystem
        Inputs = plant measured outputs, outputs = plant control inputs, blocks
        matching the plant's scheduling blocks.
    gamma : float
        Claimed level (the synthesis result's ``gamma``).
    n_grid : int
        Grid points per scheduling parameter.
    rtol : float
        Relative tolerance of the γ comparisons.
    simulate : bool
        Run the switching simulation.
    seed : int
    theta_range : float
        Verify over |θ_i| <= theta_range (1: the envelope; 1/γ for a controller
        designed in the ``spec`` normalisation, whose certificate covers only
        ‖Θ‖ <= 1/γ).

    Returns
    -------
    VerificationReport
    """
    say = progress or (lambda m: None)
    t0 = time.perf_counter()
    cl = open_uncertainty(closed_loop(plant, controller))
    if theta_range != 1.0:
        # verify over |θ| <= theta_range: θ = theta_range θ~ with |θ~| <= 1
        nb = cl.n_block_in
        B, D = cl.B.copy(), cl.D.copy()
        B[:, :nb] *= theta_range
        D[:, :nb] *= theta_range
        cl = cl.with_matrices(cl.A, B, cl.C, D)
    say(f"verify: frozen grid {n_grid}^{len(cl.blocks)}")
    fg = frozen_grid_check(cl, controller, n_grid)
    t1 = time.perf_counter()
    say("verify: analysis LMI")
    an = analysis_lmi(cl, gamma_check=gamma * (1 + rtol),
                      lower=fg["max_gain"] if np.isfinite(fg["max_gain"]) else 0.0)
    t2 = time.perf_counter()
    if simulate:
        say("verify: switching simulation")
        sim = switching_simulation(cl, an.get("X"), seed=seed)
    else:
        sim = {"max_growth": float("nan"), "final_ratio": float("nan"), "v_monotone": True}
    t3 = time.perf_counter()
    return VerificationReport(
        gamma=float(gamma), grid_points=fg["grid_points"], all_stable=fg["all_stable"],
        max_frozen_gain=fg["max_gain"], worst_point=fg["worst_point"],
        max_closed_loop_pole=fg["max_cl_pole"], max_controller_pole=fg["max_k_pole"],
        analysis_gamma=an["gamma"], analysis_certified=an["certified"],
        analysis_margin=an["cert_margin"], sim_max_growth=sim["max_growth"],
        sim_final_ratio=sim["final_ratio"], sim_v_monotone=sim["v_monotone"] and an["X"] is not None,
        rtol=rtol, times={"grid": t1 - t0, "analysis": t2 - t1, "simulation": t3 - t2},
        simulated=bool(simulate))
