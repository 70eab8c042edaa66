"""Plant data, results and small matrix helpers of the gain-scheduled H∞ synthesis (docs/method.md §2)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from lpv_design.errors import SynthesisError


SOLVER = "CLARABEL"
OK_STATUSES = ("optimal",)
# --------------------------------------------------------------------------- data
@dataclass(frozen=True)
class PlantData:
    """Partitioned LFT-LPV generalised plant (continuous time).

    Parameters
    ----------
    A : (n, n) ndarray
    B : (n, rθ + n_d + n_u) ndarray
        Columns ordered [dθ | d | u].
    C : (rθ + n_e + n_y, n) ndarray
        Rows ordered [eθ | e | y].
    D : (rθ + n_e + n_y, rθ + n_d + n_u) ndarray
    theta_sizes : tuple of int
        Repetitions r_i of each scheduling parameter, in channel order
        (rθ = Σ r_i). Empty for a plain LTI problem.
    n_d, n_u, n_e, n_y : int
        Exogenous inputs, control inputs, performance outputs, measurements.
    theta_names : tuple of str, optional
        Parameter names (used only in messages and controller metadata).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    theta_sizes: tuple
    n_d: int
    n_u: int
    n_e: int
    n_y: int
    theta_names: tuple = ()

    def __post_init__(self):
        A = np.atleast_2d(np.asarray(self.A, dtype=float))
        n = A.shape[0] if A.size else 0
        A = A.reshape(n, n)
        sizes = tuple(int(r) for r in self.theta_sizes)
        rt = sum(sizes)
        nin = rt + int(self.n_d) + int(self.n_u)
        nout = rt + int(self.n_e) + int(self.n_y)
        B = np.asarray(self.B, dtype=float).reshape(n, nin)
        C = np.asarray(self.C, dtype=float).reshape(nout, n)
        D = np.asarray(self.D, dtype=float)
        if D.shape != (nout, nin):
            raise SynthesisError(f"PlantData: D has shape {D.shape}, expected {(nout, nin)} "
                                 f"(theta_sizes={sizes}, n_d={self.n_d}, n_u={self.n_u}, "
                                 f"n_e={self.n_e}, n_y={self.n_y})")
        if any(r <= 0 for r in sizes):
            raise SynthesisError(f"PlantData: theta_sizes must be positive, got {sizes}")
        for name, M in (("A", A), ("B", B), ("C", C), ("D", D)):
            if not np.all(np.isfinite(M)):
                raise SynthesisError(f"PlantData: {name} has non-finite entries")
        if self.n_u <= 0 or self.n_y <= 0:
            raise SynthesisError(f"PlantData: need n_u >= 1 and n_y >= 1, got n_u={self.n_u}, "
                                 f"n_y={self.n_y}")
        names = tuple(self.theta_names) or tuple(f"theta{i}" for i in range(len(sizes)))
        if len(names) != len(sizes):
            raise SynthesisError(f"PlantData: {len(names)} theta_names for {len(sizes)} sizes")
        object.__setattr__(self, "A", A)
        object.__setattr__(self, "B", B)
        object.__setattr__(self, "C", C)
        object.__setattr__(self, "D", D)
        object.__setattr__(self, "theta_sizes", sizes)
        object.__setattr__(self, "theta_names", names)
        for k in ("n_d", "n_u", "n_e", "n_y"):
            object.__setattr__(self, k, int(getattr(self, k)))

    @property
    def n(self):
        return self.A.shape[0]

    @property
    def rt(self):
        return sum(self.theta_sizes)

    def parts(self):
        """Return the docs/method.md §2 sub-matrices as a dict (keys 'A', 'Bt', 'B1', ..., 'D22')."""
        rt, nd, nu, ne, ny = self.rt, self.n_d, self.n_u, self.n_e, self.n_y
        ci = [slice(0, rt), slice(rt, rt + nd), slice(rt + nd, rt + nd + nu)]
        ro = [slice(0, rt), slice(rt, rt + ne), slice(rt + ne, rt + ne + ny)]
        tags_in, tags_out = ("t", "1", "2"), ("t", "1", "2")
        p = {"A": self.A}
        for j, cj in zip(tags_in, ci):
            p["B" + j] = self.B[:, cj]
        for i, ri in zip(tags_out, ro):
            p["C" + i] = self.C[ri, :]
            for j, cj in zip(tags_in, ci):
                p["D" + i + j] = self.D[ri, cj]
        return p

    def frozen(self, theta):
        """LTI (A, B, C, D) from d to e/y ... with Θ closed at ``theta`` (len = #params).

        Returns
        -------
        tuple of ndarray
            (A, B, C, D) of the plant with the scheduling channels closed; inputs
            [d, u], outputs [e, y].
        """
        Th = theta_matrix(self.theta_sizes, theta)
        return close_upper(self.A, self.B, self.C, self.D, Th)


@dataclass(frozen=True)
class GammaResult:
    """Outcome of the γ minimisation (step 1)."""

    gamma: float
    R: np.ndarray
    S: np.ndarray
    L3: tuple
    J3: tuple
    method: str
    normalization: str
    solve_time_s: float
    n_solves: int
    history: tuple = ()
    status: str = "optimal"


@dataclass(frozen=True)
class ControllerData:
    """LTI part of the scheduled controller K_a (scheduled by the same Θ).

    Inputs ordered [yθ (Σ r_i) | y (n_y)], outputs [uθ (Σ r_i) | u (n_u)]
    (block channels first, the lpv-lft/1 convention); the scheduled controller
    is the upper LFT Fu(K_a, Θ) with yθ = Θ uθ.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    theta_sizes: tuple
    n_y: int
    n_u: int

    def frozen(self, theta):
        """(A, B, C, D) of the frozen controller y -> u at ``theta``."""
        Th = theta_matrix(self.theta_sizes, theta)
        return close_upper(self.A, self.B, self.C, self.D, Th)


@dataclass(frozen=True)
class SynthesisResult:
    """Result of :func:`lpv_hinf`.

    Attributes
    ----------
    controller : ControllerData
    gamma : float
        Level certified by the reconstruction LMI, γ_rec = (1 + δ) γ_opt.
    gamma_opt : float
        Minimal γ of the LMI conditions.
    delta : float
    normalization : str
    cond_xcl, cond_lcl : float
        Condition numbers of the closed-loop Lyapunov matrix and scaling.
    omega_norm : float
        ‖[A_K B_K; C_K D_K]‖₂ (bounds the controller's LTI-part poles).
    fastest_pole : float
        max |p| over the eigenvalues of A_K (LTI part; frozen values are checked
        by :mod:`lpv_design.synthesis.verify`), rad/s.
    times : dict
        Seconds spent in 'gamma', 'conditioning', 'controller', 'total'.
    X_cl, L_cl : ndarray
        Closed-loop certificate (state Lyapunov matrix, scaling on the
        augmented scheduling channels ordered per parameter [plant r_i, ctrl r_i], in the
        coordinates of :func:`balance_theta_channels`).
    """

    controller: ControllerData
    gamma: float
    gamma_opt: float
    delta: float
    normalization: str
    cond_xcl: float
    cond_lcl: float
    omega_norm: float
    fastest_pole: float
    times: dict
    X_cl: np.ndarray
    L_cl: np.ndarray
    solver: str = SOLVER
    gamma_result: GammaResult | None = None
    status: str = "optimal"
    extra: dict = field(default_factory=dict)


# --------------------------------------------------------------------------- helpers
def theta_matrix(sizes, theta):
    """Θ = blockdiag(θ_i I_{r_i}) as a dense (Σr, Σr) array."""
    theta = np.atleast_1d(np.asarray(theta, dtype=float))
    if theta.shape != (len(sizes),):
        raise SynthesisError(f"theta has shape {theta.shape}, expected ({len(sizes)},)")
    return np.diag(np.repeat(theta, sizes)) if sizes else np.zeros((0, 0))


def close_upper(A, B, C, D, Th):
    """Close the first ``Th.shape[0]`` channels of (A,B,C,D) with w = Th z (upper LFT)."""
    r = Th.shape[0]
    if r == 0:
        return A, B, C, D
    B1, B2 = B[:, :r], B[:, r:]
    C1, C2 = C[:r], C[r:]
    D11, D12, D21, D22 = D[:r, :r], D[:r, r:], D[r:, :r], D[r:, r:]
    Mw = np.eye(r) - Th @ D11
    if np.linalg.cond(Mw) > 1e12:
        from lpv_design.errors import WellPosednessError
        raise WellPosednessError(f"I - Theta*D_blk is singular (cond {np.linalg.cond(Mw):.3g})")
    K = np.linalg.solve(Mw, Th)  # (I - Θ D11)^-1 Θ
    return (A + B1 @ K @ C1, B2 + B1 @ K @ D12, C2 + D21 @ K @ C1, D22 + D21 @ K @ D12)


def null_space(M, rtol=1e-9):
    """Orthonormal basis of Ker M by SVD (columns); handles empty and rank-deficient M.

    Parameters
    ----------
    M : (p, q) ndarray
    rtol : float
        Singular values below ``rtol * max(1, σ_max)`` count as zero.

    Returns
    -------
    (q, q - rank) ndarray
    """
    M = np.asarray(M, dtype=float)
    q = M.shape[1]
    if M.shape[0] == 0 or q == 0:
        return np.eye(q)
    _, s, vh = np.linalg.svd(M)
    tol = rtol * max(1.0, s[0] if s.size else 0.0)
    rank = int(np.sum(s > tol))
    return vh[rank:].T.copy()
