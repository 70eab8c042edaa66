"""Where the F-16 short-period dynamics jump, and what that costs any smooth LPV fit.

The Stevens & Lewis aerodynamic tables are piecewise linear in alpha (5 deg
breakpoints) and elevator (12 deg breakpoints). Where the *trim* angle of
attack or elevator crosses a breakpoint, the local derivatives (above all
``M_alpha``) jump, so the short-period eigenvalues of the direct
linearisation are discontinuous in (Mach, altitude) along those curves.

A model whose eigenvalues are continuous in (Mach, altitude) - every
polynomial or rational LFT is - cannot follow such a jump. With the
eigenvalue error ``e(p) = d(lambda_fit(p), lambda_dir(p)) / rho(p)`` of
:func:`lpv_design.problems.f16_nonlinear.eigenvalue_error` (``d`` a matching
distance between the two eigenvalue sets, ``rho`` the spectral radius of the
direct linearisation), the triangle inequality at two points ``p-``, ``p+``
straddling the curve gives

``max(e(p-), e(p+)) >= (d(lambda_dir(p-), lambda_dir(p+)) - d(lambda_fit(p-), lambda_fit(p+))) / (rho(p-) + rho(p+))``

and the fit term vanishes as ``p- -> p+``. :func:`continuity_bound` is that
limit: a lower bound on the worst eigenvalue error of *any* continuous model,
whatever its polynomial order.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from lpv_design.models.f16 import load_data
from lpv_design.models.f16_trim import F16Model, linearize, short_period, trim_level
from lpv_design.units import FT
#: half width of the altitude step across a crossing, ft (the continuous part of the
#: eigenvalues moves ~1e-5 1/s per ft, the jump ~0.1-1 1/s)
STRADDLE_FT = 2.0


@dataclass(frozen=True)
class Crossing:
    """A breakpoint crossing of the trim along a constant-Mach line.

    Attributes
    ----------
    mach : float
    altitude_ft : float
        Where the trim variable equals the breakpoint (to 1e-4 ft).
    variable : {'alpha', 'elevator'}
    breakpoint_deg : float
    eig_below, eig_above : ndarray (2,) complex
        Direct short-period eigenvalues at ``altitude_ft -/+ STRADDLE_FT``, 1/s.
    bound : float
        :func:`continuity_bound` of the two eigenvalue sets.
    """

    mach: float
    altitude_ft: float
    variable: str
    breakpoint_deg: float
    eig_below: np.ndarray
    eig_above: np.ndarray
    bound: float


def matching_distance(a, b):
    """Bottleneck distance between two eigenvalue pairs: min over pairings of the max |a_i - b_j|.

    Parameters
    ----------
    a, b : array_like (2,) complex

    Returns
    -------
    float
    """
    a, b = np.asarray(a, complex), np.asarray(b, complex)
    if a.shape != (2,) or b.shape != (2,):
        raise ValueError(f"matching_distance needs two eigenvalue pairs, got shapes {a.shape}, {b.shape}")
    straight = max(abs(a[0] - b[0]), abs(a[1] - b[1]))
    crossed = max(abs(a[0] - b[1]), abs(a[1] - b[0]))
    return float(min(straight, crossed))


def continuity_bound(eig_below, eig_above):
    """Lower bound on ``max(e(p-), e(p+))`` for every model with continuous eigenvalues.

    Parameters
    ----------
    eig_below, eig_above : array_like (2,) complex
        Direct eigenvalues on either side of a jump, 1/s.

    Returns
    -------
    float
        ``d(eig_below, eig_above) / (rho_below + rho_above)`` (dimensionless).
    """
    rho = np.max(np.abs(eig_below)) + np.max(np.abs(eig_above))
    return matching_distance(eig_below, eig_above) / float(rho)


def _trim_deg(model, mach, altitude_ft):
    tp = trim_level(model, mach=float(mach), altitude_m=float(altitude_ft) * FT)
    return {"alpha": np.degrees(tp.alpha_rad), "elevator": np.degrees(tp.elevator_rad)}


def _eigs(model, mach, altitude_ft):
    tp = trim_level(model, mach=float(mach), altitude_m=float(altitude_ft) * FT)
    return np.asarray(short_period(linearize(model, tp)).eigenvalues())


def breakpoint_crossings(machs=np.linspace(0.4, 0.8, 9), altitude_range_ft=(5000.0, 25000.0),
                         n_scan=21, xcg=0.30):
    """Find every trim alpha/elevator breakpoint crossing along constant-Mach lines.

    Parameters
    ----------
    machs : sequence of float
        Mach lines to scan (default: 9 over the design envelope 0.4-0.8).
    altitude_range_ft : (float, float)
        Altitude interval of each line, ft (default: the design envelope).
    n_scan : int
        Altitudes per line for bracketing; crossings closer together than one scan
        step are missed (the trim variables are monotonic in altitude on the envelope).
    xcg : float

    Returns
    -------
    list of Crossing
    """
    grids = load_data().raw["grids"]
    breakpoints = {"alpha": np.asarray(grids["alpha_deg"], float),
                   "elevator": np.asarray(grids["el_deg"], float)}
    model = F16Model(xcg)
    hs = np.linspace(*altitude_range_ft, int(n_scan))
    found = []
    for m in machs:
        scan = [_trim_deg(model, m, h) for h in hs]
        for var, bps in breakpoints.items():
            vals = np.array([s[var] for s in scan])
            for bp in bps:
                side = np.sign(vals - bp)
                for i in np.flatnonzero(side[:-1] * side[1:] < 0):
                    hc = brentq(lambda h: _trim_deg(model, m, h)[var] - bp, hs[i], hs[i + 1],
                                xtol=1e-4)
                    lo = _eigs(model, m, hc - STRADDLE_FT)
                    hi = _eigs(model, m, hc + STRADDLE_FT)
                    found.append(Crossing(float(m), float(hc), var, float(bp), lo, hi,
                                          continuity_bound(lo, hi)))
    return found


def crossings_markdown(crossings):
    """Markdown table of :func:`breakpoint_crossings` (for the docs)."""
    def fmt(ev):
        ev = np.sort_complex(ev)
        if abs(ev[0].imag) > 1e-9:
            return f"{ev[1].real:.3f} ± {abs(ev[1].imag):.3f}j"
        return f"{ev[0].real:.3f}, {ev[1].real:.3f}"

    rows = ["| Mach | altitude [ft] | trim variable = breakpoint | eigenvalues below → above [1/s] | "
            "bound on any continuous model |", "|---|---|---|---|---|"]
    for c in sorted(crossings, key=lambda c: -c.bound):
        rows.append(f"| {c.mach:.2f} | {c.altitude_ft:.0f} | {c.variable} = {c.breakpoint_deg:g}° | "
                    f"{fmt(c.eig_below)} → {fmt(c.eig_above)} | {100 * c.bound:.1f} % |")
    return "\n".join(rows)
