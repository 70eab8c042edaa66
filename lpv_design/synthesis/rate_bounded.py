"""Rate-bounded gridded LPV H∞ synthesis with a parameter-dependent Lyapunov function.

Wu, Yang, Packard & Becker (1996) grid form, with the linearising change of controller
variables (Scherer, Gahinet & Chilali 1997) so that γ is minimised in one SDP and the
controller comes out of the same solve. Method and conditions: docs/synthesis.md
("Rate-bounded synthesis").

The plant is frozen at the design grid points θ_k (scheduling channels closed). Decision
variables, all polynomial in θ through one :class:`~lpv_design.synthesis.rate_basis.LyapunovBasis`:

* ``X(θ) = Σ f_j(θ) X_j`` (the inverse-Lyapunov block), ``Y`` constant;
* controller variables ``Â(θ), B̂(θ), Ĉ(θ), D̂(θ)`` with the same basis.

At every grid point and every vertex v of the rate box, with ``Ẋ_v = Σ_i v_i ∂X/∂θ_i``::

    He [ A X + B2 Ĉ − Ẋ_v/2   A + B2 D̂ C2 + Âᵀ   B1 + B2 D̂ D21   (C1 X + D12 Ĉ)ᵀ       ]
       [ 0                   Y A + B̂ C2          Y B1 + B̂ D21    (C1 + D12 D̂ C2)ᵀ      ]  < 0
       [ 0                   0                   −γ/2 I          (D11 + D12 D̂ D21)ᵀ    ]
       [ 0                   0                   0               −γ/2 I                ]

    [X(θ_k)  I; I  Y] > 0.

As implemented, one slack ``Z_k = Z_kᵀ`` per grid point carries the rate term: the big LMI
holds once with ``+Z_k/2`` in place of ``−Ẋ_v/2`` and ``Z_k + Ẋ_v >= 0`` at every vertex
(small n x n LMIs). That implies the vertex LMIs above (sufficient, slightly conservative
when the ``∂X/∂θ_i`` are indefinite) and cuts the large LMIs by the number of vertices;
the rate-bounded analysis of the shipped controller does not use it.

This is the bounded-real inequality of the closed loop with ``P(θ) = [[Y, I], [I, ·]]``,
``P⁻¹ = [[X, M], [Mᵀ, ·]]``, ``M = I − X Y`` after the congruence with
``Π = [[X, I], [Mᵀ, 0]]``: because Y and the (1,2) block ``N = I`` of P are constant, the
cross terms of ``Πᵀ Ṗ Π`` vanish and it equals ``diag(−Ẋ, 0)``. The controller::

    D_K = D̂,  C_K = (Ĉ − D_K C2 X) M⁻ᵀ,  B_K = B̂ − Y B2 D_K,
    A_K = (Â − B_K C2 X − Y B2 C_K Mᵀ − Y (A + B2 D_K C2) X) M⁻ᵀ

therefore needs θ only, never θ̇. It is rational in θ;
:func:`~lpv_design.synthesis.rate_design.controller_lft` realises it exactly as an
lpv-lft/1 controller LFT, which the rate-bounded analysis then certifies.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from lpv_design.errors import InfeasibleError, SynthesisError
from lpv_design.synthesis.lmi import LMIProgram, bmat
from lpv_design.synthesis.lpv_hinf import PlantData, balance_states
from lpv_design.synthesis.rate_basis import LyapunovBasis, RateBounds, rate_vertices, unit_grid
from lpv_design.synthesis.rate_explicit import (COUPLING, MAX_FIT_DEGREE,
                                                fit_controller_variables, projected_lmis,
                                                projection_weights)

__all__ = ["RateBoundedResult", "rate_bounded_hinf", "frozen_gamma_max", "gamma_both_varying",
           "sdp_size", "projected_size", "MAX_SDP_ENTRIES"]

#: largest SDP accepted without ``max_entries`` raised (scalar entries of all LMI blocks)
MAX_SDP_ENTRIES = 4_000_000
#: coupling margins tried, in order, for the controller solve
COUPLINGS = (1.5, 1.2, 1.05)
#: weight of the ridge on the controller coefficients (normalised by their largest entry
#: at gamma_opt) in the controller solve
RIDGE = 1.0


@dataclass(frozen=True)
class _Frozen:
    A: np.ndarray
    B1: np.ndarray
    B2: np.ndarray
    C1: np.ndarray
    C2: np.ndarray
    D11: np.ndarray
    D12: np.ndarray
    D21: np.ndarray


def _frozen_grid(pd: PlantData, thetas):
    out = []
    nd, nu, ne = pd.n_d, pd.n_u, pd.n_e
    for th in thetas:
        A, B, C, D = pd.frozen(th)
        D22 = D[ne:, nd:]
        if np.abs(D22).max(initial=0.0) > 1e-12:
            raise SynthesisError(f"rate-bounded synthesis needs D22 = 0 (u -> y feed-through), "
                                 f"got max |D22| = {np.abs(D22).max():.3g} at theta {list(th)}")
        out.append(_Frozen(A, B[:, :nd], B[:, nd:nd + nu], C[:ne], C[ne:], D[:ne, :nd],
                           D[:ne, nd:], D[ne:, :nd]))
    return out


def sdp_size(pd: PlantData, n_points, n_vertices, n_basis, n_controller_basis):
    """Size of the synthesis SDP: (number of LMIs, largest LMI dimension, scalar variables,
    matrix entries of all LMIs)."""
    n, nd, ne, nu, ny = pd.n, pd.n_d, pd.n_e, pd.n_u, pd.n_y
    dim = 2 * n + nd + ne
    rated = n_vertices if n_basis > 1 else 0
    sym = n * (n + 1) // 2
    n_lmi = n_points * (2 + rated)
    n_var = ((n_basis + 1) * sym + n_controller_basis * (n * n + n * ny + nu * n + nu * ny)
             + n_points * (sym if rated else 0) + 1)
    entries = n_points * (dim * (dim + 1) // 2 + n * (2 * n + 1) + rated * sym)
    return {"lmis": int(n_lmi), "lmi_dim": int(dim), "variables": int(n_var),
            "entries": int(entries)}


class _Problem:
    """The synthesis LMIs on one :class:`~lpv_design.synthesis.lmi.LMIProgram`.

    ``X_j`` and ``Y`` are shared by every grid point; the controller variables
    ``(Â, B̂, Ĉ, D̂)`` belong to one grid point each (the LMIs of a point touch only its own,
    which keeps the KKT system sparse). ``gamma`` is a decision variable unless a number is
    given; ``coupling`` is β in ``[X βI; βI Y] >= 0``.
    """

    def __init__(self, cases, thetas, basis: LyapunovBasis, kbasis: LyapunovBasis, vertices,
                 n, nu, ny, eps, gamma=None, coupling=1.0):
        self.basis, self.kbasis = basis, kbasis
        lp = self.lp = LMIProgram()
        self.X = [lp.variable((n, n), symmetric=True) for _ in range(len(basis))]
        self.Y = lp.variable((n, n), symmetric=True)
        self.g = lp.variable((1, 1)) if gamma is None else None
        self.K = [tuple(lp.variable(shape) for shape in ((n, n), (n, ny), (nu, n), (nu, ny)))
                  for _ in range(len(kbasis))]
        I = np.eye(n)
        for pc, th in zip(cases, thetas):
            X = lp.combo(basis.values(th), self.X)
            fk = kbasis.values(th)
            Ah, Bh, Ch, Dh = (lp.combo(fk, [Kj[i] for Kj in self.K]) for i in range(4))
            Y = lp.expr(self.Y)
            nd, ne = pc.B1.shape[1], pc.C1.shape[0]
            DhC2 = Dh.rmul(pc.C2)
            T12 = DhC2.lmul(pc.B2) + pc.A + Ah.T
            T13 = Dh.rmul(pc.D21).lmul(pc.B2) + pc.B1
            T14 = (X.lmul(pc.C1) + Ch.lmul(pc.D12)).T
            T22 = Y.rmul(pc.A) + Bh.rmul(pc.C2)
            T23 = Y.rmul(pc.B1) + Bh.rmul(pc.D21)
            T24 = (DhC2.lmul(pc.D12) + pc.C1).T
            T34 = (Dh.rmul(pc.D21).lmul(pc.D12) + pc.D11).T
            T11 = X.lmul(pc.A) + Ch.lmul(pc.B2)
            if self.g is None:
                G3, G4 = -0.5 * gamma * np.eye(nd), -0.5 * gamma * np.eye(ne)
            else:
                G3, G4 = lp.scalar_eye(self.g, nd, -0.5), lp.scalar_eye(self.g, ne, -0.5)
            rates = [basis.rate_weights(th, v) for v in vertices]
            rates = [w for w in rates if np.any(w)]
            if rates:       # Z >= -Xdot_v at every rate vertex stands in for -Xdot_v
                Z = lp.expr(lp.variable((n, n), symmetric=True))
                for w in rates:
                    lp.psd(Z + lp.combo(w, self.X))
                T11 = T11 + 0.5 * Z
            T = bmat([[T11, T12, T13, T14],
                      [None, T22, T23, T24],
                      [None, None, G3, T34],
                      [None, None, None, G4]])
            lp.psd(-(T + T.T), margin=eps)
            lp.psd(bmat([[X, coupling * I], [coupling * I, Y]]), margin=eps)

    def ridge(self, weight):
        """Quadratic ``weight Σ ‖K̂_j‖²`` on the controller coefficients: a unique solution
        of moderate size at a fixed γ."""
        import scipy.sparse as sp

        idx = np.concatenate([v.index.ravel() for Kj in self.K for v in Kj])
        return sp.csc_matrix((np.full(idx.size, float(weight)), (idx, idx)),
                             shape=(self.lp.n, self.lp.n))

    def solve(self, what, objective=None, quadratic=None, tolerance=None):
        if objective is None:
            objective = [(self.g.index[0, 0], 1.0)] if self.g is not None else []
        status, x = self.lp.solve(objective, what, quadratic=quadratic, tolerance=tolerance)
        self.x = x
        return status

    def values(self):
        val = lambda v: self.x[v.index]          # noqa: E731
        return {"X": [val(v) for v in self.X], "Y": val(self.Y),
                "K": [tuple(val(v) for v in Kj) for Kj in self.K]}

    @property
    def gamma_value(self):
        return float(self.x[self.g.index[0, 0]])



@dataclass(frozen=True, eq=False)
class RateBoundedResult:
    """Outcome of :func:`rate_bounded_hinf`.

    Attributes
    ----------
    gamma : float
        Level the controller variables satisfy the LMIs at (``(1 + delta) gamma_opt``).
    gamma_opt : float
        Minimum over the design grid for this basis (Y constant, polynomial controller).
    rates : RateBounds
    thetas : (N, k) ndarray
        Design grid (normalised).
    basis : LyapunovBasis
    coefficients : dict
        ``X`` (list over ``basis``), ``Y``, ``K`` (list over ``controller_basis`` of
        (Â_j, B̂_j, Ĉ_j, D̂_j)) at ``gamma``.
    controller_basis : LyapunovBasis
        Monomials of the controller variables (all parameters).
    pd : PlantData
    times : dict
    size : dict
        SDP size (:func:`sdp_size`).
    coupling : float
        β of the controller solve: ``[X βI; βI Y] >= 0`` (β > 1 keeps ``I − XY`` invertible).
    method : str
        ``"explicit"`` (projected LMIs + explicit controller variables,
        :mod:`~lpv_design.synthesis.rate_explicit`) or ``"joint"`` (one SDP).
    controller_fit : dict or None
        Explicit method: the polynomial fit of the controller variables
        (:func:`~lpv_design.synthesis.rate_explicit.fit_controller_variables`).
    """

    gamma: float
    gamma_opt: float
    rates: RateBounds
    thetas: np.ndarray
    basis: LyapunovBasis
    coefficients: dict
    pd: PlantData
    times: dict
    size: dict
    coupling: float
    controller_basis: LyapunovBasis
    method: str = "joint"
    controller_fit: dict | None = None

    def lyapunov_x(self, theta):
        """X(θ)."""
        return sum(f * Xj for f, Xj in zip(self.basis.values(theta), self.coefficients["X"]))

    def controller_at(self, theta):
        """Frozen controller (A_K, B_K, C_K, D_K) at normalised ``theta`` (no θ̇ needed).

        Defined everywhere in the envelope (the controller variables are polynomials); it
        meets the synthesis LMIs at the design grid points.
        """
        f = self.controller_basis.values(theta)
        Ah, Bh, Ch, Dh = (sum(w * Kj[i] for w, Kj in zip(f, self.coefficients["K"]))
                          for i in range(4))
        X, Y = self.lyapunov_x(theta), self.coefficients["Y"]
        A, B, C, _ = self.pd.frozen(theta)
        nd, ne = self.pd.n_d, self.pd.n_e
        B2, C2 = B[:, nd:], C[ne:]
        Mt = np.eye(A.shape[0]) - Y @ X                      # M^T
        DK = Dh
        CK = np.linalg.solve(Mt.T, (Ch - DK @ C2 @ X).T).T
        BK = Bh - Y @ B2 @ DK
        rhs = Ah - BK @ C2 @ X - Y @ B2 @ CK @ Mt - Y @ (A + B2 @ DK @ C2) @ X
        AK = np.linalg.solve(Mt.T, rhs.T).T
        return AK, BK, CK, DK


def _check_grid(grid):
    if isinstance(grid, bool) or int(grid) != grid or grid < 1:
        raise SynthesisError(f"design grid must be an integer >= 1 point per parameter, "
                             f"got {grid!r}")
    return int(grid)


def _margin(cases):
    scale = max(1.0, max(float(np.abs(c.A).max(initial=0.0)) for c in cases))
    return 1e-7 * scale


def _infeasible(what, status):
    return InfeasibleError(f"{what}: the LMIs are infeasible for every gamma (solver status "
                           f"{status}): no controller of this structure stabilises the plant "
                           f"on the grid for these rate bounds")


def rate_bounded_hinf(pd: PlantData, rates: RateBounds, grid=5, basis_degree=2, delta=0.05,
                      controller_degree=None, max_entries=MAX_SDP_ENTRIES, gamma_only=False,
                      method="joint", progress=None) -> RateBoundedResult:
    """Rate-bounded gain-scheduled H∞ controller on a design grid.

    Parameters
    ----------
    pd : PlantData
        Plant with its scheduling channels (normalised θ); uncertainty channels already
        part of d/e (scaled by the caller for D-K-D).
    rates : RateBounds
        From :func:`~lpv_design.synthesis.rate_basis.parse_rate_bounds`.
    grid : int
        Design grid points per parameter (1: the centre only, the LTI limit).
    basis_degree : int
        Total degree of the monomial basis of X(θ) (rate-bounded parameters only).
    controller_degree : int, optional
        Joint method: total degree of the controller variables' monomials in every
        parameter (default ``basis_degree``, at most the grid points per axis minus one).
        Explicit method: the largest degree tried for their fit (default
        :data:`~lpv_design.synthesis.rate_explicit.MAX_FIT_DEGREE`).
    delta : float
        Back-off: the controller is taken at ``(1 + delta) gamma_opt``.
    max_entries : int
        Refuse larger SDPs (the size is in the message).
    gamma_only : bool
        Stop after the γ minimisation: ``gamma = gamma_opt`` and the coefficients are that
        solve's (β = 1, no conditioning; for γ(ν) curves, not for building a controller).
    method : {"joint", "explicit"}
        ``"joint"``: γ and the polynomial controller variables in one SDP, then a
        conditioned re-solve at the backed-off γ. ``"explicit"``: the projected SDP (no
        controller variables; on a 9-state F-16 plant 3.6 × fewer variables, and the number does
        not grow with the grid, so a denser grid is affordable) and the
        explicit central controller variables fitted by polynomials
        (:mod:`~lpv_design.synthesis.rate_explicit`).
    progress : callable(str), optional

    Returns
    -------
    RateBoundedResult

    Raises
    ------
    InfeasibleError, SynthesisError
    """
    say = progress or (lambda m: None)
    if len(rates.names) != len(pd.theta_sizes):
        raise SynthesisError(f"rate bounds name {list(rates.names)} but the plant has scheduling "
                             f"parameters {list(pd.theta_names)}")
    if not (np.isfinite(delta) and delta > 0):
        raise SynthesisError(f"delta must be > 0 (the controller needs slack), got {delta!r}")
    grid = _check_grid(grid)
    if method not in ("joint", "explicit"):
        raise SynthesisError(f"rate-bounded method must be 'joint' or 'explicit', got {method!r}")
    t0 = time.perf_counter()
    k = len(pd.theta_sizes)
    thetas = unit_grid(k, grid)
    basis = LyapunovBasis(k, basis_degree, active=rates.bounded)
    kdeg = basis_degree if controller_degree is None else controller_degree
    kbasis = LyapunovBasis(k, min(int(kdeg), grid - 1))
    verts = rate_vertices(rates) if len(basis) > 1 else np.zeros((1, k))
    if method == "explicit":
        size = projected_size(pd, len(thetas), len(verts), len(basis))
    else:
        size = sdp_size(pd, len(thetas), len(verts), len(basis), len(kbasis))
    say(f"{method} SDP: {size['lmis']} LMIs of size {size['lmi_dim']}, {size['variables']} variables, "
        f"{size['entries']} matrix entries ({len(thetas)} grid points x {len(verts)} rate "
        f"vertices, {len(basis)} basis functions)")
    if size["entries"] > max_entries:
        raise SynthesisError(f"rate-bounded SDP too large: {size['entries']} matrix entries "
                             f"(limit {max_entries}); lower --basis-degree or --design-grid")
    pd, _ = balance_states(pd)       # diagonal state scaling; the controller's I/O is unchanged
    cases = _frozen_grid(pd, thetas)
    eps = _margin(cases)
    if method == "explicit":
        return _explicit(pd, rates, thetas, basis, verts, cases, eps, delta, controller_degree,
                         gamma_only, size, t0, say)
    args = (cases, thetas, basis, kbasis, verts, pd.n, pd.n_u, pd.n_y, eps)
    prob = _Problem(*args)
    status = prob.solve("rate-bounded gamma minimisation")
    first = prob.values() if status in ("optimal", "optimal_inaccurate") else None
    if status in ("infeasible", "unbounded"):
        raise _infeasible("rate-bounded gamma minimisation", status)
    gamma_opt = prob.gamma_value
    t1 = time.perf_counter()
    say(f"gamma_opt = {gamma_opt:.6g} ({status}, {t1 - t0:.2f} s)")
    if gamma_only:
        gamma, coupling, coeffs = gamma_opt, 1.0, first
    else:
        gamma = (1.0 + delta) * gamma_opt
        coupling, coeffs = _conditioned(args, gamma, first, say)
    t2 = time.perf_counter()
    return RateBoundedResult(gamma=gamma, gamma_opt=gamma_opt, rates=rates, thetas=thetas,
                             basis=basis, coefficients=coeffs, pd=pd,
                             times={"gamma_s": t1 - t0, "conditioning_s": t2 - t1,
                                    "total_s": t2 - t0},
                             size=size, coupling=coupling, controller_basis=kbasis)


def projected_size(pd: PlantData, n_points, n_vertices, n_basis):
    """Size of the projected SDP of the explicit method (as :func:`sdp_size`)."""
    n, nd, ne, nu, ny = pd.n, pd.n_d, pd.n_e, pd.n_u, pd.n_y
    rated = n_vertices if n_basis > 1 else 0
    sym = n * (n + 1) // 2
    dx, dy = n - nu + ne + nd, n - ny + nd + ne
    n_lmi = n_points * (3 + rated)
    n_var = (n_basis + (n_basis if rated else 0) + 1) * sym + 1
    tri = lambda m: m * (m + 1) // 2        # noqa: E731
    entries = n_points * (tri(dx) + tri(dy) + tri(2 * n) + rated * sym)
    return {"lmis": int(n_lmi), "lmi_dim": int(max(dx, dy, 2 * n)), "variables": int(n_var),
            "entries": int(entries)}


def _explicit(pd, rates, thetas, basis, verts, cases, eps, delta, max_degree, gamma_only, size,
              t0, say):
    """The explicit method of :func:`rate_bounded_hinf` (after the common checks)."""
    status, gamma_opt, coeffs = projected_lmis(cases, thetas, basis, verts, eps)
    if status in ("infeasible", "unbounded") or coeffs is None:
        raise _infeasible("rate-bounded projected gamma minimisation", status)
    t1 = time.perf_counter()
    say(f"gamma_opt = {gamma_opt:.6g} ({status}, projected LMIs, {t1 - t0:.2f} s)")
    gamma = gamma_opt if gamma_only else (1.0 + delta) * gamma_opt
    kbasis, K, fit = basis, [], None
    if not gamma_only:
        kbasis, K, fit = fit_controller_variables(
            lambda th: _frozen_grid(pd, [th])[0], thetas, basis, coeffs, verts, gamma,
            max_degree=MAX_FIT_DEGREE if max_degree is None else int(max_degree), progress=say)
        if fit["lmi_max_eig"] >= 0:
            say(f"explicit controller: the fitted controller variables miss the synthesis "
                f"LMIs (largest eigenvalue {fit['lmi_max_eig']:.3g} at degree {fit['degree']}); "
                f"the rate-bounded analysis of the shipped loop decides")
    t2 = time.perf_counter()
    return RateBoundedResult(gamma=gamma, gamma_opt=gamma_opt, rates=rates, thetas=thetas,
                             basis=basis, coefficients={"X": coeffs["X"], "Y": coeffs["Y"], "K": K},
                             pd=pd, times={"gamma_s": t1 - t0, "conditioning_s": t2 - t1,
                                           "total_s": t2 - t0},
                             size=size, coupling=COUPLING, controller_basis=kbasis,
                             method="explicit", controller_fit=fit)


def _conditioned(args, gamma, first, say):
    """Well-conditioned solution at the backed-off γ.

    Imposes the coupling margin ``[X βI; βI Y] >= 0`` with β = 1.5 (then 1.2, 1.05 if
    infeasible), which keeps ``I − XY`` well invertible, and minimises a ridge on the
    controller coefficients (unique solution of moderate size). Their scale comes from
    the γ_opt solution ``first``.
    """
    k_scale = max(float(np.abs(np.concatenate([m.ravel() for K in first["K"] for m in K])).max()),
                  1e-12)
    last = None
    attempts = [(beta, True) for beta in COUPLINGS] + [(COUPLINGS[-1], False)]
    for beta, ridge in attempts:
        prob = _Problem(*args, gamma=gamma, coupling=beta)
        quad = prob.ridge(RIDGE / k_scale ** 2) if ridge else None
        what = f"conditioning at gamma {gamma:.6g} (coupling {beta}" + \
            (", ridge)" if ridge else ", feasibility only)")
        try:
            status = prob.solve(what, objective=[], quadratic=quad, tolerance=1e-3)
        except SynthesisError as exc:        # numerical trouble: next, easier attempt
            status = str(exc)
        if status in ("optimal", "optimal_inaccurate"):
            say(f"conditioning: coupling beta = {beta} (X >= beta^2 Y^-1), "
                f"{'ridge' if ridge else 'feasibility only'}, {status}")
            return beta, prob.values()
        say(f"{what}: {status}")
        last = status
    raise SynthesisError(f"rate-bounded LMIs not solved at the backed-off gamma {gamma:.6g} "
                         f"with coupling margins {COUPLINGS} (last status {last}); increase delta")


def frozen_gamma_max(pd: PlantData, thetas):
    """Largest pointwise LTI γ_opt over ``thetas``: a lower bound on every scheduled design.

    Returns
    -------
    (float, list of float)
        The maximum and the value at each point.
    """
    pd, _ = balance_states(pd)       # as in the synthesis: the unbalanced F-16 LMIs stall early
    cases = _frozen_grid(pd, thetas)
    vals = []
    for pc, th in zip(cases, thetas):
        const = LyapunovBasis(len(th), 0)
        prob = _Problem([pc], [th], const, const, np.zeros((1, len(th))), pd.n,
                        pd.n_u, pd.n_y, _margin([pc]))
        what = f"frozen gamma at theta {np.round(th, 4).tolist()}"
        status = prob.solve(what)
        if status in ("infeasible", "unbounded"):
            raise _infeasible(what, status)
        vals.append(prob.gamma_value)
    return max(vals), vals


def gamma_both_varying(pd: PlantData, rates: RateBounds, grid=5, basis_degree=2):
    """γ_opt with X(θ) and Y(θ) both parameter dependent (projected LMIs, Wu et al. 1996).

    A controller meeting it generally needs θ̇ at run time; the difference to
    :func:`rate_bounded_hinf`'s ``gamma_opt`` is the cost of the θ̇-free structure
    (Y constant, polynomial controller variables).
    """
    k = len(pd.theta_sizes)
    thetas = unit_grid(k, _check_grid(grid))
    basis = LyapunovBasis(k, basis_degree, active=rates.bounded)
    verts = rate_vertices(rates) if len(basis) > 1 else np.zeros((1, k))
    cases = _frozen_grid(pd, thetas)
    eps = _margin(cases)
    n = pd.n
    lp = LMIProgram()
    Xs = [lp.variable((n, n), symmetric=True) for _ in range(len(basis))]
    Ys = [lp.variable((n, n), symmetric=True) for _ in range(len(basis))]
    g = lp.variable((1, 1))
    for pc, th in zip(cases, thetas):
        f = basis.values(th)
        X, Y = lp.combo(f, Xs), lp.combo(f, Ys)
        nd, ne = pc.B1.shape[1], pc.C1.shape[0]
        WX, WY = projection_weights(pc)
        for v in verts:
            w = basis.rate_weights(th, v)
            Xv, Yv = lp.combo(w, Xs), lp.combo(w, Ys)
            LX = bmat([[X.lmul(pc.A) + X.rmul(pc.A.T) - Xv, X.rmul(pc.C1.T), pc.B1],
                       [X.lmul(pc.C1), lp.scalar_eye(g, ne, -1.0), pc.D11],
                       [pc.B1.T, pc.D11.T, lp.scalar_eye(g, nd, -1.0)]])
            LY = bmat([[Y.rmul(pc.A) + Y.lmul(pc.A.T) + Yv, Y.rmul(pc.B1), pc.C1.T],
                       [Y.rmul(pc.B1).T, lp.scalar_eye(g, nd, -1.0), pc.D11.T],
                       [pc.C1, pc.D11, lp.scalar_eye(g, ne, -1.0)]])
            for W, L in ((WX, LX), (WY, LY)):
                lp.psd(-(L.lmul(W.T).rmul(W)), margin=eps)
        lp.psd(bmat([[X, np.eye(n)], [np.eye(n), Y]]))
    what = "rate-bounded gamma (X and Y varying)"
    status, x = lp.solve([(g.index[0, 0], 1.0)], what)
    if status in ("infeasible", "unbounded"):
        raise _infeasible(what, status)
    return float(x[g.index[0, 0]])
