"""HL-20 longitudinal LFT-LPV modelling problem (paper 2, SPEC.md §5).

Pipeline: reference trajectory -> trim at a Mach grid -> one numerical
linearisation per Mach of the nonlinear model *with* its Delta channels
(:func:`sim_nodes.models.hl20.lft_dynamics`), giving an LFT-LTI plant per
Mach -> coefficient-by-coefficient least-squares fit in Mach (2nd or 3rd
order) -> one LFT-LPV model (Mach block + 8 uncertainty blocks) -> n-D
Kalman order reduction -> validation against direct linearisations.

The public TM-4302 data are subsonic only, so the reference trajectory
(:class:`ReferenceTrajectory`) is an equilibrium-glide approach segment from
Mach 0.6 at 9.5 km down to Mach 0.3 at 2 km, with the speed brake fixed.

Linearisation: complex-step derivatives (exact to rounding) for every
column except the radius ``R``, whose column uses Richardson-extrapolated
central differences (the ISA atmosphere is evaluated on real altitudes).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping, Sequence

import numpy as np
from scipy.optimize import linear_sum_assignment, root

from lpv_design.errors import TrimError
from sim_nodes.models import hl20 as H
from sim_nodes.models.atmosphere import isa

#: allowed trim ranges (data range of TM-4302 in alpha; wing-flap travel)
ALPHA_RANGE_DEG = (-2.0, 30.0)
ELEVATOR_RANGE_DEG = (-30.0, 30.0)


# ---------------------------------------------------------------------------
# reference trajectory
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class ReferenceTrajectory:
    """Subsonic approach profile ``h(M) = h_low + slope (M - mach_low)``.

    Attributes
    ----------
    mach_low, mach_high : 1, ends of the segment (inside TM-4302's 0.08-0.6)
    h_low : m, altitude at ``mach_low``
    slope : m per unit Mach
    """

    mach_low: float = 0.30
    mach_high: float = 0.60
    h_low: float = 2000.0
    slope: float = 25000.0

    def altitude(self, mach):
        """Altitude [m] on the profile at ``mach`` (ValueError outside the segment)."""
        m = float(mach)
        if not (self.mach_low - 1e-12 <= m <= self.mach_high + 1e-12):
            raise ValueError(f"mach={m!r} outside the reference trajectory "
                             f"[{self.mach_low}, {self.mach_high}]")
        return self.h_low + self.slope * (m - self.mach_low)


DEFAULT_TRAJECTORY = ReferenceTrajectory()
#: default Mach grid (>= 4 points, as the paper) and off-grid check points
MACH_GRID = (0.30, 0.35, 0.40, 0.45, 0.50, 0.55, 0.60)
MACH_OFF_GRID = (0.325, 0.425, 0.525, 0.575)


# ---------------------------------------------------------------------------
# trim
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class TrimPoint:
    """Equilibrium glide (q = 0, V' = gamma' = q' = 0; R frozen) on the trajectory.

    Attributes
    ----------
    mach : 1
    altitude : m
    x : (5,) state [q rad/s, alpha rad, V m/s, gamma rad, R m]
    u : (1,) [delta_ele rad]
    delta : dict of normalised uncertainties used in the trim
    residual : (3,) [q' rad/s^2, V' m/s^2, gamma' rad/s] at the solution
    surfaces_deg : (wing, upper body flap, lower body flap) in deg
    """

    mach: float
    altitude: float
    x: np.ndarray
    u: np.ndarray
    delta: dict
    residual: np.ndarray
    surfaces_deg: tuple

    def as_dict(self):
        """JSON-friendly summary (SI, angles also in deg)."""
        return {"mach": self.mach, "altitude_m": self.altitude, "V_m_s": float(self.x[2]),
                "alpha_deg": float(np.rad2deg(self.x[1])), "gamma_deg": float(np.rad2deg(self.x[3])),
                "delta_ele_deg": float(np.rad2deg(self.u[0])),
                "body_flaps_deg": [float(self.surfaces_deg[1]), float(self.surfaces_deg[2])],
                "max_residual": float(np.max(np.abs(self.residual)))}


def trim(mach, trajectory: ReferenceTrajectory = DEFAULT_TRAJECTORY, delta: Mapping | None = None,
         config: H.HL20Config | None = None, tol=1e-9):
    """Trim the HL-20 in an equilibrium glide at ``mach`` on ``trajectory``.

    Unknowns alpha, gamma, delta_ele with ``q = 0``, ``V = M a(h)``; equations
    ``q' = V' = gamma' = 0`` (R' = V sin gamma is the glide itself).

    Raises
    ------
    TrimError
        If the solver does not converge below ``tol`` (scaled residual), or the
        solution leaves the data range (alpha in ``ALPHA_RANGE_DEG``,
        elevator in ``ELEVATOR_RANGE_DEG``) or the body flaps change sign.
    """
    cfg = H.HL20Config() if config is None else config
    h = trajectory.altitude(mach)
    V = float(mach) * float(isa(h).speed_of_sound)
    R = H.R_EARTH + h
    scale = np.array([1.0, 1.0 / 9.81, 1.0])

    def state(v):
        return np.array([0.0, v[0], V, v[1], R]), np.array([v[2]])

    def res(v):
        x, u = state(v)
        xd, _ = H.dynamics(x, u, delta, cfg)
        return np.array([xd[0], xd[2], xd[3]]) * scale

    best = None
    for a0 in (12.0, 6.0, 20.0, 2.0, 28.0):
        guess = np.array([np.deg2rad(a0), np.deg2rad(-15.0), 0.0])
        sol = root(res, guess, method="hybr", tol=1e-14)
        r = res(sol.x)
        if best is None or np.max(np.abs(r)) < np.max(np.abs(best[1])):
            best = (sol.x, r)
        if np.max(np.abs(r)) < tol and _in_range(sol.x):
            break
    v, r = best
    where = (f"mach={float(mach):.4g}, h={h:.1f} m, V={V:.2f} m/s, delta={dict(delta or {})}")
    if not np.all(np.isfinite(v)) or np.max(np.abs(r)) >= tol:
        raise TrimError(f"HL-20 trim did not converge at {where}: scaled residual "
                        f"[q', V'/g, gamma'] = {np.array2string(r, precision=3)} (tol {tol:g}), "
                        f"alpha={np.rad2deg(v[0]):.3f} deg, gamma={np.rad2deg(v[1]):.3f} deg, "
                        f"delta_ele={np.rad2deg(v[2]):.3f} deg")
    a_deg, e_deg = np.rad2deg(v[0]), np.rad2deg(v[2])
    if not (ALPHA_RANGE_DEG[0] <= a_deg <= ALPHA_RANGE_DEG[1]):
        raise TrimError(f"HL-20 trim at {where}: alpha={a_deg:.3f} deg outside the data range "
                        f"{ALPHA_RANGE_DEG} deg")
    if not (ELEVATOR_RANGE_DEG[0] <= e_deg <= ELEVATOR_RANGE_DEG[1]):
        raise TrimError(f"HL-20 trim at {where}: delta_ele={e_deg:.3f} deg outside the travel "
                        f"{ELEVATOR_RANGE_DEG} deg")
    wing, up, low = H.control_mixer(v[2], cfg.speed_brake, float(mach))
    if up > 0 or low < 0:
        raise TrimError(f"HL-20 trim at {where}: body flaps upper={np.rad2deg(up):.3f} deg (must be <= 0), "
                        f"lower={np.rad2deg(low):.3f} deg (must be >= 0)")
    x, u = state(v)
    return TrimPoint(float(mach), h, x, u, dict(delta or {}), r / scale,
                     tuple(float(np.rad2deg(s)) for s in (wing, up, low)))


def _in_range(v):
    return (ALPHA_RANGE_DEG[0] <= np.rad2deg(v[0]) <= ALPHA_RANGE_DEG[1]
            and ELEVATOR_RANGE_DEG[0] <= np.rad2deg(v[2]) <= ELEVATOR_RANGE_DEG[1])


# ---------------------------------------------------------------------------
# linearisation
# ---------------------------------------------------------------------------
_R_STEP = 20.0   # m, central-difference step for the R column (Richardson: h and h/2)


def jacobian(fun, x0, u0, w0=None):
    """Jacobian of ``fun(x, u[, w]) -> tuple of output vectors`` (concatenated).

    Complex step (step 1e-30) for every column except state index 4 (R),
    which uses Richardson-extrapolated central differences with steps
    20 m and 10 m.

    Returns
    -------
    J_x : (n_out, 5), J_u : (n_out, n_u), J_w : (n_out, n_w) or None
    """
    x0 = np.asarray(x0, float)
    u0 = np.asarray(u0, float)
    has_w = w0 is not None
    w0 = np.asarray(w0, float) if has_w else None

    def call(x, u, w):
        out = fun(x, u, w) if has_w else fun(x, u)
        return np.concatenate([np.asarray(o) for o in out])

    h = 1e-30
    nx, nu = len(x0), len(u0)
    nw = len(w0) if has_w else 0
    f0 = call(x0, u0, w0)
    J = np.zeros((len(f0), nx + nu + nw))
    for j in range(nx + nu + nw):
        if j == 4:
            def fd(step):
                xp, xm = x0.copy(), x0.copy()
                xp[4] += step
                xm[4] -= step
                return (call(xp, u0, w0) - call(xm, u0, w0)) / (2 * step)
            d1, d2 = fd(_R_STEP), fd(_R_STEP / 2)
            J[:, j] = (4 * d2 - d1) / 3
            continue
        x = x0.astype(complex)
        u = u0.astype(complex)
        w = w0.astype(complex) if has_w else None
        if j < nx:
            x[j] += 1j * h
        elif j < nx + nu:
            u[j - nx] += 1j * h
        else:
            w[j - nx - nu] += 1j * h
        J[:, j] = np.imag(call(x, u, w)) / h
    return J[:, :nx], J[:, nx:nx + nu], (J[:, nx + nu:] if has_w else None)


def linearize_direct(x0, u0, delta: Mapping | None = None, config: H.HL20Config | None = None):
    """Linearise the perturbed nonlinear model :func:`~sim_nodes.models.hl20.dynamics` at (x0, u0).

    Returns
    -------
    (A, B, C, D) : (5, 5), (5, 1), (8, 5), (8, 1) ndarrays (SI units).
    """
    Jx, Ju, _ = jacobian(lambda x, u: H.dynamics(x, u, delta, config), x0, u0)
    return Jx[:5], Ju[:5], Jx[5:], Ju[5:]


def linearize_lft(x0, u0, config: H.HL20Config | None = None):
    """One linearisation of the model with its Delta channels at ``w = 0``.

    Returns
    -------
    (A, B, C, D) with B columns ``[w (15), delta_ele]`` and C rows ``[z (15), y (8)]``
    (the ``lpv_design.lft.LFTSystem`` convention).
    """
    Jx, Ju, Jw = jacobian(lambda x, u, w: H.lft_dynamics(x, u, w, config), x0, u0, np.zeros(H.N_CHANNELS))
    n, ny, nz = 5, len(H.OUTPUTS), H.N_CHANNELS
    rows_x, rows_y, rows_z = slice(0, n), slice(n, n + ny), slice(n + ny, n + ny + nz)
    A = Jx[rows_x]
    B = np.hstack([Jw[rows_x], Ju[rows_x]])
    C = np.vstack([Jx[rows_z], Jx[rows_y]])
    D = np.block([[Jw[rows_z], Ju[rows_z]], [Jw[rows_y], Ju[rows_y]]])
    return A, B, C, D


def uncertainty_blocks():
    """The eight ``real_scalar`` blocks (sizes = channel counts of :data:`~sim_nodes.models.hl20.CHANNELS`)."""
    from lpv_design.lft import Block

    return tuple(Block.uncertainty(name, "real_scalar", size=size)
                 for name, size in H.channel_counts().items())


def lft_lti(point: TrimPoint, config: H.HL20Config | None = None):
    """LFT-LTI plant (5 states, 15 Delta channels, 1 input, 8 outputs) at a trim point.

    Returns
    -------
    lpv_design.lft.LFTSystem
    """
    from lpv_design.lft import LFTSystem, Signal

    A, B, C, D = linearize_lft(point.x, point.u, config)
    return LFTSystem(A, B, C, D, blocks=uncertainty_blocks(),
                     inputs=[Signal(n, un) for n, un in zip(H.INPUTS, H.INPUT_UNITS)],
                     outputs=[Signal(n, un) for n, un in zip(H.OUTPUTS, H.OUTPUT_UNITS)],
                     states=H.STATES)


def close_delta(sys, delta: Mapping[str, float]):
    """State-space matrices of an LFT-LTI model closed at normalised ``delta`` (name -> value)."""
    vals = {b.name: float(delta.get(b.name, 0.0)) for b in sys.blocks if not b.is_scheduling}
    for k in delta:
        if k not in vals:
            raise KeyError(f"delta: unknown uncertainty {k!r}; blocks are {list(vals)}")
    cl = sys.close(vals)
    return cl.A, cl.B, cl.C, cl.D


def uniform_delta(value):
    """All eight normalised uncertainties set to ``value``."""
    return {p: float(value) for p in H.UNCERTAIN_PARAMETERS}


def match_eigenvalues(ref, other):
    """Pair two eigenvalue sets (Hungarian assignment on |difference|).

    Returns
    -------
    (ref_sorted, other_matched, rel_err) : arrays; ``rel_err = |l - l_ref| / max(|l_ref|, floor)``
    with ``floor = 1e-8 * max|l_ref|`` (eigenvalues at the origin are compared absolutely
    at that scale).
    """
    ref = np.asarray(ref, complex)
    other = np.asarray(other, complex)
    if ref.shape != other.shape:
        raise ValueError(f"eigenvalue sets differ in size: {ref.shape} vs {other.shape}")
    cost = np.abs(ref[:, None] - other[None, :])
    r, c = linear_sum_assignment(cost)
    ref_s, oth = ref[r], other[c]
    floor = 1e-8 * max(np.max(np.abs(ref)), 1e-300)
    rel = np.abs(oth - ref_s) / np.maximum(np.abs(ref_s), floor)
    order = np.argsort(-np.abs(ref_s))
    return ref_s[order], oth[order], rel[order]
