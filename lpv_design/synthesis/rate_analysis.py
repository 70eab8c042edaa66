"""Rate-bounded L2-gain analysis of a scheduled closed loop (parameter-dependent Lyapunov).

Independent of the synthesis: it takes the closed loop of the *shipped* LFTs
(``Fl(P, K)`` with uncertainty channels as performance channels) and looks for
``P(θ) = Σ_j f_j(θ) P_j`` with, at every grid point θ_k and every vertex v of the rate box,

    [ A_clᵀ P + P A_cl + Σ_i v_i ∂P/∂θ_i   P B_cl   C_clᵀ ]
    [ B_clᵀ P                              −γ I     D_clᵀ ]  < 0,      P(θ_k) > 0,
    [ C_cl                                 D_cl     −γ I  ]

i.e. V = xᵀ P(θ) x, dV/dt + zᵀz/γ − γ wᵀw < 0 along every θ(t) with |θ̇_i| <= ν_i. γ is
minimised in one SDP; as implemented, a slack ``Z_k >= Σ_i v_i ∂P/∂θ_i`` (every vertex v)
replaces the rate term in one LMI per point (sufficient). A grid certificate holds at its
points only, so :func:`certify` solves it on a grid twice as dense as the design grid,
re-checks that P(θ) with the original vertex LMIs at those points and at held-out points
(the nodes and cell centres of a grid twice as dense again, pointwise exact smallest γ for
the fixed P, by eigenvalues: the certified γ is the largest of them, whatever the solver's
accuracy), and simulates the time-varying closed loop along rate-limited θ(t): the
simulated energy gain must stay below the certified γ. Where the held-out γ exceeds the
grid's, refinement rounds move the worst held-out points into the SDP and solve again
(adaptive gridding): P(θ) is then fitted where it failed, and the points left out still
check it.
"""

from __future__ import annotations

import time

import numpy as np

from lpv_design.errors import InfeasibleError, SynthesisError
from lpv_design.lft import LFTSystem
from lpv_design.synthesis.lmi import LMIProgram, bmat
from lpv_design.synthesis.lpv_hinf import balance_matrices, close_upper, theta_matrix
from lpv_design.synthesis.rate_basis import (LyapunovBasis, RateBounds, midpoints, rate_vertices,
                                             unit_grid)

#: the SDP asks dV/dt <= -2 α V (α = this fraction of the slowest frozen closed-loop decay
#: rate) besides the gain condition, so that P(θ) keeps a margin between grid points
DECAY_MARGIN = 0.02
#: refinement stops once the held-out γ is within this fraction of the SDP points' γ
REFINE_TOL = 1e-2

__all__ = ["frozen_matrices", "rate_bounded_gain", "fixed_lyapunov_gamma", "simulate_gain",
           "held_out_points", "certify", "REFINE_TOL"]


def frozen_matrices(cl: LFTSystem, theta):
    """(A, B, C, D) of ``cl`` with its scheduling blocks closed at normalised ``theta``."""
    if any(not b.is_scheduling for b in cl.blocks):
        raise SynthesisError(f"closed loop has uncertainty blocks "
                             f"{[b.name for b in cl.uncertainty_blocks]}: open the uncertainty "
                             f"channels first (plant.open_uncertainty)")
    Th = theta_matrix(tuple(b.size for b in cl.blocks), np.asarray(theta, dtype=float))
    return close_upper(cl.A, cl.B, cl.C, cl.D, Th)


def _state_scaling(mats):
    """Diagonal T (x = T x̃) balancing the grid-averaged |A|, |B|, |C| (one T for all points)."""
    A = np.mean([np.abs(m[0]) for m in mats], axis=0)
    B = np.mean([np.abs(m[1]) for m in mats], axis=0)
    C = np.mean([np.abs(m[2]) for m in mats], axis=0)
    return np.diag(balance_matrices(A, B, C)[3])


def _scaled(mats, T):
    Ti = np.linalg.inv(T)
    return [(Ti @ A @ T, Ti @ B, C @ T, D) for A, B, C, D in mats]


def rate_bounded_gain(cl: LFTSystem, rates: RateBounds, thetas, basis_degree=2,
                      decay_margin=DECAY_MARGIN):
    """Smallest γ of the analysis LMIs at ``thetas`` (every rate vertex).

    ``decay_margin`` (fraction of the slowest frozen decay rate) adds dV/dt <= -2αV; 0 gives
    the plain bounded-real conditions.

    Returns
    -------
    (float, dict)
        γ and ``{"P": [P_j], "basis": LyapunovBasis, "T": state scaling, "time_s": ...}``;
        ``P(θ)`` acts on the scaled state ``x̃ = T⁻¹ x``.

    Raises
    ------
    InfeasibleError
        No P(θ) of this basis exists (closed loop not stable along some admissible θ(t),
        or the basis too poor).
    """
    t0 = time.perf_counter()
    k = len(cl.scheduling_blocks)
    thetas = np.atleast_2d(thetas)
    basis = LyapunovBasis(k, basis_degree, active=rates.bounded)
    verts = rate_vertices(rates) if len(basis) > 1 else np.zeros((1, k))
    mats = [frozen_matrices(cl, th) for th in thetas]
    slowest = min(float(np.abs(np.linalg.eigvals(m[0]).real).min()) for m in mats)
    if any(np.linalg.eigvals(m[0]).real.max() >= 0 for m in mats):
        raise InfeasibleError("rate-bounded analysis: the frozen closed loop is unstable at some "
                              "grid point")
    alpha = decay_margin * slowest
    T = _state_scaling(mats)
    mats = _scaled(mats, T)
    n, nw, nz = mats[0][0].shape[0], mats[0][1].shape[1], mats[0][2].shape[0]
    scale = max(1.0, max(float(np.abs(m[0]).max()) for m in mats))
    eps = 1e-8 * scale
    lp = LMIProgram()
    P = [lp.variable((n, n), symmetric=True) for _ in range(len(basis))]
    g = lp.variable((1, 1))
    for (A, B, C, D), th in zip(mats, thetas):
        Pk = lp.combo(basis.values(th), P)
        PA = Pk.rmul(A)
        PB = Pk.rmul(B)
        Q = PA + PA.T + 2.0 * alpha * Pk        # decay-rate margin: robust between points
        rates = [w for w in (basis.rate_weights(th, v) for v in verts) if np.any(w)]
        if rates:       # Z_k >= Σ v_i ∂P/∂θ_i at every vertex stands in for the rate term
            Z = lp.expr(lp.variable((n, n), symmetric=True))
            for w in rates:
                lp.psd(Z - lp.combo(w, P))
            Q = Q + Z
        L = bmat([[Q, PB, C.T], [PB.T, lp.scalar_eye(g, nw, -1.0), D.T],
                  [C, D, lp.scalar_eye(g, nz, -1.0)]])
        lp.psd(-L, margin=eps)
        lp.psd(Pk, margin=eps)
    # a stalled iterate is still returned: certify() re-checks P(θ) by eigenvalues
    status, x = lp.solve([(g.index[0, 0], 1.0)], "rate-bounded analysis", allow_stalled=True)
    if status in ("infeasible", "unbounded"):
        raise InfeasibleError(f"rate-bounded analysis: no parameter-dependent Lyapunov function "
                              f"of degree {basis_degree} on {len(thetas)} points (status "
                              f"{status}): not certified for rates {rates.as_dict()}")
    gamma = float(x[g.index[0, 0]])
    worst = lp.worst_violation(x)
    return gamma, {"P": [x[p.index] for p in P], "basis": basis, "T": T, "status": status,
                   "decay_margin": alpha,
                   "time_s": time.perf_counter() - t0, "worst_violation": worst,
                   "lmis": len(thetas) * (len(verts) + 2), "lmi_dim": n + nw + nz}


def fixed_lyapunov_gamma(cl: LFTSystem, rates: RateBounds, certificate, theta, tol=1e-6):
    """Smallest γ for which the analysis LMI holds at ``theta`` with the certificate's P(θ).

    Exact up to ``tol`` (bisection on the eigenvalues); ``inf`` when P(θ) is not positive
    definite or ``Aᵀ P + P A + Ṗ`` is not negative definite for some rate vertex.
    """
    basis, Ps, T = certificate["basis"], certificate["P"], certificate["T"]
    (A, B, C, D), = _scaled([frozen_matrices(cl, theta)], T)
    Pk = sum(f * Pj for f, Pj in zip(basis.values(theta), Ps))
    if not np.all(np.isfinite(Pk)) or np.linalg.eigvalsh(Pk).min() <= 0:
        return np.inf
    k = len(theta)
    verts = rate_vertices(rates) if len(basis) > 1 else np.zeros((1, k))
    worst = 0.0
    nw, nz = B.shape[1], C.shape[0]
    for v in verts:
        Pd = sum(w * Pj for w, Pj in zip(basis.rate_weights(theta, v), Ps))
        Q = A.T @ Pk + Pk @ A + Pd
        if np.linalg.eigvalsh(Q).max() >= 0:
            return np.inf

        def holds(gam):
            L = np.block([[Q, Pk @ B, C.T], [B.T @ Pk, -gam * np.eye(nw), D.T],
                          [C, D, -gam * np.eye(nz)]])
            return np.linalg.eigvalsh(0.5 * (L + L.T)).max() < 0

        lo, hi = 0.0, max(worst, 1.0)
        while not holds(hi):
            lo, hi = hi, 2.0 * hi
            if hi > 1e12:
                return np.inf
        while hi - lo > tol * hi:
            mid = 0.5 * (lo + hi)
            lo, hi = (lo, mid) if holds(mid) else (mid, hi)
        worst = max(worst, hi)
    return worst


def _triangle(t, nu, phase):
    """Triangle wave in [-1, 1] with slope ±nu (normalised), starting at phase in [0, 1)."""
    if nu <= 0 or not np.isfinite(nu):
        return np.zeros_like(t)
    period = 4.0 / nu
    s = ((t / period + phase) % 1.0) * 4.0
    return np.where(s < 1, s, np.where(s < 3, 2 - s, s - 4))


def _random_path(t, nu, rng):
    """Rate-limited random walk in [-1, 1]: piecewise constant rates in {−ν, 0, ν}."""
    if nu <= 0 or not np.isfinite(nu):
        return rng.uniform(-1, 1) * np.ones_like(t)
    dt = t[1] - t[0]
    th = np.empty_like(t)
    th[0] = rng.uniform(-1, 1)
    rate = 0.0
    for i in range(1, len(t)):
        if i % max(1, int(0.5 / dt)) == 1:
            rate = rng.choice([-nu, 0.0, nu])
        nxt = th[i - 1] + rate * dt
        if abs(nxt) > 1:
            rate = -rate
            nxt = th[i - 1] + rate * dt
        th[i] = nxt
    return th


def _worst_input(cl: LFTSystem, theta, t):
    """Sinusoid at the frozen peak-gain frequency and input direction (a hard input)."""
    A, B, C, D = frozen_matrices(cl, theta)
    omegas = np.logspace(-2, 3, 300)
    best = (-1.0, 1.0, None)
    n = A.shape[0]
    for w in omegas:
        G = C @ np.linalg.solve(1j * w * np.eye(n) - A, B) + D
        _, s, vh = np.linalg.svd(G)
        if s[0] > best[0]:
            best = (s[0], w, vh[0].conj())
    _, w, v = best
    return np.real(np.outer(np.exp(1j * w * t), v))


def simulate_gain(cl: LFTSystem, paths, w, t):
    """Energy gain ‖z‖₂/‖w‖₂ of the time-varying closed loop along θ(t) (trapezoidal rule).

    Parameters
    ----------
    cl : LFTSystem
        Closed loop with only scheduling blocks.
    paths : (len(t), k) ndarray
        Normalised θ(t).
    w : (len(t), n_w) ndarray
    t : (N,) ndarray, uniform
    """
    h = t[1] - t[0]
    A0, B0, C0, D0 = frozen_matrices(cl, paths[0])
    n = A0.shape[0]
    x = np.zeros(n)
    I = np.eye(n)
    ez = ew = 0.0
    prev = (A0, B0, C0, D0)
    z = C0 @ x + D0 @ w[0]
    ez += 0.5 * h * z @ z
    ew += 0.5 * h * w[0] @ w[0]
    for i in range(1, len(t)):
        A1, B1, C1, D1 = frozen_matrices(cl, paths[i])
        Ap, Bp = prev[0], prev[1]
        rhs = (I + 0.5 * h * Ap) @ x + 0.5 * h * (Bp @ w[i - 1] + B1 @ w[i])
        x = np.linalg.solve(I - 0.5 * h * A1, rhs)
        z = C1 @ x + D1 @ w[i]
        wt = 0.5 if i == len(t) - 1 else 1.0
        ez += wt * h * z @ z
        ew += wt * h * w[i] @ w[i]
        prev = (A1, B1, C1, D1)
        if not np.all(np.isfinite(x)):
            return np.inf
    return float(np.sqrt(ez / ew))


def held_out_points(points, n):
    """Nodes and cell centres of the grid of ``2 (n − 1) + 1`` points per parameter, without
    ``points`` (the check points of :func:`certify` for an ``n``-point SDP grid)."""
    k = points.shape[1]
    n2 = 2 * (int(n) - 1) + 1
    cand = np.vstack([unit_grid(k, n2), midpoints(k, n2)])
    taken = {tuple(np.round(p, 9)) for p in points}
    return np.array([c for c in cand if tuple(np.round(c, 9)) not in taken]).reshape(-1, k)


def certify(cl: LFTSystem, rates: RateBounds, design_grid=5, basis_degree=2, t_end=10.0,
            dt=2e-3, n_random=2, seed=0, refine=0, progress=None):
    """Rate-bounded certificate of a closed loop, checked off the grid and by simulation.

    Parameters
    ----------
    cl : LFTSystem
        ``Fl(P, K)`` of the shipped plant and controller, uncertainty channels opened.
    rates : RateBounds
    design_grid : int
        Points per parameter of the design grid; the SDP is solved on
        ``n = 2 (design_grid − 1) + 1`` points per parameter (spacing halved; at least 3), and
        P(θ) is checked at the held-out points of :func:`held_out_points` (spacing halved
        again).
    basis_degree : int
    t_end, dt : float
        Simulation horizon and step (s).
    n_random : int
        Random rate-limited θ paths besides the triangle waves.
    refine : int
        At most this many refinement rounds: while the held-out γ exceeds the SDP points'
        by more than :data:`REFINE_TOL`, the worst quarter of the held-out points above it
        (at least 4) join the SDP, which is solved again. Each round costs one SDP.

    Returns
    -------
    dict
        ``gamma`` (the certified level: the largest fixed-P vertex γ at the SDP points and
        the held-out points, all from eigenvalues), ``gamma_dense_grid`` (the SDP's value),
        ``gamma_dense_vertices`` (fixed-P γ at the SDP points), ``gamma_between`` (at the
        held-out points), ``dense_grid_points`` and ``between_points`` (their numbers),
        ``rounds`` (per SDP solved: points, SDP γ, γ at its points and held out),
        ``sim_gain_max``, ``sim_paths``, ``basis_degree``, ``time_s``.
    """
    say = progress or (lambda m: None)
    t0 = time.perf_counter()
    k = len(cl.scheduling_blocks)
    nd = max(3, 2 * (int(design_grid) - 1) + 1)
    points = unit_grid(k, nd)
    held = held_out_points(points, nd)
    rounds = []
    for r in range(int(refine) + 1):
        say(f"rate-bounded analysis on {len(points)} points (degree {basis_degree})")
        gamma_dense, cert = rate_bounded_gain(cl, rates, points, basis_degree)
        g_points = [fixed_lyapunov_gamma(cl, rates, cert, th) for th in points]
        g_held = np.array([fixed_lyapunov_gamma(cl, rates, cert, th) for th in held])
        at_points = max(g_points)
        between = float(g_held.max()) if len(g_held) else 0.0
        rounds.append({"points": int(len(points)), "gamma_sdp": float(gamma_dense),
                       "gamma_points": float(at_points), "gamma_held_out": between})
        say(f"SDP on {len(points)} points {gamma_dense:.5g}, vertex LMIs with that P there "
            f"{at_points:.5g}, {len(held)} held-out points {between:.5g}")
        bad = np.flatnonzero(g_held > (1.0 + REFINE_TOL) * at_points)
        if r == int(refine) or not len(bad):
            break
        worst = bad[np.argsort(g_held[bad])[::-1][:max(4, len(bad) // 4)]]
        points = np.vstack([points, held[worst]])
        held = np.delete(held, worst, axis=0)
    gamma = max(at_points, between)         # both exact for this P (eigenvalues)
    say(f"certified gamma {gamma:.5g}")
    t = np.arange(0.0, t_end + 0.5 * dt, dt)
    rng = np.random.default_rng(seed)
    nu = [v if np.isfinite(v) else 0.0 for v in rates.normalised]
    paths = [np.stack([_triangle(t, nu[i], ph) for i in range(k)], axis=1)
             for ph in (0.0, 0.25, 0.5)]
    paths += [np.stack([_random_path(t, nu[i], rng) for i in range(k)], axis=1)
              for _ in range(n_random)]
    gains = []
    for p in paths:
        w = _worst_input(cl, p[len(p) // 2], t)
        gains.append(simulate_gain(cl, p, w, t))
        w = rng.standard_normal((len(t), w.shape[1]))
        gains.append(simulate_gain(cl, p, w, t))
    sim = max(gains)
    say(f"simulated energy gain along {len(paths)} rate-limited paths: max {sim:.4g}")
    return {"gamma": float(gamma), "gamma_dense_grid": float(gamma_dense),
            "gamma_dense_vertices": float(at_points),
            "gamma_between": float(between), "dense_grid_points": int(len(points)),
            "between_points": int(len(held)), "rounds": rounds, "sim_gain_max": float(sim),
            "sim_paths": len(paths), "basis_degree": int(basis_degree),
            "lmis": cert["lmis"], "lmi_dim": cert["lmi_dim"],
            "time_s": time.perf_counter() - t0}
