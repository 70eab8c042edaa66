"""Rate-bounded synthesis by projected LMIs and an explicit controller (the fast K-step).

The same conditions as :mod:`lpv_design.synthesis.rate_bounded` (X(θ) polynomial, Y
constant, controller free of θ̇), solved in two steps instead of one SDP:

1. **Projected LMIs** (controller eliminated by the projection lemma, Gahinet & Apkarian
   1994): at every design grid point θ_k, with ``N_X`` spanning the kernel of
   ``[B2ᵀ D12ᵀ]`` and ``N_Y`` that of ``[C2 D21]``::

       N_Xᵀ [A X + X Aᵀ + Z    X C1ᵀ   B1 ] N_X < 0      Z(θ_k) + Ẋ_v(θ_k) >= 0  (every rate
            [C1 X              −γ I    D11]              vertex v)
            [B1ᵀ               D11ᵀ    −γ I]

       N_Yᵀ [Y A + Aᵀ Y   Y B1   C1ᵀ ] N_Y < 0           [X  βI; βI  Y] >= 0
            [B1ᵀ Y        −γ I   D11ᵀ]
            [C1           D11    −γ I]

   ``Z(θ)`` is a polynomial slack (same degree as X) that stands in for ``−Ẋ`` at every
   vertex, so that one controller serves all rates. The SDP has no controller variables:
   on a 9-state F-16 plant it has 3.6 × fewer variables than the joint one, and their number
   does not grow with the grid, so it can use a denser grid.
2. **Explicit controller variables.** The synthesis LMI of
   :mod:`~lpv_design.synthesis.rate_bounded` is ``Ψ(θ) + He(Γ Θ̂ Λ) < 0`` in
   ``Θ̂ = [[Â, B̂], [Ĉ, D̂]]`` with ``Γ = [[0, B2], [I, 0], [0, 0], [0, D12]]`` and
   ``Λ = [[I, 0, 0, 0], [0, C2, D21, 0]]``. Its central solution (Iwasaki & Skelton 1994)
   ``Θ̂ = −r Γᵀ Φ Λᵀ (Λ Φ Λᵀ)⁻¹``, ``Φ = (r Γ Γᵀ − Ψ)⁻¹``, taken in the limit r → ∞ (it
   converges; see :func:`central_solution`), is a smooth function of θ wherever the
   projected LMIs hold. It is sampled on a fit grid and fitted by polynomials of the
   lowest total degree whose LMIs hold (with the true rate vertices, not Z) at the fit
   points and at the cells' centres, which the fit never saw.

The result is a :class:`~lpv_design.synthesis.rate_bounded.RateBoundedResult` whose
polynomial controller variables go through the same recovery and exact LFT realisation as
the joint design's.
"""

from __future__ import annotations

import time

import numpy as np

from lpv_design.errors import SynthesisError
from lpv_design.synthesis.lmi import LMIProgram, bmat
from lpv_design.synthesis.lpv_hinf import null_space
from lpv_design.synthesis.rate_basis import LyapunovBasis, midpoints

__all__ = ["projection_weights", "projected_lmis", "synthesis_lmi", "smallest_r", "central_solution", "lmi_violation",
           "fit_controller_variables", "MAX_FIT_DEGREE", "COUPLING"]

#: largest total degree tried for the polynomial fit of the controller variables
MAX_FIT_DEGREE = 6
#: r of the central solution, relative to the largest smallest admissible r over the grid
#: (None: the limit r -> infinity, the largest controller variables)
R_FACTOR = None
#: β of ``[X βI; βI Y] >= 0`` in the projected SDP (keeps ``I − X Y`` invertible)
COUPLING = 1.05


def projection_weights(pc):
    """``(W_X, W_Y)``: the outer factors of the projected LMIs at one frozen point.

    ``W_X = diag(N_X, I_d)`` with ``N_X`` spanning ker ``[B2ᵀ D12ᵀ]`` (rows x, e, then d);
    ``W_Y = diag(N_Y, I_e)`` with ``N_Y`` spanning ker ``[C2 D21]`` (rows x, d, then e).
    """
    n, nd, ne = pc.A.shape[0], pc.B1.shape[1], pc.C1.shape[0]
    NX = null_space(np.hstack([pc.B2.T, pc.D12.T]))
    NY = null_space(np.hstack([pc.C2, pc.D21]))
    WX = np.block([[NX, np.zeros((n + ne, nd))], [np.zeros((nd, NX.shape[1])), np.eye(nd)]])
    WY = np.block([[NY, np.zeros((n + nd, ne))], [np.zeros((ne, NY.shape[1])), np.eye(ne)]])
    return WX, WY


def projected_lmis(cases, thetas, basis: LyapunovBasis, vertices, eps, coupling=COUPLING,
                   what="rate-bounded projected gamma minimisation"):
    """Minimise γ subject to the projected LMIs on the design grid.

    Parameters
    ----------
    cases : list
        Frozen plant matrices at ``thetas`` (``rate_bounded._frozen_grid``).
    thetas : (N, k) ndarray
    basis : LyapunovBasis
        Basis of X(θ); the slack Z(θ) uses the same degree in every parameter.
    vertices : (V, k) ndarray
        Rate vertices (normalised).
    eps : float
        Strictness margin of the LMIs.
    coupling : float
        β in ``[X βI; βI Y] >= 0``.

    Returns
    -------
    (str, float, dict)
        Solver status, γ_opt and the coefficients ``X`` (list over ``basis``), ``Z`` (list
        over ``zbasis``), ``Y`` and ``zbasis``.
    """
    n = cases[0].A.shape[0]
    rated = len(basis) > 1
    zbasis = LyapunovBasis(len(thetas[0]), basis.degree)
    lp = LMIProgram()
    Xs = [lp.variable((n, n), symmetric=True) for _ in range(len(basis))]
    Zs = [lp.variable((n, n), symmetric=True) for _ in range(len(zbasis))] if rated else []
    Yv = lp.variable((n, n), symmetric=True)
    g = lp.variable((1, 1))
    level = lambda m: lp.scalar_eye(g, m, -1.0)        # noqa: E731
    I = np.eye(n)
    for pc, th in zip(cases, thetas):
        X, Y = lp.combo(basis.values(th), Xs), lp.expr(Yv)
        nd, ne = pc.B1.shape[1], pc.C1.shape[0]
        AX = X.lmul(pc.A) + X.rmul(pc.A.T)
        if rated:
            Z = lp.combo(zbasis.values(th), Zs)
            for v in vertices:
                lp.psd(Z + lp.combo(basis.rate_weights(th, v), Xs))
            AX = AX + Z
        LX = bmat([[AX, X.rmul(pc.C1.T), pc.B1],
                   [X.lmul(pc.C1), level(ne), pc.D11],
                   [pc.B1.T, pc.D11.T, level(nd)]])
        LY = bmat([[Y.rmul(pc.A) + Y.lmul(pc.A.T), Y.rmul(pc.B1), pc.C1.T],
                   [Y.rmul(pc.B1).T, level(nd), pc.D11.T],
                   [pc.C1, pc.D11, level(ne)]])
        for W, L in zip(projection_weights(pc), (LX, LY)):
            lp.psd(-(L.lmul(W.T).rmul(W)), margin=eps)
        lp.psd(bmat([[X, coupling * I], [coupling * I, Y]]), margin=eps)
    status, x = lp.solve([(g.index[0, 0], 1.0)], what)
    coeffs = None
    if x is not None:
        coeffs = {"X": [x[v.index] for v in Xs], "Z": [x[v.index] for v in Zs],
                  "Y": x[Yv.index], "zbasis": zbasis}
    return status, (float(x[g.index[0, 0]]) if x is not None else np.nan), coeffs


def synthesis_lmi(pc, X, Y, rate_term, gamma):
    """``(Ψ, Γ, Λ)`` of the synthesis LMI ``Ψ + He(Γ Θ̂ Λ) < 0`` at one point.

    ``rate_term`` is the matrix in place of ``−Ẋ`` (``Z`` for the design, ``−Ẋ_v`` for a
    check at one rate vertex). Block order: x (X part), x (Y part), d, e.
    """
    n, nd, ne = pc.A.shape[0], pc.B1.shape[1], pc.C1.shape[0]
    nu, ny = pc.B2.shape[1], pc.C2.shape[0]
    T = np.block([[pc.A @ X + 0.5 * rate_term, pc.A, pc.B1, (pc.C1 @ X).T],
                  [np.zeros((n, n)), Y @ pc.A, Y @ pc.B1, pc.C1.T],
                  [np.zeros((nd, 2 * n)), -0.5 * gamma * np.eye(nd), pc.D11.T],
                  [np.zeros((ne, 2 * n + nd)), -0.5 * gamma * np.eye(ne)]])
    G = np.block([[np.zeros((n, n)), pc.B2], [np.eye(n), np.zeros((n, nu))],
                  [np.zeros((nd, n + nu))], [np.zeros((ne, n)), pc.D12]])
    L = np.block([[np.eye(n), np.zeros((n, n + nd + ne))],
                  [np.zeros((ny, n)), pc.C2, pc.D21, np.zeros((ny, ne))]])
    return T + T.T, G, L


def _coordinates(Psi, G):
    """``U, R`` (``Γ = U R``), ``N`` (orthonormal basis of ``range(Γ)⊥``), ``Ψ_nn``, ``Ψ_un``."""
    U, R = np.linalg.qr(G)
    N = null_space(G.T)
    Pnn = N.T @ Psi @ N
    worst = float(np.linalg.eigvalsh(Pnn).max())
    if worst >= 0:
        raise SynthesisError(f"explicit controller: the projected LMI fails here (largest "
                             f"eigenvalue {worst:.3g} >= 0)")
    return U, R, N, Pnn, U.T @ Psi @ N


def smallest_r(Psi, G):
    """Smallest r with ``r Γ Γᵀ − Ψ > 0``: ``λ_max(R⁻¹ (Ψ_uu − Ψ_un Ψ_nn⁻¹ Ψ_nu) R⁻ᵀ)``
    (0 if that is negative)."""
    U, R, N, Pnn, Pun = _coordinates(Psi, G)
    Q = U.T @ Psi @ U - Pun @ np.linalg.solve(Pnn, Pun.T)
    Ri = np.linalg.inv(R)
    M = Ri @ Q @ Ri.T
    return max(float(np.linalg.eigvalsh(0.5 * (M + M.T)).max()), 0.0)


def central_solution(Psi, G, L, r=None):
    """Central solution ``−r Γᵀ Φ Λᵀ (Λ Φ Λᵀ)⁻¹``, ``Φ = (r Γ Γᵀ − Ψ)⁻¹``, of
    ``Ψ + He(Γ Θ Λ) < 0`` (Iwasaki & Skelton 1994), for ``r`` above :func:`smallest_r`.

    ``r=None`` gives the limit r → ∞: with ``Γ = U R`` (U orthonormal) and ``N`` an
    orthonormal basis of ``range(Γ)⊥``, ``r Γᵀ Φ → R⁻¹ (Uᵀ − Ψ_un Ψ_nn⁻¹ Nᵀ)`` and
    ``Φ → N (−Ψ_nn)⁻¹ Nᵀ``, where ``Ψ_nn = Nᵀ Ψ N < 0`` is the projected LMI. Smaller r
    gives smaller controller variables. Raises SynthesisError when the projected LMI is
    not negative definite here, or r is too small.
    """
    U, R, N, Pnn, Pun = _coordinates(Psi, G)
    if r is None:
        Omega = np.linalg.solve(R, U.T - Pun @ np.linalg.solve(Pnn, N.T))
        LN = L @ N
        return -Omega @ L.T @ np.linalg.inv(LN @ np.linalg.solve(-Pnn, LN.T))
    H = r * G @ G.T - Psi
    if np.linalg.eigvalsh(H).min() <= 0:
        raise SynthesisError(f"explicit controller: r = {r:.6g} is below the smallest "
                             f"admissible value {smallest_r(Psi, G):.6g} here")
    Phi = np.linalg.inv(H)
    return -r * G.T @ Phi @ L.T @ np.linalg.inv(L @ Phi @ L.T)


def _split(Th, n):
    return Th[:n, :n], Th[:n, n:], Th[n:, :n], Th[n:, n:]


def lmi_violation(pc, X, Y, Xdots, gamma, Th):
    """Largest eigenvalue of ``Ψ_v + He(Γ Θ̂ Λ)`` over the rate vertices (``Xdots``: Ẋ_v)."""
    worst = -np.inf
    for Xd in Xdots:
        Psi, G, L = synthesis_lmi(pc, X, Y, -Xd, gamma)
        H = G @ Th @ L
        worst = max(worst, float(np.linalg.eigvalsh(Psi + H + H.T).max()))
    return worst


def fit_controller_variables(frozen_at, thetas_design, basis, coeffs, vertices, gamma,
                             max_degree=MAX_FIT_DEGREE, r_factor=R_FACTOR, progress=None):
    """Sample the explicit controller variables and fit them by polynomials in θ.

    Parameters
    ----------
    frozen_at : callable(theta) -> frozen plant matrices
    thetas_design : (N, k) ndarray
        Design grid (the fit uses it, and is checked at its cell centres).
    basis : LyapunovBasis
        Basis of X(θ).
    coeffs : dict
        From :func:`projected_lmis`.
    vertices : (V, k) ndarray
    gamma : float
        Level the controller variables are built for (above γ_opt).
    max_degree : int
    r_factor : float or None
        r of :func:`central_solution` = ``r_factor`` × the largest :func:`smallest_r` over
        the fit and check points (one constant r keeps the variables smooth in θ).

    Returns
    -------
    (LyapunovBasis, list, dict)
        The controller basis, its coefficients ``[(Â_j, B̂_j, Ĉ_j, D̂_j)]`` and ``degree``,
        ``fit_points``, ``check_points``, ``lmi_max_eig`` (largest eigenvalue of the vertex
        LMIs with the fitted variables over fit and check points; < 0 means they hold),
        ``time_s``.
    """
    say = progress or (lambda m: None)
    t0 = time.perf_counter()
    k = thetas_design.shape[1]
    per_axis = int(round(len(thetas_design) ** (1.0 / k))) if k else 1
    checks = midpoints(k, per_axis) if per_axis > 1 else np.zeros((0, k))
    Y = coeffs["Y"]
    zbasis = coeffs["zbasis"]

    def point(th):
        pc = frozen_at(th)
        X = sum(f * Xj for f, Xj in zip(basis.values(th), coeffs["X"]))
        if coeffs["Z"]:
            Z = sum(f * Zj for f, Zj in zip(zbasis.values(th), coeffs["Z"]))
            Xdots = [sum(w * Xj for w, Xj in zip(basis.rate_weights(th, v), coeffs["X"]))
                     for v in vertices]
        else:
            Z, Xdots = np.zeros_like(X), [np.zeros_like(X)]
        return pc, X, Z, Xdots

    fits = [point(th) for th in thetas_design]
    held = [point(th) for th in checks]
    n = Y.shape[0]
    lmis = [synthesis_lmi(pc, X, Y, Z, gamma) for pc, X, Z, _ in fits]
    try:
        r = None if r_factor is None else r_factor * max(
            [smallest_r(Psi, G) for Psi, G, _ in lmis] +
            [smallest_r(*synthesis_lmi(pc, X, Y, Z, gamma)[:2]) for pc, X, Z, _ in held])
        samples = np.stack([central_solution(*lmi, r=r) for lmi in lmis])
    except SynthesisError as exc:
        raise SynthesisError(f"{exc}: the projected SDP's solution does not hold on the whole "
                             "design grid and its cell centres") from None
    best = None
    for deg in range(0, int(max_degree) + 1):
        if deg > per_axis - 1:
            break
        kb = LyapunovBasis(k, deg)
        V = np.array([kb.values(th) for th in thetas_design])
        coef = np.linalg.lstsq(V, samples.reshape(len(samples), -1), rcond=None)[0]
        coef = coef.reshape((len(kb),) + samples.shape[1:])
        value = lambda th: np.tensordot(kb.values(th), coef, axes=1)      # noqa: E731
        worst = max(lmi_violation(pc, X, Y, Xd, gamma, value(th))
                    for th, (pc, X, _, Xd) in list(zip(thetas_design, fits)) +
                    list(zip(checks, held)))
        say(f"controller variables: degree {deg} fit, vertex LMIs largest eigenvalue "
            f"{worst:.3g} over {len(fits)} fit and {len(held)} check points")
        if best is None or worst < best[2]:
            best = (kb, coef, worst, deg)
        if worst < 0:
            break
    kb, coef, worst, deg = best
    K = [_split(c, n) for c in coef]
    info = {"degree": int(deg), "fit_points": int(len(fits)), "check_points": int(len(held)),
            "lmi_max_eig": float(worst), "time_s": time.perf_counter() - t0}
    return kb, K, info

