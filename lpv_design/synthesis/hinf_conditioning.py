"""Diagonal balancing of the plant's states and scheduling channels before the LMIs are solved."""

from __future__ import annotations

import numpy as np

from lpv_design.synthesis.hinf_types import PlantData


def balance_matrices(A, B, C, iterations=20, max_log2=16):
    """Diagonal state scaling ``x = T x_b`` (powers of 2) equalising row/column norms.

    Off-diagonal row norms of ``[A B]`` and column norms of ``[A; C]`` are
    equalised state by state; each scale stays within ``2**+-max_log2``.

    Returns
    -------
    (A_b, B_b, C_b, t)
        Balanced matrices and the diagonal ``t`` of ``T``.
    """
    A, B, C = A.copy(), B.copy(), C.copy()
    n = A.shape[0]
    t = np.ones(n)
    for _ in range(iterations):
        changed = False
        for i in range(n):
            r = np.linalg.norm(np.r_[np.delete(A[i], i), B[i]])
            c = np.linalg.norm(np.r_[np.delete(A[:, i], i), C[:, i]])
            if r == 0 or c == 0:
                continue
            f = 2.0 ** np.round(0.5 * np.log2(r / c))
            f = float(np.clip(f * t[i], 2.0 ** -max_log2, 2.0 ** max_log2) / t[i])
            if f != 1.0:
                # x_i = f x_b,i: row i of A, B divided by f, column i of A, C times f
                A[i] /= f
                B[i] /= f
                A[:, i] *= f
                C[:, i] *= f
                t[i] *= f
                changed = True
        if not changed:
            break
    return A, B, C, t


def balance_states(pd: PlantData, iterations=20):
    """Diagonal state scaling x = T x_b (powers of 2) equalising row/column norms of [A B; C].

    γ and the controller do not depend on the plant's state coordinates, but the
    LMIs' numerical conditioning does (e.g. a 20.2/(s + 20.2) actuator feeding
    M_δe ≈ -12 gives an entry ≈ -240 in A next to weights with poles at 0.02).

    Returns
    -------
    (PlantData, ndarray)
        The balanced plant and the diagonal of T.
    """
    if pd.n == 0:
        return pd, np.ones(0)
    A, B, C, t = balance_matrices(pd.A, pd.B, pd.C, iterations)
    return PlantData(A, B, C, pd.D, pd.theta_sizes, pd.n_d, pd.n_u, pd.n_e, pd.n_y,
                     pd.theta_names), t


def balance_theta_channels(pd: PlantData, iterations=20, max_log2=30):
    """Scale each scheduling channel j: its input by f_j, its output by 1/f_j (powers of 2).

    ``diag(f)`` commutes with ``Θ = diag(θ_i I)``, so the plant as a function of θ (and
    every controller for it) is unchanged; the row norm of the channel's output
    ``[C_θ D_θ·]`` and the column norm of its input ``[B_θ; D_·θ]`` are equalised. A
    narrow envelope box gives channels of size 1e-2 in and 1e2 out, on which the
    synthesis LMIs fail numerically.

    Returns
    -------
    (PlantData, ndarray)
        The balanced plant and ``f``.
    """
    rt = pd.rt
    B, C, D = pd.B.copy(), pd.C.copy(), pd.D.copy()
    f = np.ones(rt)
    for _ in range(iterations):
        changed = False
        for j in range(rt):
            r = np.linalg.norm(np.r_[C[j], np.delete(D[j], j)])
            c = np.linalg.norm(np.r_[B[:, j], np.delete(D[:, j], j)])
            if r == 0 or c == 0:
                continue
            g = 2.0 ** np.round(0.5 * np.log2(r / c))
            g = float(np.clip(g * f[j], 2.0 ** -max_log2, 2.0 ** max_log2) / f[j])
            if g != 1.0:
                B[:, j] *= g
                D[:, j] *= g
                C[j] /= g
                D[j] /= g
                f[j] *= g
                changed = True
        if not changed:
            break
    return PlantData(pd.A, B, C, D, pd.theta_sizes, pd.n_d, pd.n_u, pd.n_e, pd.n_y,
                     pd.theta_names), f


def scaled_theta_plant(pd: PlantData, r):
    """Plant with the dθ columns of B and D multiplied by ``r`` (scheduling range |θ| <= r)."""
    B, D = pd.B.copy(), pd.D.copy()
    B[:, :pd.rt] *= r
    D[:, :pd.rt] *= r
    return PlantData(pd.A, B, pd.C, D, pd.theta_sizes, pd.n_d, pd.n_u, pd.n_e, pd.n_y,
                     pd.theta_names)
