"""HL-20 longitudinal LFT-LPV modelling problem (paper 2, docs/method.md §5).

Pipeline: reference trajectory -> trim at a Mach grid -> one numerical
linearisation per Mach of the nonlinear model *with* its Delta channels
(:func:`lpv_design.models.hl20.lft_dynamics`), giving an LFT-LTI plant per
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

from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np
from scipy.optimize import linear_sum_assignment, root

from lpv_design.errors import TrimError
from lpv_design.lft import Block, LFTSystem, Signal
from lpv_design.modeling.fit import fit_polynomial_lpv
from lpv_design.modeling.polynomial import naive_order
from lpv_design.models import hl20 as H
from lpv_design.models.atmosphere import isa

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
        return {"mach": self.mach, "altitude_m": self.altitude, "vt_m_s": float(self.x[2]),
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
    """Linearise the perturbed nonlinear model :func:`~lpv_design.models.hl20.dynamics` at (x0, u0).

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
    """The eight ``real_scalar`` blocks (sizes = channel counts of :data:`~lpv_design.models.hl20.CHANNELS`)."""
    return tuple(Block.uncertainty(name, "real_scalar", size=size)
                 for name, size in H.channel_counts().items())


def lft_lti(point: TrimPoint, config: H.HL20Config | None = None):
    """LFT-LTI plant (5 states, 15 Delta channels, 1 input, 8 outputs) at a trim point.

    Returns
    -------
    lpv_design.lft.LFTSystem
    """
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


# ---------------------------------------------------------------------------
# LFT-LPV model: family -> polynomial fit in Mach -> LFT -> reduction
# ---------------------------------------------------------------------------
def mach_block(mach_grid: Sequence[float] = MACH_GRID):
    """Scheduling block for Mach, normalised over the span of ``mach_grid``."""
    lo, hi = float(min(mach_grid)), float(max(mach_grid))
    return Block.scheduling("mach", center=round(0.5 * (lo + hi), 12), half_range=round(0.5 * (hi - lo), 12),
                            units="1")


def build_family(mach_grid: Sequence[float] = MACH_GRID, trajectory: ReferenceTrajectory = DEFAULT_TRAJECTORY,
                 config: H.HL20Config | None = None):
    """Nominal trims and LFT-LTI plants along the trajectory.

    Returns
    -------
    (trims, systems) : list of TrimPoint, list of LFTSystem (one per Mach)
    """
    trims = [trim(m, trajectory, None, config) for m in mach_grid]
    return trims, [lft_lti(t, config) for t in trims]


@dataclass(frozen=True, eq=False)
class HL20LPVModel:
    """Fitted LFT-LPV model and its provenance.

    Attributes
    ----------
    lft : LFTSystem
        Reduced model: blocks ``mach`` (scheduling) then the uncertainty blocks.
    fit : lpv_design.modeling.fit.PolynomialFit
    order : int, polynomial order in Mach
    mach_grid : tuple of float
    trims : tuple of TrimPoint
    naive_mach_order : int
        Mach repetitions of the monomial-by-monomial realisation
        (``sum_k k * rank(C_k)``), before any factoring or reduction.
    unreduced : dict
        Block sizes of the LFT assembled from the fitted polynomial before
        the n-D Kalman reduction (``states``, ``mach`` naive, uncertainty blocks).
    reduced : dict
        Block sizes after reduction.
    """

    lft: object
    fit: object
    order: int
    mach_grid: tuple
    trims: tuple
    naive_mach_order: int
    unreduced: dict
    reduced: dict


def fit_lpv(order: int, mach_grid: Sequence[float] = MACH_GRID,
            trajectory: ReferenceTrajectory = DEFAULT_TRAJECTORY, config: H.HL20Config | None = None,
            family=None) -> HL20LPVModel:
    """Coefficient-by-coefficient least-squares fit in Mach and LFT construction.

    Parameters
    ----------
    order : int
        Polynomial order in normalised Mach (2 or 3 in the paper).
    mach_grid : sequence of float
        At least ``order + 1`` Mach numbers on the trajectory.
    family : (trims, systems), optional
        Output of :func:`build_family` to reuse.

    Returns
    -------
    HL20LPVModel
    """
    if int(order) != order or order < 1:
        raise ValueError(f"order={order!r}: must be an integer >= 1")
    if len(mach_grid) < order + 1:
        raise ValueError(f"mach_grid has {len(mach_grid)} points; order {order} needs >= {order + 1}")
    trims, systems = build_family(mach_grid, trajectory, config) if family is None else family
    blk = mach_block(mach_grid)
    monomials = [(k,) for k in range(order + 1)]
    fit = fit_polynomial_lpv(np.asarray(mach_grid, float)[:, None], systems, [blk], monomials)
    ref = systems[0]
    lft = fit.lft  # the reduction keeps the state coordinates when it removes no state
    unreduced = {"states": ref.nstates, "mach": naive_order(fit.coefficients),
                 **{b.name: b.size for b in ref.blocks}}
    reduced = {"states": lft.nstates, **{b.name: 0 for b in ref.blocks}}
    reduced.update({b.name: b.size for b in lft.blocks})
    reduced.setdefault("mach", 0)
    return HL20LPVModel(lft, fit, int(order), tuple(float(m) for m in mach_grid), tuple(trims),
                        naive_order(fit.coefficients), unreduced, reduced)


def evaluate_lpv(model_lft, mach, delta: Mapping[str, float] | None = None):
    """State-space matrices (A, B, C, D) of the LFT-LPV model at ``mach`` and normalised ``delta``."""
    vals = {"mach": float(mach)}
    names = {b.name for b in model_lft.blocks}
    for k, v in (delta or {}).items():
        if k not in H.UNCERTAIN_PARAMETERS:
            raise KeyError(f"delta: unknown uncertainty {k!r}; expected one of {H.UNCERTAIN_PARAMETERS}")
        if k in names:          # blocks removed by the reduction have no effect
            vals[k] = float(v)
    cl = model_lft.close(vals)
    if cl.blocks:
        cl = cl.close({b.name: 0.0 for b in cl.blocks})
    return cl.A, cl.B, cl.C, cl.D


def direct_model(mach, delta: Mapping[str, float] | None = None, retrim=False,
                 trajectory: ReferenceTrajectory = DEFAULT_TRAJECTORY, config: H.HL20Config | None = None):
    """Direct linearisation of the perturbed nonlinear model at ``mach``.

    ``retrim=False``: at the nominal trim (the operating point the LFT-LTI
    plants are built at, so only the fit error is measured);
    ``retrim=True``: trimmed again with the perturbation (the paper's LTI_Delta,
    which also contains the trim shift).
    """
    tp = trim(mach, trajectory, delta if retrim else None, config)
    return linearize_direct(tp.x, tp.u, delta, config)


def eigen_errors(model_lft, machs, deltas, retrim=False, trajectory=DEFAULT_TRAJECTORY, config=None):
    """Largest relative eigenvalue error of the LFT-LPV model vs direct linearisations.

    Returns
    -------
    list of dict(mach, delta, max_rel_error, eig_direct, eig_lpv)
    """
    rows = []
    for m in machs:
        for d in deltas:
            A_ref = direct_model(m, d, retrim, trajectory, config)[0]
            A_lpv = evaluate_lpv(model_lft, m, d)[0]
            r, o, rel = match_eigenvalues(np.linalg.eigvals(A_ref), np.linalg.eigvals(A_lpv))
            rows.append({"mach": float(m), "delta": dict(d), "max_rel_error": float(rel.max()),
                         "eig_direct": r, "eig_lpv": o})
    return rows


def closure_check(mach, values=(0.2, -0.2, 0.4, -0.4), trajectory=DEFAULT_TRAJECTORY, config=None,
                  random_directions=0, seed=0):
    """Paper Fig. IV-4 check: LFT-LTI closed at Delta vs direct perturbed linearisation.

    Both at the nominal trim of ``mach``. Uniform perturbations ``values``
    (all eight parameters equal) plus ``random_directions`` random vectors of
    norm ``max|values|`` (seeded).

    Returns
    -------
    list of dict(delta, max_rel_error, eig_nominal, eig_closed, eig_direct)
    """
    tp = trim(mach, trajectory, None, config)
    sys = lft_lti(tp, config)
    eig_nom = np.linalg.eigvals(sys.A)
    deltas = [uniform_delta(v) for v in values]
    rng = np.random.default_rng(seed)
    amp = max(abs(v) for v in values)
    for _ in range(random_directions):
        deltas.append({p: float(v) for p, v in zip(H.UNCERTAIN_PARAMETERS, rng.uniform(-amp, amp, 8))})
    out = []
    for d in deltas:
        A_cl = close_delta(sys, d)[0]
        A_dir = linearize_direct(tp.x, tp.u, d, config)[0]
        r, o, rel = match_eigenvalues(np.linalg.eigvals(A_dir), np.linalg.eigvals(A_cl))
        out.append({"delta": d, "max_rel_error": float(rel.max()), "eig_nominal": eig_nom,
                    "eig_closed": o, "eig_direct": r})
    return out


# ---------------------------------------------------------------------------
# modal data and frequency responses (computation only; plots in hl20_figures)
# ---------------------------------------------------------------------------
def sorted_poles(A):
    """Eigenvalues sorted by decreasing modulus, positive imaginary part first within a pair."""
    ev = np.linalg.eigvals(A)
    return ev[np.lexsort((-ev.imag, -np.round(np.abs(ev), 12)))]


def modal_table(machs, lpv_models: Mapping[str, object], delta=None, trajectory=DEFAULT_TRAJECTORY,
                config=None):
    """Poles, natural frequencies and damping vs Mach for the direct LTI and each LPV model.

    Returns
    -------
    dict: ``{"mach": (n,), label: {"poles": (n, 5) complex, "wn": (n, 5), "zeta": (n, 5)}}``
    with label ``"LTI"`` for the direct linearisation (nominal trim).
    """
    out = {"mach": np.asarray(machs, float)}
    srcs = {"LTI": lambda m: direct_model(m, delta, False, trajectory, config)[0]}
    for name, lft in lpv_models.items():
        srcs[name] = (lambda lf: (lambda m: evaluate_lpv(lf, m, delta)[0]))(lft)
    ref_poles = None
    for name, fun in srcs.items():
        poles = []
        for i, m in enumerate(machs):
            ev = sorted_poles(fun(m))
            if ref_poles is not None:       # same ordering as the LTI reference
                r, c = linear_sum_assignment(np.abs(ref_poles[i][:, None] - ev[None, :]))
                ev = ev[c[np.argsort(r)]]
            poles.append(ev)
        poles = np.array(poles)
        if ref_poles is None:
            ref_poles = poles
        wn = np.abs(poles)
        out[name] = {"poles": poles, "wn": wn, "zeta": -poles.real / np.where(wn > 0, wn, 1.0)}
    return out


def frequency_responses(machs, lpv_models: Mapping[str, object], outputs=("q", "nz", "alpha"), delta=None,
                        omega=None, trajectory=DEFAULT_TRAJECTORY, config=None):
    """|G(j w)| from delta_ele to ``outputs`` for the direct LTI and each LPV model.

    Returns
    -------
    dict: ``{"omega": (k,), "outputs": tuple, mach: {label: (len(outputs), k) magnitudes}}``
    """
    omega = np.logspace(-3, 2, 300) if omega is None else np.asarray(omega, float)
    idx = [H.OUTPUTS.index(o) for o in outputs]
    res = {"omega": omega, "outputs": tuple(outputs)}

    def mag(A, B, C, D):
        n = A.shape[0]
        out = np.empty((len(idx), len(omega)))
        for k, w in enumerate(omega):
            g = C[idx] @ np.linalg.solve(1j * w * np.eye(n) - A, B[:, [-1]]) + D[idx][:, [-1]]
            out[:, k] = np.abs(g[:, 0])
        return out

    for m in machs:
        res[float(m)] = {"LTI": mag(*direct_model(m, delta, False, trajectory, config))}
        for name, lft in lpv_models.items():
            res[float(m)][name] = mag(*evaluate_lpv(lft, m, delta))
    return res


# ---------------------------------------------------------------------------
# CLI builder (lpv-design model hl20)
# ---------------------------------------------------------------------------
VALIDATION_DELTAS = ({}, {p: 0.2 for p in H.UNCERTAIN_PARAMETERS}, {p: -0.2 for p in H.UNCERTAIN_PARAMETERS})


def model_report(mdl: HL20LPVModel, trajectory=DEFAULT_TRAJECTORY, config=None):
    """Measured numbers of a fitted model (JSON-friendly).

    Eigenvalue errors of the extracted LFT-LTI models against direct
    linearisations at grid and off-grid Mach, Delta in {0, +0.2, -0.2}
    (all eight parameters), both at the nominal trim (fit error) and
    re-trimmed with the perturbation (fit + trim effect, the paper's LTI_Delta);
    the LFT closure check at +-0.2 / +-0.4; block sizes before/after reduction.
    """
    def worst(machs, retrim):
        return float(max(r["max_rel_error"] for r in eigen_errors(mdl.lft, machs, VALIDATION_DELTAS, retrim,
                                                                  trajectory, config)))

    off = tuple(m for m in MACH_OFF_GRID if min(mdl.mach_grid) < m < max(mdl.mach_grid))
    closure = max(r["max_rel_error"] for m in (mdl.mach_grid[1], mdl.mach_grid[-2])
                  for r in closure_check(m, trajectory=trajectory, config=config))
    ref_blocks = [b for b in mdl.fit.lft.blocks if not b.is_scheduling]
    return {
        "fit_order": mdl.order,
        "mach_grid": list(mdl.mach_grid),
        "mach_off_grid": list(off),
        "eig_max_rel_error": {"grid": worst(mdl.mach_grid, False), "off_grid": worst(off, False)},
        "eig_max_rel_error_retrimmed": {"grid": worst(mdl.mach_grid, True), "off_grid": worst(off, True)},
        "closure_max_rel_error": float(closure),
        "mach_repetitions": int(mdl.reduced.get("mach", 0)),
        "mach_repetitions_unreduced": int(mdl.unreduced["mach"]),
        "mach_repetitions_entrywise": int(mdl.order * sum(
            1 for v in np.any(np.stack([c for e, c in mdl.fit.coefficients.items() if e != (0,)]) != 0,
                              axis=0).ravel() if v)),
        "delta_channels": int(sum(b.size for b in ref_blocks)),
        "delta_channels_unreduced": int(H.N_CHANNELS),
        "unreduced": dict(mdl.unreduced),
        "reduced": dict(mdl.reduced),
        "fit_max_abs_residual": float(np.max(mdl.fit.max_abs)),
        "well_posed_max_cond_vertices": float(mdl.lft.check_well_posed(points=2)),
        "trim": [t.as_dict() for t in mdl.trims],
    }


def build_model(args):
    """Builder for ``lpv-design model hl20`` (:data:`lpv_design.commands.model.BUILDERS`).

    Parameters
    ----------
    args : argparse.Namespace
        Uses ``args.fit_order`` (2 or 3).

    Returns
    -------
    (LFTSystem, extra, meta) : the reduced LFT-LPV model, the summary numbers
    of :func:`model_report` (printed with ``--json``), and file metadata
    (trajectory, uncertainty ranges, trim table).
    """
    order = int(getattr(args, "fit_order", 3))
    mdl = fit_lpv(order)
    extra = model_report(mdl)
    cfg = H.HL20Config()
    tr = DEFAULT_TRAJECTORY
    meta = {
        "source": "NASA TM-4302 subsonic HL-20 aerodynamics; paper 2 (docs/method.md section 5) method",
        "trajectory": {"kind": "equilibrium glide h(M) = h_low + slope (M - mach_low)",
                       "mach_low": tr.mach_low, "mach_high": tr.mach_high, "h_low_m": tr.h_low,
                       "slope_m": tr.slope},
        "speed_brake_rad": float(cfg.speed_brake),
        "uncertainty_ranges": {k: float(getattr(cfg.ranges, k)) for k in H.UNCERTAIN_PARAMETERS},
        "uncertainty_units": {"xcg": "m", "ycg": "m", "zcg": "m", "iyy": "relative", "mass": "relative",
                              "cl": "relative", "cd": "relative", "cm": "relative"},
        "fit_order": order,
        "trim_table": extra["trim"],
    }
    return mdl.lft, extra, meta
