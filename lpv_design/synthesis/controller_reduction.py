"""Order reduction of scheduled controllers (balanced truncation / residualisation).

A scheduled controller is ``Fu(K, Θ)`` with an LTI part ``K(s)`` whose
inputs are ``[y_Θ, y]`` and outputs ``[u_Θ, u]`` (scheduling channels first,
lpv-lft/1). The reduction acts on ``K(s)`` as a MIMO LTI system with the
scheduling channels kept as ordinary I/O, so the reduced ``K_r`` is closed
by the *same* Θ (same blocks, same sizes) and stays a scheduled controller.

Unstable modes. Balanced truncation needs the controllability/observability
Gramians, which exist only for the stable part. ``K`` is split as
``K = K_s + K_u`` (ordered real Schur form, then a Sylvester equation
decouples the blocks): ``K_s`` holds the modes with ``Re λ < -stable_tol``,
``K_u`` the others (antistable and marginal, e.g. integrators). ``K_u`` is
kept exactly; ``K_s`` is balanced and reduced. The reduced controller is
``K_r = K_sr + K_u`` and on the imaginary axis

    ‖K - K_r‖∞ = ‖K_s - K_sr‖∞ <= 2 Σ_{i>r_s} σ_i     (σ_i Hankel singular values of K_s)

for both truncation and residualisation (Glover 1984; Liu & Anderson 1989).
The bound holds for the LTI part; the scheduled (closed-by-Θ) controller and
the closed loop are checked separately (μ before/after in the CLI).

Method (square-root balancing, Tombs & Postlethwaite 1987): Gramian
factors from the Lyapunov equations (symmetric eigen-square-roots, so
near-singular Gramians do not break a Cholesky), ``U Σ V' = svd(L_o' L_c)``,
``T = L_c V Σ^-1/2``, ``T^-1 = Σ^-1/2 U' L_o'``. Residualisation
(singular perturbation) keeps the DC gain of ``K_s``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla

from lpv_design.errors import LPVError, SynthesisError
from lpv_design.lft import LFTSystem
from lpv_design.synthesis.riccati import hinf_norm

__all__ = ["stable_antistable_split", "hankel_singular_values", "balanced_reduce",
           "modal_residualize", "ReducedController", "reduce_controller", "METHODS"]

METHODS = ("truncate", "residualize", "modal")


def _decoupled_split(A, B, C, first):
    """Split ``(A, B, C)`` into the decoupled modes where ``first(λ)`` holds and the others.

    Ordered real Schur form, then a Sylvester equation removes the coupling:
    ``C (sI - A)^-1 B = C1 (sI - A1)^-1 B1 + C2 (sI - A2)^-1 B2``.
    """
    A = np.asarray(A, float)
    n = A.shape[0]
    T, Z, ns = sla.schur(A, output="real", sort=lambda re, im: first(complex(re, im)))
    A11, A12, A22 = T[:ns, :ns], T[:ns, ns:], T[ns:, ns:]
    # [[I, X], [0, I]] decouples: A11 X - X A22 = -A12
    X = sla.solve_sylvester(A11, -A22, -A12) if ns and ns < n else np.zeros((ns, n - ns))
    Bz = Z.T @ B
    Cz = C @ Z
    # x_z = [[I, X],[0, I]] x_d  ->  B_d = [[I, -X],[0, I]] B_z,  C_d = C_z [[I, X],[0, I]]
    return ((A11, Bz[:ns] - X @ Bz[ns:], Cz[:, :ns]),
            (A22, Bz[ns:], Cz[:, :ns] @ X + Cz[:, ns:]))


def stable_antistable_split(A, B, C, stable_tol=1e-8):
    """Split ``(A, B, C)`` into decoupled stable and remaining parts.

    Parameters
    ----------
    A : (n, n) ndarray
    B : (n, m) ndarray
    C : (p, n) ndarray
    stable_tol : float
        Modes with ``Re λ < -stable_tol * max(1, max|λ|)`` are "stable".

    Returns
    -------
    (As, Bs, Cs), (Au, Bu, Cu) : tuples of ndarray
        ``C (sI - A)^-1 B = Cs (sI - As)^-1 Bs + Cu (sI - Au)^-1 Bu``.
    """
    A = np.asarray(A, float)
    if A.shape[0] == 0:
        e = (np.zeros((0, 0)), np.zeros((0, B.shape[1])), np.zeros((C.shape[0], 0)))
        return e, e
    thr = -stable_tol * max(1.0, float(np.abs(np.linalg.eigvals(A)).max()))
    return _decoupled_split(A, B, C, lambda lam: lam.real < thr)


def modal_residualize(A, B, C, D, order):
    """Keep the ``order`` slowest modes (smallest ``|λ|``) and residualise the others.

    The fast part ``C_f (sI - A_f)^-1 B_f`` is replaced by its DC gain
    ``-C_f A_f^-1 B_f``, so the DC gain is kept exactly and the error is small
    where ``|s|`` is far below the fast modes: the "truncate the fastest modes and
    residualise" step of controllers whose fastest poles lie far beyond the loop's
    bandwidth.

    Parameters
    ----------
    A, B, C, D : ndarray
        A stable system.
    order : int
        0 <= order <= n; must not split a complex-conjugate pair.

    Returns
    -------
    (Ar, Br, Cr, Dr, error) : reduced matrices and ``‖K - K_r‖∞`` (exact, from the
    fast part).
    """
    A, B, C, D = (np.asarray(x, float) for x in (A, B, C, D))
    n = A.shape[0]
    if not 0 <= order <= n:
        raise LPVError(f"order must be in 0..{n}, got order={order}")
    if order == n:
        return A, B, C, D.copy(), 0.0
    ev = np.linalg.eigvals(A)
    if ev.real.max() >= 0:
        raise SynthesisError(f"modal_residualize: A must be stable, max Re(eig) = {ev.real.max():.3g}")
    mags = np.sort(np.abs(ev))
    lo, hi = (mags[order - 1] if order else 0.0), mags[order]
    if hi - lo <= 1e-9 * hi:
        raise SynthesisError(f"modal_residualize: order {order} splits modes of equal modulus "
                             f"|λ| = {hi:.6g} (a complex pair); use order {order - 1} or {order + 1}")
    thr = 0.5 * (lo + hi)
    (As, Bs, Cs), (Af, Bf, Cf) = _decoupled_split(A, B, C, lambda lam: abs(lam) < thr)
    dc = Cf @ np.linalg.solve(Af, Bf)               # fast part's DC gain is -dc
    error = float(hinf_norm(Af, Bf, Cf, dc))        # ‖C_f (sI - A_f)^-1 B_f + C_f A_f^-1 B_f‖∞
    return As, Bs, Cs, D - dc, error


def _psd_sqrt_factor(W):
    """L with L L' = W for a symmetric PSD W (eigen-square-root, negative eigenvalues clipped)."""
    w, V = np.linalg.eigh(0.5 * (W + W.T))
    return V * np.sqrt(np.clip(w, 0.0, None))


def _gramian_factors(A, B, C):
    P = sla.solve_continuous_lyapunov(A, -B @ B.T)
    Q = sla.solve_continuous_lyapunov(A.T, -C.T @ C)
    return _psd_sqrt_factor(P), _psd_sqrt_factor(Q)


def hankel_singular_values(A, B, C):
    """Hankel singular values of a stable ``(A, B, C)`` (descending).

    Raises
    ------
    SynthesisError
        ``A`` has an eigenvalue with ``Re >= 0``.
    """
    A = np.asarray(A, float)
    if A.size == 0:
        return np.zeros(0)
    ev = np.linalg.eigvals(A)
    if ev.real.max() >= 0:
        raise SynthesisError(f"hankel_singular_values: A must be stable, max Re(eig) = "
                             f"{ev.real.max():.3g}")
    Lc, Lo = _gramian_factors(A, B, C)
    return np.linalg.svd(Lo.T @ Lc, compute_uv=False)


def balanced_reduce(A, B, C, D, order, method="truncate"):
    """Balanced truncation / residualisation of a *stable* system to ``order`` states.

    Parameters
    ----------
    A, B, C, D : ndarray
    order : int
        0 <= order <= n.
    method : {"truncate", "residualize"}

    Returns
    -------
    (Ar, Br, Cr, Dr, hsv) : reduced matrices and all Hankel singular values.
    """
    if method not in METHODS[:2]:
        raise LPVError(f"method must be one of {METHODS}, got method={method!r}")
    A, B, C, D = (np.asarray(x, float) for x in (A, B, C, D))
    n = A.shape[0]
    if not 0 <= order <= n:
        raise LPVError(f"order must be in 0..{n}, got order={order}")
    if n == 0:
        return A, B, C, D, np.zeros(0)
    ev = np.linalg.eigvals(A)
    if ev.real.max() >= 0:
        raise SynthesisError(f"balanced_reduce: A must be stable, max Re(eig) = {ev.real.max():.3g}")
    Lc, Lo = _gramian_factors(A, B, C)
    U, s, Vt = np.linalg.svd(Lo.T @ Lc)
    # states with a zero Hankel singular value are uncontrollable or unobservable: drop
    rank = int(np.sum(s > s[0] * 1e-14)) if s[0] > 0 else 0
    if order > rank:
        raise SynthesisError(f"balanced_reduce: order {order} exceeds the numerically minimal order "
                             f"{rank} (Hankel singular values {np.array2string(s, precision=3)})")
    if order == 0 and method == "truncate":
        return np.zeros((0, 0)), np.zeros((0, B.shape[1])), np.zeros((C.shape[0], 0)), D.copy(), s
    k = rank
    Si = 1.0 / np.sqrt(s[:k])
    T = Lc @ Vt[:k].T * Si            # n x k
    Ti = (Si[:, None] * U[:, :k].T) @ Lo.T   # k x n
    Ab, Bb, Cb = Ti @ A @ T, Ti @ B, C @ T
    if method == "truncate" or order == k:
        return Ab[:order, :order], Bb[:order], Cb[:, :order], D.copy(), s
    r = order
    A11, A12, A21, A22 = Ab[:r, :r], Ab[:r, r:], Ab[r:, :r], Ab[r:, r:]
    B1, B2, C1, C2 = Bb[:r], Bb[r:], Cb[:, :r], Cb[:, r:]
    cond = np.linalg.cond(A22)
    if not np.isfinite(cond) or cond > 1e12:
        raise SynthesisError(f"balanced_reduce: residualisation needs an invertible A22 "
                             f"(cond {cond:.3g}); use method='truncate'")
    X = np.linalg.solve(A22, np.hstack([A21, B2]))
    XA, XB = X[:, :r], X[:, r:]
    return (A11 - A12 @ XA, B1 - A12 @ XB, C1 - C2 @ XA, D - C2 @ XB, s)


@dataclass(frozen=True)
class ReducedController:
    """Outcome of :func:`reduce_controller`.

    Attributes
    ----------
    controller : LFTSystem
        Reduced scheduled controller (same blocks, inputs, outputs as the original).
    order_before, order_after : int
    n_unstable : int
        Modes kept exactly (antistable / marginal part).
    hsv : ndarray
        Hankel singular values of the stable part.
    error_bound : float
        Bound on ‖K - K_r‖∞ of the LTI parts (scheduling channels included):
        ``2 Σ`` of the discarded Hankel singular values for the balanced methods, the
        exact error for ``"modal"``; plus the exact error of the first step when
        ``residualize_above`` removed fast modes first.
    method : str
    residualize_above : float or None
        rad/s; stable modes faster than this were residualised before ``method``.
    n_fast_residualized : int
        How many.
    """

    controller: LFTSystem
    order_before: int
    order_after: int
    n_unstable: int
    hsv: np.ndarray
    error_bound: float
    method: str
    residualize_above: float | None = None
    n_fast_residualized: int = 0
    extra: dict = field(default_factory=dict)


def reduce_controller(K: LFTSystem, order, method="truncate", stable_tol=1e-8,
                      residualize_above=None):
    """Reduce the LTI part of a scheduled controller to ``order`` states.

    Parameters
    ----------
    K : LFTSystem
        Scheduled controller ``Fu(K, Θ)`` (scheduling blocks, no uncertainty).
    order : int
        Target number of states, ``n_unstable <= order <= K.nstates``.
    method : {"truncate", "residualize", "modal"}
        Balanced truncation or balanced residualisation of the stable part, or
        residualisation of its fastest modes (:func:`modal_residualize`).
    stable_tol : float
        See :func:`stable_antistable_split`.
    residualize_above : float, optional
        rad/s. First residualise every stable mode with ``|λ|`` above it
        (:func:`modal_residualize`), then reduce what is left by ``method``. For
        controllers whose few very fast, high-gain modes dominate the Hankel singular
        values, so that balancing alone misjudges the rest.

    Returns
    -------
    ReducedController

    Raises
    ------
    LPVError
        Bad ``order`` / ``method``, or ``K`` has uncertainty blocks.
    SynthesisError
        ``order`` smaller than the number of unstable/marginal modes.
    """
    if any(not b.is_scheduling for b in K.blocks):
        raise LPVError(f"reduce_controller: controller has non-scheduling blocks "
                       f"{[b.name for b in K.blocks if not b.is_scheduling]}")
    if int(order) != order or order < 0:
        raise LPVError(f"order must be an integer >= 0, got order={order!r}")
    order = int(order)
    n = K.nstates
    if order > n:
        raise LPVError(f"order={order} exceeds the controller's {n} states")
    if method not in METHODS:
        raise LPVError(f"method must be one of {METHODS}, got method={method!r}")
    (As, Bs, Cs), (Au, Bu, Cu) = stable_antistable_split(K.A, K.B, K.C, stable_tol)
    nu = Au.shape[0]
    if order < nu:
        ev = np.linalg.eigvals(Au)
        raise SynthesisError(f"reduce_controller: order={order} is below the {nu} unstable/marginal "
                             f"modes of K, kept exactly (eigenvalues {np.round(ev, 4).tolist()})")
    kept = order - nu
    Ds, first_error, n_fast = K.D, 0.0, 0
    if residualize_above is not None:
        if not (np.isfinite(residualize_above) and residualize_above > 0):
            raise LPVError(f"residualize_above must be a positive number of rad/s, got "
                           f"{residualize_above!r}")
        n_slow = int(np.sum(np.abs(np.linalg.eigvals(As)) <= residualize_above))
        n_fast = As.shape[0] - n_slow
        if kept > n_slow:
            raise LPVError(f"order={order} exceeds the {n_slow + nu} states left after "
                           f"residualising the {n_fast} modes faster than "
                           f"{residualize_above:g} rad/s")
        As, Bs, Cs, Ds, first_error = modal_residualize(As, Bs, Cs, Ds, n_slow)
    if method == "modal":
        Ar, Br, Cr, Dr, bound = modal_residualize(As, Bs, Cs, Ds, kept)
        hsv = hankel_singular_values(As, Bs, Cs)
    else:
        Ar, Br, Cr, Dr, hsv = balanced_reduce(As, Bs, Cs, Ds, kept, method)
        bound = float(2.0 * np.sum(hsv[kept:]))
    bound += first_error
    A2 = sla.block_diag(Ar, Au)
    B2 = np.vstack([Br, Bu])
    C2 = np.hstack([Cr, Cu])
    red = LFTSystem(A2, B2, C2, Dr, K.blocks, K.inputs, K.outputs,
                    [f"xr{k}" for k in range(order)], K.dt)
    return ReducedController(controller=red, order_before=n, order_after=order, n_unstable=nu,
                             hsv=hsv, error_bound=bound, method=method,
                             residualize_above=residualize_above, n_fast_residualized=n_fast)
