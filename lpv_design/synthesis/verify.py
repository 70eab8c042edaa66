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
import warnings
from dataclasses import dataclass, field

import cvxpy as cp
import numpy as np
import scipy.linalg as sla

from lpv_design.errors import SynthesisError
from lpv_design.lft import LFTSystem
from lpv_design.synthesis.lpv_hinf import close_upper, theta_matrix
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
        Minimal γ of the analysis LMI.
    analysis_certified : bool
        Max-margin feasibility of the analysis LMI at γ (1 + rtol), re-checked
        with numpy eigenvalues.
    analysis_margin : float
        That margin (relative to blockdiag(X, L, γI, ...)).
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

    @property
    def passed(self):
        return bool(self.all_stable and self.max_frozen_gain <= self.gamma * (1 + self.rtol)
                    and self.analysis_gamma <= self.gamma * (1 + self.rtol)
                    and self.analysis_certified and self.sim_v_monotone
                    and np.isfinite(self.sim_max_growth))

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


def analysis_lmi(cl: LFTSystem, gamma_check=None, margin=1e-9):
    """Scaled bounded-real analysis of a closed-loop LFT (all blocks scheduling).

    Finds X > 0 and L = blockdiag(L_i), L_i full symmetric (r_i x r_i) > 0,
    minimising γ such that for all |θ_i(t)| <= 1 the L2 gain inputs -> outputs
    is below γ (and the loop is exponentially stable):

    ``[[A'X+XA, XBθ, XB1, Cθ'L, C1'], [., -L, 0, Dθθ'L, D1θ'], [., ., -γI, Dθ1'L, D11'],
    [., ., ., -L, 0], [., ., ., ., -γI]] < 0``.

    Parameters
    ----------
    cl : LFTSystem
    gamma_check : float, optional
        Also solve the max-margin feasibility problem at this γ and re-check the
        certificate with numpy (eigenvalues of the LMI matrix and of X, L).
    margin : float
        Strictness margin of the γ minimisation.

    Returns
    -------
    dict with 'gamma' (minimal γ), 'status', and if ``gamma_check``:
    'certified' (bool), 'cert_margin', 'X' (the certificate's X).
    """
    if any(not b.is_scheduling for b in cl.blocks):
        raise SynthesisError("analysis_lmi: open the uncertainty blocks first (open_uncertainty)")
    sizes = [b.size for b in cl.blocks]
    A, B, C, D = cl.A, cl.B, cl.C, cl.D
    n, nd, ne = cl.nstates, cl.ninputs, cl.noutputs
    X = cp.Variable((n, n), symmetric=True)
    Ls = [cp.Variable((r, r), symmetric=True) for r in sizes]
    g = cp.Variable()
    M = _analysis_matrix(A, B, C, D, sizes, X, Ls, g, nd, ne)
    N = M.shape[0]
    cons = [(M + M.T) / 2 << -margin * np.eye(N), X >> margin * np.eye(n)]
    cons += [Li >> margin * np.eye(Li.shape[0]) for Li in Ls]
    prob = cp.Problem(cp.Minimize(g), cons)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        prob.solve(solver=cp.CLARABEL)
    if prob.status not in ("optimal", "optimal_inaccurate"):
        raise SynthesisError(f"analysis LMI: solver CLARABEL returned status {prob.status!r}")
    out = {"gamma": float(g.value), "status": prob.status}
    if gamma_check is None:
        return out
    # max-margin certificate at gamma_check, margin relative to the scale of the minimal-γ
    # solution: M <= -mu * blockdiag(X0, L0, γI, L0, γI) (X0, L0 fixed numbers), X >= 0
    X0 = (X.value + X.value.T) / 2
    L0 = [(l.value + l.value.T) / 2 for l in Ls]
    W = sla.block_diag(*([X0] + L0 + [gamma_check * np.eye(nd)] + L0 + [gamma_check * np.eye(ne)]))
    keep = np.r_[np.arange(n), n + np.arange(sum(sizes)), n + sum(sizes) + np.arange(nd),
                 n + sum(sizes) + nd + np.arange(sum(sizes)), n + 2 * sum(sizes) + nd + np.arange(ne)]
    W = W[np.ix_(keep, keep)]
    wmin = float(np.linalg.eigvalsh(W).min())
    mu = cp.Variable()
    X2 = cp.Variable((n, n), symmetric=True)
    L2 = [cp.Variable((r, r), symmetric=True) for r in sizes]
    M2 = _analysis_matrix(A, B, C, D, sizes, X2, L2, gamma_check, nd, ne)
    cons2 = [(M2 + M2.T) / 2 << -mu * W, X2 >> 1e-3 * wmin * np.eye(n), mu <= 1.0]
    cons2 += [Li >> 1e-3 * wmin * np.eye(Li.shape[0]) for Li in L2]
    prob2 = cp.Problem(cp.Maximize(mu), cons2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        prob2.solve(solver=cp.CLARABEL)
    if prob2.status not in ("optimal", "optimal_inaccurate") or mu.value is None:
        return {**out, "certified": False, "cert_margin": float("nan"), "X": None}
    Xv = (X2.value + X2.value.T) / 2
    Lv = [(Li.value + Li.value.T) / 2 for Li in L2]
    Mv = _analysis_matrix(A, B, C, D, sizes, Xv, Lv, gamma_check, nd, ne)
    top = float(np.linalg.eigvalsh((Mv + Mv.T) / 2).max())
    pos = min([float(np.linalg.eigvalsh(Xv).min())] + [float(np.linalg.eigvalsh(l).min()) for l in Lv])
    certified = bool(top < 0 and pos > 0)
    return {**out, "certified": certified, "cert_margin": -top, "X": Xv, "L": Lv}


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
    an = analysis_lmi(cl, gamma_check=gamma * (1 + rtol))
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
        rtol=rtol, times={"grid": t1 - t0, "analysis": t2 - t1, "simulation": t3 - t2})
