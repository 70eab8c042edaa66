"""Stevens & Lewis F-16 model (pure numpy/Python, no ROS).

The aerodynamic, engine and mass data come from the package data file
``lpv_design/models/data/f16_stevens_lewis.json`` (Stevens, Lewis & Johnson,
*Aircraft Control and Simulation*, Appendix A; a subset of NASA TP-1538).
Every table is interpolated piecewise linearly in each dimension with
*linear extrapolation* outside the grid (the book's ``INT``/``SIGN(1.1, .)``
index trick, i.e. the end cells are extended; no clamping).

Two derivative functions are provided:

* :meth:`F16Model.derivatives_6dof` — the book's 13-state 6-DOF function
  ``F(TIME, X, XD)`` in *book units* (ft, ft/s, rad, rad/s, deg surfaces,
  percent power). It reproduces the book's Table 3.5-2 check case.
* :meth:`F16Model.derivatives` — the longitudinal plant in *SI units*:
  states ``[vt, alpha, theta, q, h, x, pow]`` =
  ``[m/s, rad, rad, rad/s, m, m, percent]``, inputs ``[throttle, elevator]``
  = ``[1 (0..1), rad]`` (elevator positive trailing edge down). It is the
  6-DOF model restricted to the vertical plane (beta = phi = psi = p = r = 0);
  the only 6-DOF terms dropped are the engine-gyroscopic roll/yaw
  accelerations ``c4*Heng*q`` and ``c9*Heng*q`` that a pitch rate induces
  (they do not feed back into the longitudinal states while the lateral
  states are held at zero). ``tests/test_f16_model.py`` checks that the
  longitudinal derivatives equal the corresponding 6-DOF components.

Internally everything runs in book units with plain Python floats: a
longitudinal derivative evaluation costs ~15 microseconds, so 10 s of flight
at 100 Hz with RK4 takes a few tens of milliseconds of CPU.
"""

from __future__ import annotations

import functools
import json
import math
from dataclasses import dataclass
from importlib import resources

import numpy as np

from lpv_design.units import FT
from lpv_design.models.atmosphere import adc_book

RTOD = 57.29578          # the book's rad -> deg constant
DATA_FILE = "f16_stevens_lewis.json"

STATE_NAMES = ("vt", "alpha", "theta", "q", "h", "x", "pow")
STATE_UNITS = ("m/s", "rad", "rad", "rad/s", "m", "m", "percent")
INPUT_NAMES = ("throttle", "elevator")
INPUT_UNITS = ("1", "rad")
# 6-DOF book state / input order (book units)
STATE_NAMES_6DOF = ("vt", "alpha", "beta", "phi", "theta", "psi", "p", "q", "r",
                    "pn", "pe", "h", "pow")
INPUT_NAMES_6DOF = ("thtl", "el", "ail", "rdr")


# --------------------------------------------------------------------------
# interpolation
# --------------------------------------------------------------------------
def _uniform_grid(values, name):
    """Return (x0, dx, n) of a uniform grid, or raise naming the grid."""
    g = np.asarray(values, dtype=float)
    d = np.diff(g)
    if g.ndim != 1 or g.size < 2 or not np.allclose(d, d[0], rtol=0, atol=1e-12 * max(1.0, abs(d[0]))) \
            or d[0] <= 0:
        raise ValueError(f"grid {name!r} must be uniform and increasing, got {g.tolist()}")
    return float(g[0]), float(d[0]), int(g.size)


class Table1D:
    """Piecewise-linear 1-D table on a uniform grid with linear extrapolation.

    Parameters
    ----------
    grid : sequence of float, shape (n,)
        Uniform, increasing breakpoints.
    values : sequence of float, shape (n,)
        Table values at the breakpoints.
    name : str
        Used in error messages.

    Calling the table with a Python float returns a float (fast scalar
    path); :meth:`evaluate` accepts arrays.
    """

    __slots__ = ("name", "x0", "dx", "inv_dx", "n", "v", "dv")

    def __init__(self, grid, values, name="table"):
        self.name = name
        self.x0, self.dx, self.n = _uniform_grid(grid, name)
        self.inv_dx = 1.0 / self.dx
        v = [float(a) for a in values]
        if len(v) != self.n:
            raise ValueError(f"table {name!r}: {len(v)} values for a grid of {self.n} points")
        self.v = v
        self.dv = [v[i + 1] - v[i] for i in range(self.n - 1)]

    def __call__(self, x):
        s = (x - self.x0) * self.inv_dx
        i = math.floor(s)
        if i < 0:
            i = 0
        elif i > self.n - 2:
            i = self.n - 2
        return self.v[i] + (s - i) * self.dv[i]

    def evaluate(self, x):
        """Vectorised evaluation; ``x`` array_like of any shape."""
        x = np.asarray(x, dtype=float)
        s = (x - self.x0) * self.inv_dx
        i = np.clip(np.floor(s), 0, self.n - 2).astype(int)
        v = np.asarray(self.v)
        dv = np.asarray(self.dv)
        return v[i] + (s - i) * dv[i]


class Table2D:
    """Bilinear table on a uniform grid with linear extrapolation in both axes.

    Parameters
    ----------
    xgrid : sequence of float, shape (nx,)
        Column breakpoints (the first argument of the call).
    ygrid : sequence of float, shape (ny,)
        Row breakpoints (the second argument).
    values : nested sequence, shape (ny, nx)
        ``values[j][i]`` is the value at ``(xgrid[i], ygrid[j])``.
    name : str
        Used in error messages.
    """

    __slots__ = ("name", "x0", "dx", "inv_dx", "nx", "y0", "dy", "inv_dy", "ny", "v")

    def __init__(self, xgrid, ygrid, values, name="table"):
        self.name = name
        self.x0, self.dx, self.nx = _uniform_grid(xgrid, name + ".x")
        self.y0, self.dy, self.ny = _uniform_grid(ygrid, name + ".y")
        self.inv_dx, self.inv_dy = 1.0 / self.dx, 1.0 / self.dy
        arr = np.asarray(values, dtype=float)
        if arr.shape != (self.ny, self.nx):
            raise ValueError(f"table {name!r}: shape {arr.shape}, expected {(self.ny, self.nx)} "
                             "(rows = second variable)")
        self.v = [list(map(float, row)) for row in arr]

    def __call__(self, x, y):
        s = (x - self.x0) * self.inv_dx
        i = math.floor(s)
        if i < 0:
            i = 0
        elif i > self.nx - 2:
            i = self.nx - 2
        t = (y - self.y0) * self.inv_dy
        j = math.floor(t)
        if j < 0:
            j = 0
        elif j > self.ny - 2:
            j = self.ny - 2
        fx = s - i
        r0 = self.v[j]
        r1 = self.v[j + 1]
        a = r0[i] + fx * (r0[i + 1] - r0[i])
        b = r1[i] + fx * (r1[i + 1] - r1[i])
        return a + (t - j) * (b - a)

    def evaluate(self, x, y):
        """Vectorised evaluation; ``x`` and ``y`` broadcast together."""
        x, y = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        s = (x - self.x0) * self.inv_dx
        t = (y - self.y0) * self.inv_dy
        i = np.clip(np.floor(s), 0, self.nx - 2).astype(int)
        j = np.clip(np.floor(t), 0, self.ny - 2).astype(int)
        v = np.asarray(self.v)
        fx, fy = s - i, t - j
        a = v[j, i] + fx * (v[j, i + 1] - v[j, i])
        b = v[j + 1, i] + fx * (v[j + 1, i + 1] - v[j + 1, i])
        return a + fy * (b - a)


# --------------------------------------------------------------------------
# data
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class F16Data:
    """Tables and constants of the Stevens & Lewis F-16 (book units).

    Build it with :func:`load_data`. Attribute names follow the data file.
    """

    raw: dict
    cx: Table2D
    cm: Table2D
    cz0: Table1D
    cl: Table2D
    cn: Table2D
    dlda: Table2D
    dldr: Table2D
    dnda: Table2D
    dndr: Table2D
    damp: tuple      # (CXq, CYr, CYp, CZq, Clr, Clp, Cmq, Cnr, Cnp) Table1D each
    t_idle: Table2D  # (alt_ft, mach)
    t_mil: Table2D
    t_max: Table2D
    rm: float        # 1/mass, 1/slug
    g: float         # ft/s^2
    s: float
    b: float
    cbar: float
    xcgr: float
    heng: float
    c: tuple         # c1..c9


def _build(raw):
    grids = raw["grids"]
    al = grids["alpha_deg"]
    el = grids["el_deg"]
    babs = grids["beta_abs_deg_CL_CN"]
    bsig = grids["beta_signed_deg_control_tables"]
    tm = grids["thrust_mach"]
    th = grids["thrust_alt_ft"]
    damp_names = ("CXq", "CYr", "CYp", "CZq", "Clr", "Clp", "Cmq", "Cnr", "Cnp")
    mg = raw["mass_geometry"]
    cc = mg["c_consts"]
    thr = raw["thrust_lbf"]
    return F16Data(
        raw=raw,
        cx=Table2D(al, el, raw["CX_alpha_el"], "CX_alpha_el"),
        cm=Table2D(al, el, raw["CM_alpha_el"], "CM_alpha_el"),
        cz0=Table1D(al, raw["CZ0_alpha"], "CZ0_alpha"),
        cl=Table2D(al, babs, raw["CL_roll_alpha_absbeta_book"], "CL_roll_alpha_absbeta_book"),
        cn=Table2D(al, babs, raw["CN_yaw_alpha_absbeta"], "CN_yaw_alpha_absbeta"),
        dlda=Table2D(al, bsig, raw["DLDA_alpha_beta"], "DLDA_alpha_beta"),
        dldr=Table2D(al, bsig, raw["DLDR_alpha_beta"], "DLDR_alpha_beta"),
        dnda=Table2D(al, bsig, raw["DNDA_alpha_beta"], "DNDA_alpha_beta"),
        dndr=Table2D(al, bsig, raw["DNDR_alpha_beta"], "DNDR_alpha_beta"),
        damp=tuple(Table1D(al, raw["DAMP_alpha"][k], "DAMP_alpha." + k) for k in damp_names),
        t_idle=Table2D(th, tm, thr["idle_pow0"], "thrust_lbf.idle_pow0"),
        t_mil=Table2D(th, tm, thr["mil_pow50"], "thrust_lbf.mil_pow50"),
        t_max=Table2D(th, tm, thr["max_pow100"], "thrust_lbf.max_pow100"),
        rm=float(mg["inv_mass_rm_per_slug"]),
        g=float(mg["g_ft_s2"]),
        s=float(mg["S_ft2"]),
        b=float(mg["b_ft"]),
        cbar=float(mg["cbar_ft"]),
        xcgr=float(mg["xcg_ref"]),
        heng=float(mg["Heng_slug_ft2_s"]),
        c=tuple(float(cc[f"c{k}"]) for k in range(1, 10)),
    )


@functools.lru_cache(maxsize=1)
def load_data():
    """Load the packaged Stevens & Lewis data file (cached).

    Returns
    -------
    F16Data
    """
    text = resources.files("lpv_design.models").joinpath("data", DATA_FILE).read_text(encoding="utf-8")
    return _build(json.loads(text))


# --------------------------------------------------------------------------
# engine
# --------------------------------------------------------------------------
def tgear(thtl):
    """Commanded power [percent] for throttle ``thtl`` in [0, 1] (book ``TGEAR``)."""
    return 64.94 * thtl if thtl <= 0.77 else 217.38 * thtl - 117.38


def rtau(dp):
    """Engine time-constant reciprocal [1/s] for a power error ``dp`` (book ``RTAU``)."""
    if dp <= 25.0:
        return 1.0
    if dp >= 50.0:
        return 0.1
    return 1.9 - 0.036 * dp


def pdot(p3, p1):
    """Power-lag derivative [percent/s]: actual power ``p3``, commanded ``p1`` (book ``PDOT``)."""
    if p1 >= 50.0:
        if p3 >= 50.0:
            t, p2 = 5.0, p1
        else:
            p2 = 60.0
            t = rtau(p2 - p3)
    else:
        if p3 >= 50.0:
            t, p2 = 5.0, 40.0
        else:
            p2 = p1
            t = rtau(p2 - p3)
    return t * (p2 - p3)


def thrust(data, pow_, alt_ft, mach):
    """Engine thrust [lbf] at power ``pow_`` [percent], altitude [ft], Mach (book ``THRUST``)."""
    tmil = data.t_mil(alt_ft, mach)
    if pow_ < 50.0:
        tidle = data.t_idle(alt_ft, mach)
        return tidle + (tmil - tidle) * pow_ * 0.02
    tmax = data.t_max(alt_ft, mach)
    return tmil + (tmax - tmil) * (pow_ - 50.0) * 0.02


# --------------------------------------------------------------------------
# model
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class F16Model:
    """The Stevens & Lewis F-16 with centre of gravity ``xcg``.

    Parameters
    ----------
    xcg : float
        Centre-of-gravity position as a fraction of the mean aerodynamic
        chord (default 0.30; the book's reference is 0.35, where the
        airframe is statically unstable at M 0.6 / 15000 ft).
    """

    xcg: float = 0.30

    def __post_init__(self):
        if not (math.isfinite(self.xcg) and 0.0 < self.xcg < 1.0):
            raise ValueError(f"xcg={self.xcg!r} must be a chord fraction in (0, 1)")

    @property
    def data(self):
        """The shared :class:`F16Data`."""
        return load_data()

    # ---------------------------------------------------------------- 6-DOF
    def derivatives_6dof(self, x, u):
        """Book 6-DOF state derivative (subroutine ``F``), book units.

        Parameters
        ----------
        x : array_like, shape (13,)
            ``[VT ft/s, alpha rad, beta rad, phi, theta, psi rad, P, Q, R rad/s,
            pn ft, pe ft, h ft, POW percent]``.
        u : array_like, shape (4,)
            ``[thtl (0..1), el deg, ail deg, rdr deg]``.

        Returns
        -------
        ndarray, shape (13,)
            Time derivatives in the same units per second.
        """
        x = [float(v) for v in np.asarray(x, dtype=float).ravel()]
        u = [float(v) for v in np.asarray(u, dtype=float).ravel()]
        if len(x) != 13 or len(u) != 4:
            raise ValueError(f"derivatives_6dof needs x of 13 and u of 4 entries, got {len(x)} and {len(u)}")
        d = self.data
        c1, c2, c3, c4, c5, c6, c7, c8, c9 = d.c
        thtl, el, ail, rdr = u
        vt = x[0]
        alpha = x[1] * RTOD
        beta = x[2] * RTOD
        phi, theta, psi = x[3], x[4], x[5]
        p, q, r = x[6], x[7], x[8]
        alt, pw = x[11], x[12]
        air = adc_book(vt, alt)
        amach, qbar = air.mach, air.qbar
        cpow = tgear(thtl)
        xd = [0.0] * 13
        xd[12] = pdot(pw, cpow)
        t = thrust(d, pw, alt, amach)
        # aerodynamic coefficients
        cxt = d.cx(alpha, el)
        cyt = -0.02 * beta + 0.021 * (ail / 20.0) + 0.086 * (rdr / 30.0)
        czt = d.cz0(alpha) * (1.0 - (beta / 57.3) ** 2) - 0.19 * (el / 25.0)
        dail, drdr = ail / 20.0, rdr / 30.0
        sgn = 1.0 if beta >= 0.0 else -1.0
        clt = sgn * d.cl(alpha, abs(beta)) + d.dlda(alpha, beta) * dail + d.dldr(alpha, beta) * drdr
        cmt = d.cm(alpha, el)
        cnt = sgn * d.cn(alpha, abs(beta)) + d.dnda(alpha, beta) * dail + d.dndr(alpha, beta) * drdr
        tvt = 0.5 / vt
        b2v = d.b * tvt
        cq = d.cbar * q * tvt
        cxq, cyr, cyp, czq, clr, clp, cmq, cnr, cnp = (f(alpha) for f in d.damp)
        cxt += cq * cxq
        cyt += b2v * (cyr * r + cyp * p)
        czt += cq * czq
        clt += b2v * (clr * r + clp * p)
        cmt += cq * cmq + czt * (d.xcgr - self.xcg)
        cnt += b2v * (cnr * r + cnp * p) - cyt * (d.xcgr - self.xcg) * d.cbar / d.b
        # force equations
        cbta = math.cos(x[2])
        uu = vt * math.cos(x[1]) * cbta
        vv = vt * math.sin(x[2])
        ww = vt * math.sin(x[1]) * cbta
        sth, cth = math.sin(theta), math.cos(theta)
        sph, cph = math.sin(phi), math.cos(phi)
        spsi, cpsi = math.sin(psi), math.cos(psi)
        qs = qbar * d.s
        qsb = qs * d.b
        rmqs = d.rm * qs
        gcth = d.g * cth
        qsph = q * sph
        ay = rmqs * cyt
        az = rmqs * czt
        udot = r * vv - q * ww - d.g * sth + d.rm * (qs * cxt + t)
        vdot = p * ww - r * uu + gcth * sph + ay
        wdot = q * uu - p * vv + gcth * cph + az
        dum = uu * uu + ww * ww
        xd[0] = (uu * udot + vv * vdot + ww * wdot) / vt
        xd[1] = (uu * wdot - ww * udot) / dum
        xd[2] = (vt * vdot - vv * xd[0]) * cbta / dum
        # kinematics
        xd[3] = p + (sth / cth) * (qsph + r * cph)
        xd[4] = q * cph - r * sph
        xd[5] = (qsph + r * cph) / cth
        # moments
        he = d.heng
        xd[6] = (c2 * p + c1 * r + c4 * he) * q + qsb * (c3 * clt + c4 * cnt)
        xd[7] = (c5 * p - c7 * he) * r + c6 * (r * r - p * p) + qs * d.cbar * c7 * cmt
        xd[8] = (c8 * p - c2 * r + c9 * he) * q + qsb * (c4 * clt + c9 * cnt)
        # navigation
        t1 = sph * cpsi
        t2 = cph * sth
        t3 = sph * spsi
        s1 = cth * cpsi
        s2 = cth * spsi
        s3 = t1 * sth - cph * spsi
        s4 = t3 * sth + cph * cpsi
        s5 = sph * cth
        s6 = t2 * cpsi + t3
        s7 = t2 * spsi - t1
        s8 = cph * cth
        xd[9] = uu * s1 + vv * s3 + ww * s6
        xd[10] = uu * s2 + vv * s4 + ww * s7
        xd[11] = uu * sth - vv * s5 - ww * s8
        return np.array(xd)

    # -------------------------------------------------------- longitudinal
    def derivatives_book(self, vt, alpha, theta, q, alt, pw, thtl, el):
        """Longitudinal derivatives in book units (scalar fast path).

        Parameters
        ----------
        vt : ft/s ; alpha, theta : rad ; q : rad/s ; alt : ft ; pw : percent
        thtl : throttle 0..1 ; el : elevator, deg (positive trailing edge down)

        Returns
        -------
        tuple of 7 floats
            ``(vt_dot ft/s^2, alpha_dot rad/s, theta_dot rad/s, q_dot rad/s^2,
            h_dot ft/s, x_dot ft/s, pow_dot percent/s)``.
        """
        d = self.data
        a_deg = alpha * RTOD
        tfac = 1.0 - 0.703e-5 * alt
        temp = 390.0 if alt >= 35000.0 else 519.0 * tfac
        qbar = 0.5 * 2.377e-3 * tfac ** 4.14 * vt * vt
        amach = vt / math.sqrt(1.4 * 1716.3 * temp)
        pwd = pdot(pw, tgear(thtl))
        t = thrust(d, pw, alt, amach)
        cq = d.cbar * q * 0.5 / vt
        cxt = d.cx(a_deg, el) + cq * d.damp[0](a_deg)
        czt = d.cz0(a_deg) - 0.19 * (el / 25.0) + cq * d.damp[3](a_deg)
        cmt = d.cm(a_deg, el) + cq * d.damp[6](a_deg) + czt * (d.xcgr - self.xcg)
        ca, sa = math.cos(alpha), math.sin(alpha)
        uu = vt * ca
        ww = vt * sa
        sth, cth = math.sin(theta), math.cos(theta)
        qs = qbar * d.s
        udot = -q * ww - d.g * sth + d.rm * (qs * cxt + t)
        wdot = q * uu + d.g * cth + d.rm * qs * czt
        vtd = (uu * udot + ww * wdot) / vt
        ad = (uu * wdot - ww * udot) / (vt * vt)
        qd = qs * d.cbar * d.c[6] * cmt
        hd = uu * sth - ww * cth
        xd = uu * cth + ww * sth
        return vtd, ad, q, qd, hd, xd, pwd

    def derivatives(self, x, u):
        """Longitudinal state derivative, SI units.

        Parameters
        ----------
        x : array_like, shape (7,)
            ``[vt m/s, alpha rad, theta rad, q rad/s, h m, x m, pow percent]``.
        u : array_like, shape (2,)
            ``[throttle (0..1), elevator rad]`` (elevator positive trailing
            edge down).

        Returns
        -------
        ndarray, shape (7,)
            ``[m/s^2, rad/s, rad/s, rad/s^2, m/s, m/s, percent/s]``.
        """
        vt, al, th, q, h, _x, pw = (float(v) for v in x)
        thtl, el = (float(v) for v in u)
        r = self.derivatives_book(vt / FT, al, th, q, h / FT, pw, thtl, el * RTOD)
        return np.array([r[0] * FT, r[1], r[2], r[3], r[4] * FT, r[5] * FT, r[6]])

    def air_data(self, vt_mps, h_m):
        """(Mach, dynamic pressure [Pa]) of the book ADC at SI speed [m/s] / altitude [m]."""
        a = adc_book(vt_mps / FT, h_m / FT)
        return a.mach, a.qbar * 47.88025898033584
