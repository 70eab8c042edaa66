"""NASA HL-20 lifting body, longitudinal nonlinear model with LFT uncertainty channels (pure numpy).

Equations (paper 2, docs/method.md §5), rigid body over a non-rotating spherical
Earth, states ``x = [q, alpha, V, gamma, R]`` (rad/s, rad, m/s, rad, m)::

    R'     = V sin(gamma)
    V'     = -D/m - g sin(gamma)                  g = mu_E / R^2
    gamma' = L/(m V) - (g/V - V/R) cos(gamma)
    alpha' = q - gamma'
    q'     = M_y / I_yy

Aerodynamics: the NASA TM-4302 subsonic polynomials in alpha [deg]
(``lpv_design/models/data/hl20_tm4302.json``): basic airframe (CN_o, Cm_o, CA_o),
symmetric wing flaps (the elevator, DEL = DER = delta_ele), lower body flaps
(df+, positive only) and upper body flaps (df-, negative only) driven by the
control mixer :func:`control_mixer` with the speed brake held fixed, plus the
pitch damping Cmq(alpha) (Table A11, linear interpolation). There is no Mach
effect in the data; Mach enters through the trajectory (dynamic pressure,
speed) and the mixer.

Body-axis coefficients are turned into wind axes with
``CL = CN cos a - CA sin a``, ``CD = CN sin a + CA cos a``; the pitching
moment is transferred from the TM-4302 moment reference point
(0.54 body lengths from the nose) to the centre of gravity:
``M_y = qbar S cbar Cm + dx N - dz X`` with ``dx`` = CG aft of the
reference point [m], ``dz`` = CG below it [m], ``N`` = normal force (+up),
``X`` = axial force (+forward) [N]. The landing gear and ground effect are
not modelled (not extracted from TM-4302).

Uncertainty: eight normalised parameters ``delta_i`` in [-1, 1]
(:data:`UNCERTAIN_PARAMETERS`), with the physical ranges of
:class:`UncertaintyRanges`:

* CG position (additive, metres): ``dx = dx0 + sx d_xcg``, ``dz = dz0 + sz d_zcg``,
  ``y_cg = sy d_ycg`` (y_cg does not enter the longitudinal equations: its
  channel pair exists but is identically zero, so the LFT reduction removes it);
* ``I_yy = I0 (1 + kI d_iyy)``, ``m = m0 (1 + km d_mass)`` (inverse
  multiplicative where they divide);
* ``CL, CD, Cm`` multiplied by ``(1 + k d)`` (total coefficients, including the
  control and damping contributions).

:func:`lft_dynamics` evaluates the equations with explicit Delta channels
``(z, w)`` (``w = Delta z``). Every channel enters the equations with
*constant* coefficients (each state-dependent factor is applied before the
uncertainty), so the Jacobian of :func:`lft_dynamics` at ``w = 0`` closed with
``w = Delta z`` equals the Jacobian of the perturbed model
:func:`dynamics` at the same operating point, exactly. The channel list is
:data:`CHANNELS` (15 pairs; the paper's implementation had 16).

Units: SI for states, inputs and outputs (m, s, rad, Pa, load factors in g);
TM-4302 polynomials in degrees and ft-based reference geometry are converted
here at the boundary.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Mapping

import numpy as np

from lpv_design.models.atmosphere import isa

# ---------------------------------------------------------------------------
# constants
# ---------------------------------------------------------------------------
SLUG = 14.59390293720636         # kg / slug
LBF = 4.4482216152605            # N / lbf
from lpv_design.units import FT, G0  # G0: load-factor unit
MU_EARTH = 3.986004418e14        # m^3/s^2
R_EARTH = 6_371_000.0            # m, spherical Earth radius

DATA_FILE = Path(__file__).resolve().parent / "data" / "hl20_tm4302.json"

STATES = ("q", "alpha", "V", "gamma", "R")
STATE_UNITS = ("rad/s", "rad", "m/s", "rad", "m")
INPUTS = ("delta_ele",)
INPUT_UNITS = ("rad",)
OUTPUTS = ("q", "nx", "nz", "alpha", "gamma", "q_dyn", "mach", "h")
OUTPUT_UNITS = ("rad/s", "g", "g", "rad", "rad", "Pa", "1", "m")

#: the eight uncertain parameters, in block order
UNCERTAIN_PARAMETERS = ("xcg", "ycg", "zcg", "iyy", "mass", "cl", "cd", "cm")

#: Delta channel pairs (parameter, where it enters); grouped by parameter in block order
CHANNELS = (
    ("xcg", "moment transfer dx*N"),
    ("ycg", "no longitudinal effect (identically zero)"),
    ("zcg", "moment transfer dz*X"),
    ("iyy", "q' = M_y / I_yy"),
    ("mass", "nx = X / (m g0)"),
    ("mass", "nz = N / (m g0)"),
    ("mass", "V' drag term D / m"),
    ("mass", "gamma' lift term L / (m V)"),
    ("cl", "axial force X"),
    ("cl", "normal force N"),
    ("cl", "gamma' lift term"),
    ("cd", "axial force X"),
    ("cd", "normal force N"),
    ("cd", "V' drag term"),
    ("cm", "reference-point pitching moment"),
)
N_CHANNELS = len(CHANNELS)


def channel_counts() -> dict[str, int]:
    """Number of Delta channel pairs per uncertain parameter (block sizes), in block order."""
    return {p: sum(1 for c in CHANNELS if c[0] == p) for p in UNCERTAIN_PARAMETERS}


# ---------------------------------------------------------------------------
# data
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class AeroData:
    """TM-4302 longitudinal polynomial coefficients (alpha in deg, control derivatives per deg).

    Each ``*_poly`` array has shape (n_basis, 3) with columns (CN, Cm, CA) and
    rows the coefficients of alpha**power for the powers in ``*_powers``.
    """

    basic_powers: tuple
    basic_poly: np.ndarray
    de_powers: tuple
    de_poly: np.ndarray
    dfp_powers: tuple
    dfp_poly: np.ndarray
    dfm_powers: tuple
    dfm_poly: np.ndarray
    cmq_alpha_deg: np.ndarray
    cmq: np.ndarray
    S: float        # m^2
    cbar: float     # m
    length: float   # m (body length = reference length cbar)


def _powers(basis, name):
    out = []
    for b in basis:
        if b == "1":
            out.append(0)
        elif b == "a":
            out.append(1)
        elif b.startswith("a^"):
            out.append(int(b[2:]))
        else:
            out.append(None)   # sideslip terms: zero in symmetric flight
    if any(p is None for p in out) and name != "basic":
        raise ValueError(f"{name}: unexpected basis {basis!r}")
    return out


@lru_cache(maxsize=4)
def load_aero(path: str | None = None) -> AeroData:
    """Load the TM-4302 longitudinal data from ``path`` (default: the shipped JSON)."""
    p = Path(path) if path is not None else DATA_FILE
    with open(p, encoding="utf-8") as fh:
        d = json.load(fh)

    def table(key):
        entry = d[key]
        cols = entry["columns"]
        P = np.asarray(entry["P"], dtype=float)
        pw = _powers(entry["basis"], key)
        keep = [i for i, q in enumerate(pw) if q is not None]
        idx = [next(i for i, c in enumerate(cols) if c.startswith(pref)) for pref in ("CN", "Cm", "CA")]
        return tuple(pw[i] for i in keep), P[np.ix_(keep, idx)]

    bp, bP = table("basic")
    ep, eP = table("elevator_symmetric_wing_flap")
    fpp, fpP = table("body_flap_positive")
    fmp, fmP = table("body_flap_negative")
    dyn = d["dynamic_derivatives_per_rad"]
    ref = d["reference"]
    return AeroData(bp, bP, ep, eP, fpp, fpP, fmp, fmP,
                    np.asarray(dyn["alpha_deg"], float), np.asarray(dyn["Cmq"], float),
                    ref["S_ft2"] * FT * FT, ref["cbar_ft"] * FT, ref["cbar_ft"] * FT)


@dataclass(frozen=True)
class MassProperties:
    """Nominal mass properties (TM-107580 values quoted in the data file), SI.

    Attributes
    ----------
    mass : kg
    iyy : kg m^2
    dx : CG aft of the aerodynamic moment reference point, m
    dz : CG below the moment reference point, m (not given in the data: 0)
    """

    mass: float
    iyy: float
    dx: float
    dz: float = 0.0


@lru_cache(maxsize=4)
def nominal_mass_properties(path: str | None = None) -> MassProperties:
    """Mass properties from the data file (weight 19100 lb, Iyy 33594 slug ft^2, xcg 0.555 L)."""
    p = Path(path) if path is not None else DATA_FILE
    with open(p, encoding="utf-8") as fh:
        mp = json.load(fh)["mass_properties_TM107580_secondary"]
    aero = load_aero(path)
    m = mp["weight_lb"] * LBF / G0
    return MassProperties(m, mp["Iyy_slugft2"] * SLUG * FT * FT,
                          (mp["xcg_frac_body_length"] - mp["xref_frac_body_length"]) * aero.length)


@dataclass(frozen=True)
class UncertaintyRanges:
    """Physical size of a unit normalised perturbation ``delta = +1``.

    Attributes
    ----------
    xcg, ycg, zcg : m, additive CG shifts
    iyy, mass : relative (I = I0 (1 + iyy delta)); must be < 1
    cl, cd, cm : relative multiplicative aerodynamic uncertainty
    """

    xcg: float = 0.15
    ycg: float = 0.05
    zcg: float = 0.15
    iyy: float = 0.20
    mass: float = 0.10
    cl: float = 0.20
    cd: float = 0.20
    cm: float = 0.30

    def __post_init__(self):
        for name in ("iyy", "mass"):
            v = getattr(self, name)
            if not (0.0 <= v < 1.0):
                raise ValueError(f"UncertaintyRanges.{name}={v!r}: must be in [0, 1) (inverse multiplicative)")


@dataclass(frozen=True)
class HL20Config:
    """Model configuration.

    Attributes
    ----------
    speed_brake : rad, fixed speed-brake deflection used by the mixer
    ranges : UncertaintyRanges
    mass : MassProperties or None (None: the data-file values)
    """

    speed_brake: float = np.deg2rad(15.0)
    ranges: UncertaintyRanges = field(default_factory=UncertaintyRanges)
    mass: MassProperties | None = None

    def mass_properties(self) -> MassProperties:
        return self.mass if self.mass is not None else nominal_mass_properties()


# ---------------------------------------------------------------------------
# aerodynamics
# ---------------------------------------------------------------------------
def body_flap_gain(mach):
    """Share of the elevator command sent to both body-flap pairs (mixer), ``0.6 - 0.5 M``."""
    return 0.6 - 0.5 * mach


def control_mixer(delta_ele, speed_brake, mach):
    """Longitudinal control mixer (paper 2, eq. 11), angles in rad.

    ``DEL = DER = delta_ele``; upper flaps ``DUL = DUR = -speed_brake + k(M) delta_ele``
    (trailing edge up, must stay <= 0); lower flaps
    ``DLL = DLR = speed_brake + k(M) delta_ele`` (>= 0); rudder 0; with
    ``k(M) = 0.6 - 0.5 M`` (:func:`body_flap_gain`). Speed brake = splaying the
    upper and lower flaps.

    Returns
    -------
    (wing, upper, lower) : deflections in rad.
    """
    k = body_flap_gain(mach)
    return delta_ele, -speed_brake + k * delta_ele, speed_brake + k * delta_ele


def _poly(powers, P, a_deg):
    """sum_i P[i, :] a^powers[i] -> (CN, Cm, CA); complex-safe."""
    out = [0.0, 0.0, 0.0]
    for pw, row in zip(powers, P):
        t = a_deg ** pw
        out[0] = out[0] + row[0] * t
        out[1] = out[1] + row[1] * t
        out[2] = out[2] + row[2] * t
    return out


def _interp(xp, fp, x):
    """Piecewise-linear interpolation, clamped ends, complex-safe in ``x`` (segment from Re x)."""
    xr = float(np.real(x))
    i = int(np.clip(np.searchsorted(xp, xr) - 1, 0, len(xp) - 2))
    if xr <= xp[0]:
        return fp[0] + 0.0 * x
    if xr >= xp[-1]:
        return fp[-1] + 0.0 * x
    return fp[i] + (fp[i + 1] - fp[i]) * (x - xp[i]) / (xp[i + 1] - xp[i])


def aero_surface_coefficients(alpha, wing, upper, lower, aero: AeroData | None = None):
    """Static TM-4302 body-axis coefficients (CN, Cm_ref, CA) for given surface deflections.

    Parameters
    ----------
    alpha : rad
    wing, upper, lower : rad, symmetric wing flaps (elevator), upper body
        flaps (df-, <= 0) and lower body flaps (df+, >= 0)

    Returns
    -------
    (CN, Cm, CA) : floats (complex if the inputs are), no pitch damping.
    """
    ad = load_aero() if aero is None else aero
    a = alpha * (180.0 / np.pi)
    de, dfm, dfp = wing * (180 / np.pi), upper * (180 / np.pi), lower * (180 / np.pi)
    b = _poly(ad.basic_powers, ad.basic_poly, a)
    e = _poly(ad.de_powers, ad.de_poly, a)
    fp = _poly(ad.dfp_powers, ad.dfp_poly, a)
    fm = _poly(ad.dfm_powers, ad.dfm_poly, a)
    return tuple(b[k] + e[k] * de + fp[k] * dfp + fm[k] * dfm for k in range(3))


def aero_body_coefficients(alpha, delta_ele, mach, speed_brake=np.deg2rad(15.0), aero: AeroData | None = None):
    """Static body-axis coefficients (CN, Cm_ref, CA) for an elevator command through :func:`control_mixer`.

    Parameters
    ----------
    alpha : rad
    delta_ele : rad
    mach : 1 (mixer only)
    speed_brake : rad
    """
    return aero_surface_coefficients(alpha, *control_mixer(delta_ele, speed_brake, mach), aero=aero)


def aero_wind_coefficients(alpha, q, V, delta_ele, mach, speed_brake=np.deg2rad(15.0), aero: AeroData | None = None,
                           surfaces=None):
    """Nominal (CL, CD, Cm_ref) including the pitch damping ``Cmq q cbar / (2 V)``.

    ``surfaces = (wing, upper, lower)`` [rad] overrides the mixer (``delta_ele`` then unused).
    """
    ad = load_aero() if aero is None else aero
    if surfaces is None:
        cn, cm, ca = aero_body_coefficients(alpha, delta_ele, mach, speed_brake, ad)
    else:
        cn, cm, ca = aero_surface_coefficients(alpha, *surfaces, aero=ad)
    cmq = _interp(ad.cmq_alpha_deg, ad.cmq, alpha * (180.0 / np.pi))
    cm = cm + cmq * q * ad.cbar / (2.0 * V)
    ca_, sa_ = np.cos(alpha), np.sin(alpha)
    return cn * ca_ - ca * sa_, cn * sa_ + ca * ca_, cm


# ---------------------------------------------------------------------------
# equations of motion
# ---------------------------------------------------------------------------
def _air(R):
    """Atmosphere at altitude R - R_EARTH (real part; derivative in R by finite differences)."""
    atm = isa(float(np.real(R)) - R_EARTH)
    return float(atm.density), float(atm.speed_of_sound)


def _common(x, u, cfg: HL20Config):
    q, alpha, V, gamma, R = x
    ad = load_aero()
    rho, a_snd = _air(R)
    mach = V / a_snd
    qbar = 0.5 * rho * V * V
    if len(u) == 1:
        cl, cd, cm = aero_wind_coefficients(alpha, q, V, u[0], mach, cfg.speed_brake, ad)
    elif len(u) == 3:
        cl, cd, cm = aero_wind_coefficients(alpha, q, V, None, mach, aero=ad, surfaces=tuple(u))
    else:
        raise ValueError(f"u: expected [delta_ele] or [wing, upper, lower] (rad), got {len(u)} values")
    g = MU_EARTH / (R * R)
    return q, alpha, V, gamma, R, ad, mach, qbar, cl, cd, cm, g


def dynamics(x, u, delta: Mapping[str, float] | None = None, config: HL20Config | None = None):
    """Perturbed nonlinear model evaluated directly with physical parameter values.

    Parameters
    ----------
    x : (5,) state [q rad/s, alpha rad, V m/s, gamma rad, R m] (may be complex for complex-step)
    u : (1,) [delta_ele rad] through the control mixer, or (3,) surface deflections
        [wing, upper body flap, lower body flap] in rad (after the actuators)
    delta : dict name -> normalised value in [-1, 1] for names in
        :data:`UNCERTAIN_PARAMETERS` (missing: 0)
    config : HL20Config

    Returns
    -------
    xdot : (5,) ndarray
    y : (8,) ndarray, outputs :data:`OUTPUTS` (rad/s, g, g, rad, rad, Pa, 1, m)
    """
    cfg = HL20Config() if config is None else config
    d = _check_delta(delta)
    rg = cfg.ranges
    mp = cfg.mass_properties()
    q, alpha, V, gamma, R, ad, mach, qbar, cl, cd, cm, g = _common(x, u, cfg)
    m = mp.mass * (1 + rg.mass * d["mass"])
    iyy = mp.iyy * (1 + rg.iyy * d["iyy"])
    dx = mp.dx + rg.xcg * d["xcg"]
    dz = mp.dz + rg.zcg * d["zcg"]
    cl = cl * (1 + rg.cl * d["cl"])
    cd = cd * (1 + rg.cd * d["cd"])
    cm = cm * (1 + rg.cm * d["cm"])
    qS = qbar * ad.S
    L, D = qS * cl, qS * cd
    sa, ca = np.sin(alpha), np.cos(alpha)
    X = L * sa - D * ca          # body axial force, +forward
    N = L * ca + D * sa          # body normal force, +up
    My = qS * ad.cbar * cm + dx * N - dz * X
    gdot = L / (m * V) - (g / V - V / R) * np.cos(gamma)
    xdot = np.array([My / iyy, q - gdot, -D / m - g * np.sin(gamma), gdot, V * np.sin(gamma)])
    y = np.array([q, X / (m * G0), N / (m * G0), alpha, gamma, qbar, mach, R - R_EARTH])
    return xdot, y


def _check_delta(delta):
    d = {p: 0.0 for p in UNCERTAIN_PARAMETERS}
    if delta:
        for k, v in delta.items():
            if k not in d:
                raise ValueError(f"delta: unknown uncertain parameter {k!r}; expected one of {UNCERTAIN_PARAMETERS}")
            d[k] = v
    return d


def lft_dynamics(x, u, w, config: HL20Config | None = None):
    """Nominal model with explicit Delta channels: ``(xdot, y, z) = f(x, u, w)``, closed by ``w = Delta z``.

    Parameters
    ----------
    x : (5,) state, u : (1,) input (see :func:`dynamics`)
    w : (15,) Delta-channel inputs (order :data:`CHANNELS`)
    config : HL20Config

    Returns
    -------
    xdot : (5,), y : (8,), z : (15,) Delta-channel outputs.

    Notes
    -----
    Forces are carried in units of the nominal weight ``m0 g0`` and moments
    in rad/s^2 (divided by the nominal I_yy), so the channels are O(1).
    With ``w_i = delta_p z_i`` for every channel of parameter ``p`` the
    result equals :func:`dynamics` with that ``delta``; ``w`` always enters
    with constant coefficients (see the module notes).
    """
    cfg = HL20Config() if config is None else config
    rg = cfg.ranges
    mp = cfg.mass_properties()
    w = list(w)
    if len(w) != N_CHANNELS:
        raise ValueError(f"w: expected {N_CHANNELS} Delta-channel inputs, got {len(w)}")
    (w_x, w_y, w_zc, w_i, w_mX, w_mN, w_mV, w_mG,
     w_lX, w_lN, w_lG, w_dX, w_dN, w_dV, w_cm) = w
    q, alpha, V, gamma, R, ad, mach, qbar, cl, cd, cm, g = _common(x, u, cfg)
    W0 = mp.mass * G0
    qS = qbar * ad.S
    l_n, d_n = qS * cl / W0, qS * cd / W0          # nominal lift / drag in units of m0 g0
    sa, ca = np.sin(alpha), np.cos(alpha)
    # body forces in g (nominal-mass units), with CL / CD multiplicative channels
    z_lX, z_dX = rg.cl * l_n * sa, rg.cd * d_n * ca
    X_s = l_n * sa + w_lX - d_n * ca - w_dX
    z_lN, z_dN = rg.cl * l_n * ca, rg.cd * d_n * sa
    N_s = l_n * ca + w_lN + d_n * sa + w_dN
    # load factors: divide by (1 + km delta_m): z = s - km w, output = z
    z_mX = X_s - rg.mass * w_mX
    z_mN = N_s - rg.mass * w_mN
    # V' drag term
    z_dV = rg.cd * d_n
    d_V = d_n + w_dV
    z_mV = d_V - rg.mass * w_mV
    # gamma' lift term (1/V applied before the uncertainty)
    lg = l_n * G0 / V
    z_lG = rg.cl * lg
    z_mG = lg + w_lG - rg.mass * w_mG
    gdot = z_mG - (g / V - V / R) * np.cos(gamma)
    # pitching moment in rad/s^2 (nominal inertia units)
    m_ref = qS * ad.cbar * cm / mp.iyy
    z_cm = rg.cm * m_ref
    z_x = rg.xcg * N_s
    z_zc = rg.zcg * X_s
    mom = m_ref + w_cm + (W0 / mp.iyy) * (mp.dx * N_s + w_x - mp.dz * X_s - w_zc)
    z_i = mom - rg.iyy * w_i
    z_y = 0.0 * w_y
    xdot = np.array([z_i, q - gdot, -G0 * z_mV - g * np.sin(gamma), gdot, V * np.sin(gamma)])
    y = np.array([q, z_mX, z_mN, alpha, gamma, qbar, mach, R - R_EARTH])
    z = np.array([z_x, z_y, z_zc, z_i, z_mX, z_mN, z_mV, z_mG, z_lX, z_lN, z_lG, z_dX, z_dN, z_dV, z_cm])
    return xdot, y, z


def channel_delta_vector(delta: Mapping[str, float] | None) -> np.ndarray:
    """Diagonal of Delta (15,) for the normalised parameter values ``delta`` (channel order)."""
    d = _check_delta(delta)
    return np.array([d[p] for p, _ in CHANNELS], dtype=float)


def solve_lft_loop(x, u, delta, config: HL20Config | None = None, tol=1e-13, max_iter=200):
    """Close ``w = Delta z`` on the nonlinear LFT model by fixed-point iteration.

    Returns ``(xdot, y, w)``. Used by tests as a second route to the perturbed
    model. Raises ``RuntimeError`` (with the residual) if it does not converge.
    """
    dv = channel_delta_vector(delta)
    w = np.zeros(N_CHANNELS)
    for _ in range(max_iter):
        xdot, y, z = lft_dynamics(x, u, w, config)
        w_new = dv * z
        if np.max(np.abs(w_new - w)) <= tol * (1 + np.max(np.abs(w_new))):
            return xdot, y, w_new
        w = w_new
    raise RuntimeError(f"solve_lft_loop: no convergence after {max_iter} iterations, |dw|={np.max(np.abs(w_new - w)):.3e}")
