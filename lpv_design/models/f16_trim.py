"""Trim, linearisation and short-period extraction of the F-16 longitudinal plant.

SI units at this interface (see :mod:`lpv_design.models.f16`): states
``[vt m/s, alpha rad, theta rad, q rad/s, h m, x m, pow percent]``, inputs
``[throttle (0..1), elevator rad]`` (positive trailing edge down).

Level-flight trim (flight-path angle 0, wings level) solves
``vt_dot = alpha_dot = q_dot = 0`` for (alpha, throttle, elevator) with
``theta = alpha``, ``q = 0`` and the engine at its steady state
``pow = tgear(throttle)``. Mach is converted to true airspeed with the
model's own (book) atmosphere so that trim and model agree.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import control
import numpy as np
from scipy.optimize import least_squares

from lpv_design.errors import LPVError, TrimError
from lpv_design.units import FT
from lpv_design.models.atmosphere import speed_of_sound_book_fps
from lpv_design.models.f16 import (INPUT_NAMES, INPUT_UNITS, RTOD, STATE_NAMES, STATE_UNITS,
                                  F16Model, tgear)

#: trim search bounds: alpha [rad], throttle [1], elevator [rad]
ALPHA_BOUNDS = (-10.0 / RTOD, 45.0 / RTOD)
THROTTLE_BOUNDS = (0.0, 1.0)
ELEVATOR_BOUNDS = (-25.0 / RTOD, 25.0 / RTOD)
#: altitudes accepted by the trim [m] (thrust data end at 50000 ft = 15240 m; extrapolated above)
ALTITUDE_RANGE_M = (-500.0, 20000.0)
#: a trim is accepted when the 2-norm of (vt_dot [m/s^2], alpha_dot [rad/s], q_dot [rad/s^2]) is below this
TRIM_TOL = 1e-9

#: typical magnitudes used to scale finite-difference steps (SI, state then input order)
STATE_SCALES = np.array([100.0, 0.1, 0.1, 0.1, 1000.0, 1000.0, 10.0])
INPUT_SCALES = np.array([0.1, 0.1])
#: typical magnitudes of the derivative terms (round-off floor of the differences)
DERIV_SCALES = np.array([10.0, 1.0, 1.0, 1.0, 100.0, 100.0, 10.0])


@dataclass(frozen=True)
class TrimPoint:
    """A level-flight trim of the F-16 longitudinal plant (SI units).

    Attributes
    ----------
    mach : 1
    altitude_m : m
    vt_mps : true airspeed, m/s
    alpha_rad, theta_rad : rad (equal in level flight)
    throttle : 0..1
    elevator_rad : rad, positive trailing edge down
    pow : engine power, percent (= tgear(throttle))
    xcg : chord fraction
    residual_norm : 2-norm of (vt_dot, alpha_dot, q_dot) at the solution (SI)
    """

    mach: float
    altitude_m: float
    vt_mps: float
    alpha_rad: float
    theta_rad: float
    throttle: float
    elevator_rad: float
    pow: float
    xcg: float
    residual_norm: float

    @property
    def x(self):
        """Trim state, shape (7,), SI (x position 0)."""
        return np.array([self.vt_mps, self.alpha_rad, self.theta_rad, 0.0, self.altitude_m, 0.0,
                         self.pow])

    @property
    def u(self):
        """Trim input ``[throttle, elevator rad]``, shape (2,)."""
        return np.array([self.throttle, self.elevator_rad])


def mach_to_vt(mach, altitude_m):
    """True airspeed [m/s] for ``mach`` at ``altitude_m`` [m] with the book atmosphere."""
    return mach * speed_of_sound_book_fps(altitude_m / FT) * FT


def _residual_si(model, vt, h, z):
    alpha, thtl, el = z
    x = (vt, alpha, alpha, 0.0, h, 0.0, tgear(thtl))
    r = model.derivatives_book(vt / FT, alpha, alpha, 0.0, h / FT, x[6], thtl, el * RTOD)
    return np.array([r[0] * FT, r[1], r[3]])


def trim_level(model=None, *, mach=None, vt_mps=None, altitude_m, xcg=None, tol=TRIM_TOL):
    """Trim the F-16 in wings-level, constant-altitude flight.

    Give exactly one of ``mach`` and ``vt_mps``.

    Parameters
    ----------
    model : F16Model, optional
        Defaults to ``F16Model(xcg)`` (``xcg`` default 0.30).
    mach : float, optional
        Flight Mach number (book atmosphere).
    vt_mps : float, optional
        True airspeed, m/s.
    altitude_m : float
        Altitude, m.
    xcg : float, optional
        Only used when ``model`` is None.
    tol : float
        Accepted residual 2-norm of (vt_dot m/s^2, alpha_dot rad/s, q_dot rad/s^2).

    Returns
    -------
    TrimPoint

    Raises
    ------
    TrimError
        When the solver cannot drive the residual below ``tol`` within the
        bounds alpha in [-10, 45] deg, throttle in [0, 1], elevator in
        [-25, 25] deg; the message names the condition, the residual and the
        best point found (and which variable sits on its bound).
    """
    if model is None:
        model = F16Model(0.30 if xcg is None else xcg)
    if (mach is None) == (vt_mps is None):
        raise TrimError(f"give exactly one of mach ({mach!r}) and vt_mps ({vt_mps!r})")
    h = float(altitude_m)
    if not (math.isfinite(h) and ALTITUDE_RANGE_M[0] <= h <= ALTITUDE_RANGE_M[1]):
        raise TrimError(f"altitude_m={altitude_m!r} outside the trim range {ALTITUDE_RANGE_M} m "
                        "(book atmosphere/thrust data)")
    if mach is not None:
        if not (math.isfinite(mach) and mach > 0):
            raise TrimError(f"mach={mach!r} must be positive")
        vt = mach_to_vt(float(mach), h)
    else:
        vt = float(vt_mps)
        if not (math.isfinite(vt) and vt > 0):
            raise TrimError(f"vt_mps={vt_mps!r} must be positive")
    amach, _ = model.air_data(vt, h)
    cond = f"M={amach:.4f} (VT={vt:.2f} m/s), h={h:.1f} m, xcg={model.xcg}"

    scale = np.array([1.0, 1.0, 1.0])     # residuals already O(1) in SI
    lo = np.array([ALPHA_BOUNDS[0], THROTTLE_BOUNDS[0], ELEVATOR_BOUNDS[0]])
    hi = np.array([ALPHA_BOUNDS[1], THROTTLE_BOUNDS[1], ELEVATOR_BOUNDS[1]])
    best = None
    for z0 in ([0.05, 0.3, -0.02], [0.2, 0.6, -0.05], [0.4, 0.9, -0.2], [0.0, 0.1, 0.0]):
        sol = least_squares(lambda z: _residual_si(model, vt, h, z) / scale, np.array(z0),
                            bounds=(lo, hi), method="trf", x_scale=[0.1, 0.1, 0.1],
                            xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=2000)
        res = float(np.linalg.norm(_residual_si(model, vt, h, sol.x)))
        if best is None or res < best[1]:
            best = (sol.x, res)
        if res < tol:
            break
    z, res = best
    if not res < tol:
        names = ("alpha", "throttle", "elevator")
        on_bound = [f"{n}={v:.4g} at bound" for n, v, a, b in zip(names, z, lo, hi)
                    if abs(v - a) < 1e-6 or abs(v - b) < 1e-6]
        raise TrimError(f"no level-flight trim at {cond}: residual norm {res:.3e} > tol {tol:.1e} "
                        f"(best alpha={z[0]:.4f} rad, throttle={z[1]:.4f}, elevator={z[2]:.4f} rad"
                        + (f"; {', '.join(on_bound)}" if on_bound else "") + ")")
    return TrimPoint(mach=amach, altitude_m=h, vt_mps=vt, alpha_rad=float(z[0]),
                     theta_rad=float(z[0]), throttle=float(z[1]), elevator_rad=float(z[2]),
                     pow=tgear(float(z[1])), xcg=model.xcg, residual_norm=res)


# --------------------------------------------------------------------------
# linearisation
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class Jacobian:
    """Finite-difference Jacobians with their error estimates.

    Attributes
    ----------
    A : ndarray (7, 7) ; B : ndarray (7, 2)
    A_err, B_err : ndarray, same shapes
        ``|J(h) - J(h/2)|`` per entry (estimate of the truncation error of
        the coarser step; the returned value uses the Richardson combination).
    steps : ndarray (9,)
        Final step per variable (states then inputs), SI.
    """

    A: np.ndarray
    B: np.ndarray
    A_err: np.ndarray
    B_err: np.ndarray
    steps: np.ndarray


def _central(f, z, j, h):
    zp = z.copy()
    zm = z.copy()
    zp[j] += h
    zm[j] -= h
    return (f(zp) - f(zm)) / (2.0 * h)


def jacobians(model, x0, u0, *, rel_step=1e-5, rtol=1e-6, max_halvings=8):
    """Central-difference Jacobians of :meth:`F16Model.derivatives` with step control.

    For each variable ``j`` the step starts at ``h = rel_step * scale_j``
    (``scale`` = :data:`STATE_SCALES` / :data:`INPUT_SCALES`); the column is
    computed with ``h`` and ``h/2`` and combined by Richardson extrapolation.
    The step is accepted when, entry by entry, the two estimates differ by at
    most ``rtol * |J| + 100 eps F_i / h`` (``F_i`` = :data:`DERIV_SCALES`, the
    round-off floor); otherwise it is halved (at most ``max_halvings``
    times, which also moves the stencil off a nearby table breakpoint); the
    first step that settles is used. If no step settles, :class:`LPVError` is raised naming
    the variable. Exactly at a breakpoint the derivative does not exist and the
    (symmetric) estimate is the mean of the one-sided slopes.

    Parameters
    ----------
    model : F16Model
    x0 : array_like (7,), SI state ; u0 : array_like (2,), SI input

    Returns
    -------
    Jacobian
    """
    x0 = np.asarray(x0, dtype=float)
    u0 = np.asarray(u0, dtype=float)
    z0 = np.concatenate([x0, u0])
    nx = x0.size

    def f(z):
        return model.derivatives(z[:nx], z[nx:])

    scales = np.concatenate([STATE_SCALES, INPUT_SCALES])
    fscale = np.maximum(np.abs(f(z0)), DERIV_SCALES)
    eps = np.finfo(float).eps
    J = np.zeros((nx, z0.size))
    E = np.zeros_like(J)
    steps = np.zeros(z0.size)
    for j in range(z0.size):
        h = rel_step * scales[j]
        best = None
        for _ in range(max_halvings + 1):
            d1 = _central(f, z0, j, h)
            d2 = _central(f, z0, j, h / 2)
            err = np.abs(d1 - d2)
            excess = np.max(err / (rtol * np.abs(d2) + 100.0 * eps * fscale / h))
            if best is None or excess < best[0]:
                best = (excess, (4.0 * d2 - d1) / 3.0, err, h)
            if excess <= 1.0:
                break
            h /= 2
        if best[0] > 1.0:
            name = (STATE_NAMES + INPUT_NAMES)[j]
            raise LPVError(f"linearisation: the derivative with respect to {name} did not settle: "
                           f"estimates with steps {best[3]:.3g} and {best[3] / 2:.3g} differ by "
                           f"{best[0]:.3g} x the tolerance after {max_halvings} halvings (a table "
                           f"breakpoint within one step of the point, or a non-smooth model)")
        _, J[:, j], E[:, j], steps[j] = best
    return Jacobian(J[:, :nx], J[:, nx:], E[:, :nx], E[:, nx:], steps)


def linearize(model, trim, *, rel_step=1e-5):
    """Linearise the longitudinal plant about a trim point.

    Parameters
    ----------
    model : F16Model
    trim : TrimPoint (or any object with ``.x`` (7,) and ``.u`` (2,) in SI)

    Returns
    -------
    control.StateSpace
        7 states ``vt, alpha, theta, q, h, x, pow`` (m/s, rad, rad, rad/s, m,
        m, percent), inputs ``throttle, elevator`` (1, rad), outputs equal to
        the states (C = I, D = 0), named like the states. Deviations from trim.
    """
    jac = jacobians(model, trim.x, trim.u, rel_step=rel_step)
    n = len(STATE_NAMES)
    return control.ss(jac.A, jac.B, np.eye(n), np.zeros((n, len(INPUT_NAMES))),
                      states=list(STATE_NAMES), inputs=list(INPUT_NAMES),
                      outputs=list(STATE_NAMES), name=f"f16_lin_M{round(trim.mach * 1000):d}e-3_h{trim.altitude_m:.0f}m")


#: units of the linearisation's states/inputs, for docs and files
LINEAR_UNITS = dict(zip(STATE_NAMES + INPUT_NAMES, STATE_UNITS + INPUT_UNITS))


@dataclass(frozen=True)
class ShortPeriod:
    """Short-period coefficients at one trim point (docs/method.md Â§4 definitions).

    ``alpha_dot = Z_alpha alpha + Z_q q + Z_de de`` and
    ``q_dot = M_alpha alpha + M_q q + M_de de`` with alpha [rad], q [rad/s],
    de elevator [rad] positive trailing edge down. Units: Z_alpha, M_q 1/s;
    M_alpha 1/s^2; Z_de 1/s; M_de 1/s^2; Z_q 1 (the paper's model fixes it to 1).
    """

    Z_alpha: float
    M_alpha: float
    M_q: float
    Z_de: float
    M_de: float
    Z_q: float

    @property
    def A(self):
        """Short-period A matrix, states (alpha, q)."""
        return np.array([[self.Z_alpha, self.Z_q], [self.M_alpha, self.M_q]])

    @property
    def B(self):
        """Short-period B matrix, input elevator [rad]."""
        return np.array([[self.Z_de], [self.M_de]])

    def eigenvalues(self):
        """Short-period eigenvalues (complex, sorted by imaginary part), 1/s."""
        ev = np.linalg.eigvals(self.A)
        return ev[np.argsort(ev.imag)]

    def as_dict(self):
        """The coefficients as a plain dict."""
        return {k: getattr(self, k) for k in ("Z_alpha", "M_alpha", "M_q", "Z_de", "M_de", "Z_q")}


def short_period(lin):
    """Extract the (alpha, q) short-period block of a longitudinal linearisation.

    Parameters
    ----------
    lin : control.StateSpace
        As returned by :func:`linearize` (states/inputs named).

    Returns
    -------
    ShortPeriod
    """
    ia = lin.state_index["alpha"]
    iq = lin.state_index["q"]
    ie = lin.input_index["elevator"]
    A, B = np.asarray(lin.A), np.asarray(lin.B)
    return ShortPeriod(Z_alpha=float(A[ia, ia]), M_alpha=float(A[iq, ia]), M_q=float(A[iq, iq]),
                       Z_de=float(B[ia, ie]), M_de=float(B[iq, ie]), Z_q=float(A[ia, iq]))


def short_period_at(mach, altitude_m, xcg=0.30):
    """Trim at (``mach``, ``altitude_m`` [m]) and return ``(TrimPoint, ShortPeriod)``."""
    model = F16Model(xcg)
    tp = trim_level(model, mach=mach, altitude_m=altitude_m)
    return tp, short_period(linearize(model, tp))
