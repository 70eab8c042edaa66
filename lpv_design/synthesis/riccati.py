"""Independent LTI H∞ computations used to cross-check the LMI synthesis.

* :func:`hinf_norm` — H∞ norm of a stable LTI system by bisection on the
  imaginary-axis eigenvalues of the Hamiltonian (Boyd–Balakrishnan test).
* :func:`riccati_gamma_opt` — optimal γ of the regular output-feedback H∞
  problem by γ-bisection on the Glover–Doyle (DGKF) Riccati conditions in the
  general form with D11 ≠ 0 (Zhou, Doyle & Glover, *Robust and Optimal
  Control*, §17 "general case"), after normalising D12 → [0; I] and
  D21 → [0 I] by orthogonal rotations of e, d and invertible transforms of u, y.
  Riccati equations are solved with :func:`scipy.linalg.solve_continuous_are`.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla

from lpv_design.errors import SynthesisError

__all__ = ["hinf_norm", "riccati_gamma_opt", "riccati_feasible", "normalize_regular"]


#: γ doubling stops (SynthesisError) beyond this multiple of the frequency-grid lower bound
#: (the grid bound is within a few × of the peak for any resolvable system)
_GAMMA_LIMIT = 1e12


def _hamiltonian_has_jw(A, B, C, D, gamma, tol=1e-8):
    nin = B.shape[1]
    Rm = gamma ** 2 * np.eye(nin) - D.T @ D
    Ri = np.linalg.inv(Rm)
    Ah = A + B @ Ri @ D.T @ C
    H = np.block([[Ah, B @ Ri @ B.T],
                  [-C.T @ (np.eye(C.shape[0]) + D @ Ri @ D.T) @ C, -Ah.T]])
    ev = np.linalg.eigvals(H)
    scale = 1.0 + np.abs(ev)
    return np.any(np.abs(ev.real) < tol * scale), ev


def hinf_norm(A, B, C, D, rtol=1e-7, w_grid=None):
    """H∞ norm of the stable continuous-time system (A, B, C, D).

    Parameters
    ----------
    A : (n, n), B : (n, m), C : (p, n), D : (p, m) ndarray
    rtol : float
        Relative accuracy of the bisection.
    w_grid : ndarray, optional
        Frequencies (rad/s) for the initial lower bound.

    Returns
    -------
    float
        ``sup_ω σ̄(D + C (jωI - A)^-1 B)``; ``inf`` if A is not Hurwitz.
    """
    A, B, C, D = (np.atleast_2d(np.asarray(M, float)) for M in (A, B, C, D))
    n = A.shape[0] if A.size else 0
    D = D.reshape(C.shape[0] if n else D.shape[0], -1)
    if n == 0:
        return float(np.linalg.norm(D, 2)) if D.size else 0.0
    if np.linalg.eigvals(A).real.max() >= 0:
        return float("inf")
    if w_grid is None:
        ev = np.abs(np.linalg.eigvals(A))
        w_grid = np.r_[0.0, np.logspace(np.log10(max(ev.min(), 1e-6)) - 2,
                                        np.log10(ev.max()) + 2, 200), ev]
    lo = np.linalg.norm(D, 2) if D.size else 0.0
    I = np.eye(n)
    for w in w_grid:
        G = D + C @ np.linalg.solve(1j * w * I - A, B)
        lo = max(lo, np.linalg.svd(G, compute_uv=False)[0])
    if lo == 0.0:
        return 0.0
    hi, limit = 2.0 * lo, _GAMMA_LIMIT * lo
    while _hamiltonian_has_jw(A, B, C, D, hi)[0]:
        lo, hi = hi, 2 * hi
        if hi > limit:
            lam = np.linalg.eigvals(A)
            worst = lam[np.argmin(np.abs(lam.real) / np.maximum(np.abs(lam), 1e-300))]
            raise SynthesisError(f"hinf_norm: the Hamiltonian keeps imaginary-axis eigenvalues "
                                 f"up to γ = {hi:.3g}: the pole {worst:.6g} lies within the "
                                 f"test's relative tolerance of the imaginary axis, so the "
                                 f"norm is not resolved numerically")
    while hi - lo > rtol * hi:
        mid = 0.5 * (lo + hi)
        jw, ev = _hamiltonian_has_jw(A, B, C, D, mid)
        if jw:
            # the peak is above mid; raise the lower bound using the crossing frequencies
            ws = np.abs(ev[np.abs(ev.real) < 1e-8 * (1 + np.abs(ev))].imag)
            best = mid
            for w in ws:
                G = D + C @ np.linalg.solve(1j * w * I - A, B)
                best = max(best, np.linalg.svd(G, compute_uv=False)[0])
            lo = min(best, hi) if best > mid else mid
        else:
            hi = mid
    return float(hi)


def normalize_regular(A, B1, B2, C1, C2, D11, D12, D21, tol=1e-9):
    """Rotate the plant so that D12 = [0; I] and D21 = [0 I] (γ-invariant).

    Returns the transformed (A, B1, B2, C1, C2, D11, D12, D21) plus the
    partition sizes of D11 (rows: n_e - n_u, n_u; cols: n_d - n_y, n_y).

    Raises
    ------
    SynthesisError
        D12 not of full column rank or D21 not of full row rank (singular problem).
    """
    ne, nu = D12.shape
    ny, nd = D21.shape
    s12 = np.linalg.svd(D12, compute_uv=False)
    s21 = np.linalg.svd(D21, compute_uv=False)
    if nu > ne or s12.min() <= tol * max(1, s12.max()):
        raise SynthesisError(f"Riccati check: D12 ({ne}x{nu}) is not of full column rank "
                             f"(singular values {s12})")
    if ny > nd or s21.min() <= tol * max(1, s21.max()):
        raise SynthesisError(f"Riccati check: D21 ({ny}x{nd}) is not of full row rank "
                             f"(singular values {s21})")
    Q, Rr = np.linalg.qr(D12, mode="complete")       # D12 = Q [Ru; 0]
    Ru = Rr[:nu]
    Ue = np.vstack([Q[:, nu:].T, Q[:, :nu].T])        # e~ = Ue e, orthogonal
    Tu = np.linalg.inv(Ru)                            # u = Tu u~
    Qd, Rd = np.linalg.qr(D21.T, mode="complete")     # D21' = Qd [Ry'; 0]
    Ry = Rd[:ny].T
    Vd = np.hstack([Qd[:, ny:], Qd[:, :ny]])          # d = Vd d~, orthogonal
    Ty = np.linalg.inv(Ry)                            # y~ = Ty y
    B1n, B2n = B1 @ Vd, B2 @ Tu
    C1n, C2n = Ue @ C1, Ty @ C2
    D11n, D12n, D21n = Ue @ D11 @ Vd, Ue @ D12 @ Tu, Ty @ D21 @ Vd
    return (A, B1n, B2n, C1n, C2n, D11n, D12n, D21n), (ne - nu, nu, nd - ny, ny)


def _are(a, b, q, r, s):
    X = sla.solve_continuous_are(a, b, q, r, s=s)
    X = (X + X.T) / 2
    F = np.linalg.solve(r, b.T @ X + s.T)
    Acl = a - b @ F
    res = a.T @ X + X @ a - (X @ b + s) @ F + q
    scale = 1 + np.abs(X).max() * (1 + np.abs(a).max())
    if not np.all(np.isfinite(X)) or np.abs(res).max() > 1e-6 * scale:
        raise np.linalg.LinAlgError("inaccurate Riccati solution")
    if np.linalg.eigvals(Acl).real.max() >= -1e-9:
        raise np.linalg.LinAlgError("non-stabilising Riccati solution")
    return X


def riccati_feasible(plant_n, gamma, sizes):
    """True iff γ is achievable (strictly) for the normalised regular plant."""
    A, B1, B2, C1, C2, D11, D12, D21 = plant_n
    p1, p2, m1, m2 = sizes  # rows/cols partition of D11
    D1111, D1112 = D11[:p1, :m1], D11[:p1, m1:]
    D1121 = D11[p1:, :m1]
    par = max(np.linalg.norm(np.hstack([D1111, D1112]), 2) if p1 else 0.0,
              np.linalg.norm(np.vstack([D1111, D1121]), 2) if m1 else 0.0)
    if gamma <= par:
        return False
    nd, nu = B1.shape[1], B2.shape[1]
    ne, ny = C1.shape[0], C2.shape[0]
    n = A.shape[0]
    B = np.hstack([B1, B2])
    D1d = np.hstack([D11, D12])
    Rx = D1d.T @ D1d - sla.block_diag(gamma ** 2 * np.eye(nd), np.zeros((nu, nu)))
    C = np.vstack([C1, C2])
    Dd1 = np.vstack([D11, D21])
    Ry = Dd1 @ Dd1.T - sla.block_diag(gamma ** 2 * np.eye(ne), np.zeros((ny, ny)))
    try:
        X = _are(A, B, C1.T @ C1, Rx, C1.T @ D1d)
        Y = _are(A.T, C.T, B1 @ B1.T, Ry, B1 @ Dd1.T)
    except (np.linalg.LinAlgError, ValueError):
        return False
    tol = 1e-9 * max(1.0, np.abs(X).max(), np.abs(Y).max())
    if np.linalg.eigvalsh(X).min() < -tol or np.linalg.eigvalsh(Y).min() < -tol:
        return False
    rho = np.abs(np.linalg.eigvals(X @ Y)).max() if n else 0.0
    return rho < gamma ** 2


def riccati_gamma_opt(A, B1, B2, C1, C2, D11, D12, D21, rtol=1e-6, gamma_max=1e8):
    """Optimal H∞ level of a regular LTI problem by Riccati γ-bisection.

    Parameters
    ----------
    A : (n, n); B1 : (n, n_d); B2 : (n, n_u); C1 : (n_e, n); C2 : (n_y, n)
    D11 : (n_e, n_d); D12 : (n_e, n_u) full column rank; D21 : (n_y, n_d) full row rank
        D22 is assumed 0 (it does not change γ_opt).
    rtol : float

    Returns
    -------
    float
        γ_opt (upper end of the final bracket).

    Raises
    ------
    SynthesisError
        Singular problem, or no γ <= gamma_max feasible.
    """
    mats = [np.atleast_2d(np.asarray(M, float)) for M in (A, B1, B2, C1, C2, D11, D12, D21)]
    plant_n, sizes = normalize_regular(*mats)
    hi = 1.0
    while not riccati_feasible(plant_n, hi, sizes):
        hi *= 2
        if hi > gamma_max:
            raise SynthesisError(f"Riccati check: no gamma <= {gamma_max:g} feasible")
    lo = 0.0
    while hi - lo > rtol * hi:
        mid = 0.5 * (lo + hi)
        if riccati_feasible(plant_n, mid, sizes):
            hi = mid
        else:
            lo = mid
    return float(hi)
