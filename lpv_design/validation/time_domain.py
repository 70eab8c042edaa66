"""Time-domain (in)validation over a finite horizon with measured, time-varying scheduling.

Discrete-time LFT setting of docs/method.md §5 (paper 2, Eq. 12)::

    xi_t = (Delta eta)_t,
    x_{t+1} = A_t x_t + B_xi,t xi_t + B_u,t u_t
    eta_t   = C_eta,t x_t + D_eta,xi xi_t + D_eta,u u_t
    y_t     = C_y,t x_t + D_y,xi xi_t + D_y,u u_t + W_w w_t

where ``(A_t, B_t, C_t, D_t)`` is the plant LFT with its scheduling blocks
closed at the *measured* ``theta(t)`` and discretised with a zero-order hold
(one frozen discretisation per sample, cached). ``Delta`` is a causal,
linear time-varying operator with ``||Delta|| <= gamma W_Delta``
(one full block over all uncertainty channels: for structured models this
relaxes the structure, which keeps every invalidation certificate valid),
``w`` an unknown noise with ``sum_t ||w_t||^2 <= gamma^2``. The initial
state ``x_0`` is unknown (free).

Unknowns ``v = [x_0; xi_0; ...; xi_{T-1}]`` and ``x = [v; 1]``. A causal
``Delta`` with gain ``<= gamma`` mapping ``eta`` to ``xi`` on the horizon
exists iff every truncation satisfies
``sum_{t<=tau} ||xi_t||^2 <= gamma^2 sum_{t<=tau} ||eta_t||^2``
(Poolla et al. 1994). With the truncations at ``K`` points and the noise
bound, the S-procedure certificate of invalidation at level ``g = gamma^2``
is one LMI in ``K + 1`` multipliers ``mu >= 0``::

    sum_k mu_k (Xi_k - g H_k) + mu_w (W - g E) > 0.

Solvers:

* :func:`gamma_noncausal`: only the whole-horizon truncation (``K = 1``);
  the best level is a generalised eigenvalue maximised over one multiplier
  ratio (golden section) -- exact for the non-causal relaxation, and a valid
  lower bound for the causal level.
* :func:`certificate_at`: the LMI feasibility problem at one level, solved by
  a cutting-plane (Kelley) method on ``max_mu lambda_min(sum mu_a P_a)``:
  the LMI has dimension ``n + T n_xi + 1`` but only ``K + 1`` variables, and
  an interior-point solve (CLARABEL) of the same LMI forms a dense
  ``d x d`` Hessian with ``d = N(N+1)/2`` (9 s at N = 80, 139 s at N = 120
  measured), so it is used only as the cross-check on small horizons.
* :func:`gamma_causal`: the gamma-minimising version, bisection on
  :func:`certificate_at` between the non-causal level and an explicit
  witness.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from lpv_design.discretize import zoh
from lpv_design.errors import DataError
from lpv_design.sdp import SOLVED, solve_clarabel
from lpv_design.validation.certificate import ValidationSolverError
from lpv_design.validation.exact_levels import pencil_level


@dataclass(frozen=True)
class HorizonProblem:
    """Stacked affine maps of the unknowns over the horizon.

    Attributes
    ----------
    Lxi : ndarray (T, n_xi, N)
        ``xi_t = Lxi[t] x`` (normalised by ``W_Delta``).
    Leta : ndarray (T, n_eta, N)
    Lw : ndarray (T, ny, N)
        Normalised noise ``w_t / W_w``.
    n_states : int
    dt : float
    """

    Lxi: np.ndarray
    Leta: np.ndarray
    Lw: np.ndarray
    n_states: int
    dt: float

    @property
    def T(self):
        return self.Lxi.shape[0]

    @property
    def N(self):
        return self.Lxi.shape[2]


def horizon_problem(lft, u, y, schedule, dt, wdelta=1.0, wnoise=1.0):
    """Build the finite-horizon problem from data and the measured scheduling.

    Parameters
    ----------
    lft : LFTSystem
        Continuous-time plant with scheduling and uncertainty blocks.
    u : ndarray (T,) or (T, nu)
        Input deviations from trim [SI], held over each sample.
    y : ndarray (T,) or (T, ny)
        Output deviations from trim [SI].
    schedule : dict name -> ndarray (T,)
        Measured physical scheduling values per sample.
    dt : float
        Sample time [s].
    wdelta : float
        ``W_Delta`` (gain bound of the uncertainty at gamma = 1).
    wnoise : float
        ``W_w``: bound on the noise energy ``sqrt(sum_t ||w_t||^2)`` at gamma = 1.

    Returns
    -------
    HorizonProblem
    """
    u = np.asarray(u, float)
    y = np.asarray(y, float)
    u = u[:, None] if u.ndim == 1 else u
    y = y[:, None] if y.ndim == 1 else y
    T = u.shape[0]
    if y.shape[0] != T:
        raise DataError(f"u has {T} samples, y has {y.shape[0]}")
    if not (wnoise > 0 and np.isfinite(wnoise)):
        raise ValueError(f"wnoise must be > 0, got {wnoise!r}")
    sched = {}
    for b in lft.scheduling_blocks:
        if b.name not in schedule:
            raise DataError(f"no measured values for scheduling block {b.name!r}")
        v = np.asarray(schedule[b.name], float)
        if v.shape != (T,):
            raise DataError(f"schedule[{b.name!r}] has shape {v.shape}, expected ({T},)")
        sched[b.name] = v
    cache = {}

    def frozen(t):
        key = tuple(round(float(sched[k][t]), 9) for k in sorted(sched))
        if key not in cache:
            sys = lft.close({k: sched[k][t] for k in sched}) if sched else lft
            Ad, Bd = zoh(np.asarray(sys.A, float), np.asarray(sys.B, float), dt)
            cache[key] = (Ad, Bd, np.asarray(sys.C, float), np.asarray(sys.D, float),
                          sys.n_block_in, sys.n_block_out)
        return cache[key]

    return horizon_problem_discrete([frozen(t) for t in range(T)], u, y, dt, wdelta, wnoise)


def horizon_problem_discrete(steps, u, y, dt, wdelta=1.0, wnoise=1.0):
    """Finite-horizon problem from per-sample discrete matrices.

    Parameters
    ----------
    steps : sequence of (Ad, Bd, C, D, n_xi, n_eta)
        Discrete model of sample ``t`` (block channels first), e.g. the exact
        sampled structure of a simulator (see
        :func:`lpv_design.problems.validation_cases.paper_lpv_sim_steps`).
    u, y, dt, wdelta, wnoise
        As :func:`horizon_problem`.
    """
    u = np.asarray(u, float)
    y = np.asarray(y, float)
    u = u[:, None] if u.ndim == 1 else u
    y = y[:, None] if y.ndim == 1 else y
    T = u.shape[0]
    if len(steps) != T or y.shape[0] != T:
        raise DataError(f"{len(steps)} models, {T} inputs and {y.shape[0]} outputs: lengths differ")
    if not (wnoise > 0 and np.isfinite(wnoise)):
        raise ValueError(f"wnoise must be > 0, got {wnoise!r}")

    def frozen(t):
        return steps[t]

    A0 = frozen(0)
    n, nxi, neta = A0[0].shape[0], A0[4], A0[5]
    ny = A0[2].shape[0] - neta
    if ny != y.shape[1] or A0[1].shape[1] - nxi != u.shape[1]:
        raise DataError(f"data have {u.shape[1]} inputs/{y.shape[1]} outputs, model "
                        f"{A0[1].shape[1] - nxi}/{ny}")
    N = n + T * nxi + 1
    Psi = np.zeros((n, N))
    Psi[:, :n] = np.eye(n)            # x_t = Psi x (affine part in the last column)
    Lxi = np.zeros((T, nxi, N))
    Leta = np.zeros((T, neta, N))
    Lw = np.zeros((T, ny, N))
    for t in range(T):
        Ad, Bd, C, D, _, _ = frozen(t)
        Bxi, Bu = Bd[:, :nxi] * wdelta, Bd[:, nxi:]
        Ceta, Cy = C[:neta], C[neta:]
        Dexi, Deu = D[:neta, :nxi] * wdelta, D[:neta, nxi:]
        Dyxi, Dyu = D[neta:, :nxi] * wdelta, D[neta:, nxi:]
        S = np.zeros((nxi, N))
        S[:, n + t * nxi:n + (t + 1) * nxi] = np.eye(nxi)
        Lxi[t] = S
        Leta[t] = Ceta @ Psi + Dexi @ S
        Leta[t][:, -1] += Deu @ u[t]
        yhat = Cy @ Psi + Dyxi @ S
        yhat[:, -1] += Dyu @ u[t]
        Lw[t] = -yhat / wnoise
        Lw[t][:, -1] += y[t] / wnoise
        Psi = Ad @ Psi + Bxi @ S
        Psi[:, -1] += Bu @ u[t]
    return HorizonProblem(Lxi, Leta, Lw, n, dt)


def _forms(prob, points):
    """Xi_k, H_k at truncation end points (indices), W, E."""
    N = prob.N
    ends = sorted(set(int(p) for p in points) | {prob.T - 1})
    Xi, H = [], []
    cx = np.zeros((N, N))
    ch = np.zeros((N, N))
    start = 0
    for e in ends:
        Lx = prob.Lxi[start:e + 1].reshape(-1, N)
        Le = prob.Leta[start:e + 1].reshape(-1, N)
        cx = cx + Lx.T @ Lx
        ch = ch + Le.T @ Le
        Xi.append(cx.copy())
        H.append(ch.copy())
        start = e + 1
    Lw = prob.Lw.reshape(-1, N)
    W = Lw.T @ Lw
    E = np.zeros((N, N))
    E[-1, -1] = 1.0
    return Xi, H, W, E, ends


@dataclass(frozen=True)
class TimeDomainResult:
    """Outcome of the time-domain test.

    Attributes
    ----------
    gamma : float
        Certified lower bound of the validation level.
    gamma_upper : float
        Level of an explicit causal witness (``inf`` if none found).
    invalidated : bool
        ``gamma > 1 + tol``.
    method : str
    horizon : int
        Samples ``T``.
    lmi_size : int
        Dimension ``N = n + T n_xi + 1`` of the LMI.
    n_multipliers : int
    solve_time_s : float
    """

    gamma: float
    gamma_upper: float
    invalidated: bool
    method: str
    horizon: int
    lmi_size: int
    n_multipliers: int
    solve_time_s: float
    tol: float = 1e-3


def gamma_noncausal(prob, iters=60):
    """Exact level of the non-causal relaxation (whole-horizon truncation only).

    Returns
    -------
    (float, float, ndarray)
        Certified level, explicit-witness level (non-causal), witness ``x``.
    """
    Xi, H, W, E, _ = _forms(prob, [])
    Xi, H = Xi[-1], H[-1]

    def level(r):
        s = 1.0 / (1.0 + math.exp(-r))
        g, x = pencil_level((s * Xi + (1 - s) * W)[None], (s * H + (1 - s) * E)[None])
        return g[0], x[0]

    phi = (math.sqrt(5) - 1) / 2
    lo, hi = -30.0, 30.0
    a, b = hi - phi * (hi - lo), lo + phi * (hi - lo)
    fa, fb = level(a)[0], level(b)[0]
    for _ in range(iters):
        if fa >= fb:
            hi, b, fb = b, a, fa
            a = hi - phi * (hi - lo)
            fa = level(a)[0]
        else:
            lo, a, fa = a, b, fb
            b = lo + phi * (hi - lo)
            fb = level(b)[0]
    g, x = level(a if fa >= fb else b)
    g = max(g, 0.0)
    return math.sqrt(g), _witness(prob, x, causal=False), x


def _witness(prob, x, causal=True):
    """Level of an explicit candidate x (t-coordinate rescaled to 1)."""
    if abs(x[-1]) < 1e-12 * np.linalg.norm(x):
        return np.inf
    x = x / x[-1]
    xi = prob.Lxi @ x              # (T, nxi)
    eta = prob.Leta @ x
    w = prob.Lw @ x
    lev = float(np.linalg.norm(w))
    cx = np.cumsum(np.sum(xi ** 2, axis=1))
    ce = np.cumsum(np.sum(eta ** 2, axis=1))
    if causal:
        with np.errstate(divide="ignore", invalid="ignore"):
            r = np.where(cx <= 1e-300, 0.0, cx / ce)
        lev = max(lev, math.sqrt(float(np.max(r))))
    else:
        lev = max(lev, math.sqrt(cx[-1] / ce[-1]) if cx[-1] > 0 else 0.0)
    return lev


def certificate_at(prob, g, points, max_iter=200, margin=1e-9, forms=None, start=None):
    """LMI feasibility at level ``g``: does ``sum mu_a P_a(g) > 0`` have a solution?

    Kelley's cutting-plane method on the concave function
    ``phi(mu) = lambda_min(sum_a mu_a D P_a D)`` over the simplex (``D`` a
    fixed diagonal congruence, which leaves the feasibility unchanged). Stops
    as soon as the sign is decided: a point with ``phi > margin`` (a
    certificate: invalidated at this level) or an LP upper bound
    ``<= margin`` (no certificate with these multipliers).

    Returns
    -------
    (bool, ndarray, int)
        Certified, the best multipliers, eigenvalue evaluations.
    """
    from scipy.optimize import linprog

    Xi, H, W, E, ends = forms if forms is not None else _forms(prob, points)
    P = [Xi[k] - g * H[k] for k in range(len(Xi))] + [W - g * E]
    d = 1.0 / np.sqrt(np.maximum(sum(np.abs(np.diag(p)) for p in P), 1e-300))
    P = [p * d[:, None] * d[None, :] for p in P]
    P = [p / max(np.linalg.norm(p), 1e-300) for p in P]
    m = len(P)
    cuts = []
    best = (-np.inf, None)
    pts = [np.eye(m)[a] for a in range(m)] + [np.full(m, 1.0 / m)]
    if start is not None:
        pts.append(np.asarray(start, float) / np.sum(start))
    evals = 0

    def evaluate(mu):
        S = sum(mu[a] * P[a] for a in range(m))
        lam, V = scipy.linalg.eigh(S, subset_by_index=[0, 0])
        v = V[:, 0]
        return lam[0], np.array([v @ Pa @ v for Pa in P])

    for mu in pts:
        val, sg = evaluate(mu)
        evals += 1
        cuts.append(sg)
        if val > best[0]:
            best = (val, mu)
        if val > margin:
            return True, mu, evals
    for _ in range(max_iter):
        # LP: max t  s.t. t <= sg_j . mu, sum mu = 1, mu >= 0
        c = np.zeros(m + 1)
        c[-1] = -1.0
        A_ub = np.hstack([-np.asarray(cuts), np.ones((len(cuts), 1))])
        res = linprog(c, A_ub=A_ub, b_ub=np.zeros(len(cuts)),
                      A_eq=np.hstack([np.ones((1, m)), [[0.0]]]), b_eq=[1.0],
                      bounds=[(0, None)] * m + [(None, None)], method="highs")
        if res.status != 0:
            raise ValidationSolverError(f"cutting-plane LP failed at g={g:.6g}: {res.message}")
        ub = -res.fun
        if ub <= 10 * margin:
            # no multiplier reaches a margin distinguishable from rounding: no certificate
            return False, best[1], evals
        mu = res.x[:m]
        val, sg = evaluate(mu)
        evals += 1
        cuts.append(sg)
        if val > best[0]:
            best = (val, mu)
        if val > margin:
            return True, mu, evals
        if ub - best[0] < 1e-10:
            return False, best[1], evals
    raise ValidationSolverError(f"cutting plane did not decide the sign at g={g:.6g} in "
                                f"{max_iter} iterations (bounds {best[0]:.3g} .. {ub:.3g})")


def gamma_causal(prob, n_points=10, rtol=1e-3, tol=1e-3):
    """Gamma-minimising causal test: bisection on :func:`certificate_at`.

    Parameters
    ----------
    prob : HorizonProblem
    n_points : int
        Truncation points (equally spaced; the last sample always included).
        More points give a stronger certificate and a larger LMI cost.
    rtol : float
        Relative bisection tolerance on gamma^2.

    Returns
    -------
    TimeDomainResult
    """
    t0 = time.perf_counter()
    g_nc, up_nc, x_nc = gamma_noncausal(prob)
    upper = _witness(prob, x_nc, causal=True)
    points = np.unique(np.linspace(0, prob.T - 1, n_points + 1)[1:].round().astype(int))
    forms = _forms(prob, points)
    lo = max(g_nc ** 2 * (1 - 1e-9), 0.0)
    hi = upper ** 2 if np.isfinite(upper) else max(4 * lo, 1.0)
    while np.isinf(upper):
        ok, _, _ = certificate_at(prob, hi, points, forms=forms)
        if not ok:
            break
        hi *= 4
        if hi > 1e12:
            raise ValidationSolverError("certificate exists up to gamma^2 = 1e12")
    mu = None
    while hi - lo > rtol * hi:
        mid = 0.5 * (lo + hi)
        ok, mu_new, _ = certificate_at(prob, mid, points, forms=forms, start=mu)
        if ok:
            lo, mu = mid, mu_new
        else:
            hi = mid
    gamma = math.sqrt(lo)
    return TimeDomainResult(gamma, max(upper, gamma), gamma > 1 + tol, "causal-kelley",
                            prob.T, prob.N, len(forms[0]) + 1, time.perf_counter() - t0, tol)


def validate_time_domain(prob, n_points=10, tol=1e-3, causal=True):
    """Verdict of the time-domain test (see :func:`gamma_causal`)."""
    if causal:
        return gamma_causal(prob, n_points=n_points, tol=tol)
    t0 = time.perf_counter()
    g, up, _ = gamma_noncausal(prob)
    return TimeDomainResult(g, up, g > 1 + tol, "noncausal-eig", prob.T, prob.N, 2,
                            time.perf_counter() - t0, tol)


def certificate_at_sdp(prob, g, points):
    """Same LMI as :func:`certificate_at` solved with CVXPY + CLARABEL (small horizons only)."""
    # here, not at the top: cvxpy costs 0.7 s to import and only this cross-check uses it
    import cvxpy as cp

    Xi, H, W, E, _ = _forms(prob, points)
    P = [Xi[k] - g * H[k] for k in range(len(Xi))] + [W - g * E]
    d = 1.0 / np.sqrt(np.maximum(sum(np.abs(np.diag(p)) for p in P), 1e-300))
    P = [p * d[:, None] * d[None, :] for p in P]
    P = [p / max(np.linalg.norm(p), 1e-300) for p in P]
    mu = cp.Variable(len(P))
    t = cp.Variable()
    S = sum(mu[a] * P[a] for a in range(len(P))) - t * np.eye(prob.N)
    pr = cp.Problem(cp.Maximize(t), [0.5 * (S + S.T) >> 0, mu >= 0, cp.sum(mu) == 1])
    solve_clarabel(pr, f"time-domain LMI at g={g:.6g}", error=ValidationSolverError,
                   allowed=SOLVED)
    return float(t.value), np.asarray(mu.value)
