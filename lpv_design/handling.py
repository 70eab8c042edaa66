"""Pitch-rate step-response handling-quality criteria (paper 1, Table 1; docs/method.md §4).

Definitions (for a step command applied at ``t_step``; a negative step is
handled by flipping the sign, so "above" means "beyond the steady state in the
direction of the step"):

* ``q0``       the response at ``t_step`` (linear interpolation);
* ``q_ss``     the steady-state value: the mean of ``q`` over the last
  ``settle_fraction`` of the record (or given explicitly); the record must be
  settled there (peak-to-peak variation <= ``settle_tol`` of the step size);
* max slope    the largest ``dq/dt`` after ``t_step``: the sample with the
  largest central difference, refined by a local degree-4 polynomial on 7
  samples (tangent point where its second derivative vanishes) when that
  polynomial fits the samples (smooth records); otherwise (kinks, noise) the
  finite difference itself. The tangent is the line through ``(t_m, q(t_m))``
  with that slope;
* ``t1``       time from ``t_step`` to where the tangent crosses ``q0``, s;
* ``t2``       time from ``t_step`` to where the tangent crosses ``q_ss``, s;
* ``Δt = t2 - t1 = (q_ss - q0) / slope``, s;
* ``Δq1``      the first peak above ``q_ss`` (max of ``q - q_ss`` between the
  first upward and the next downward crossing of ``q_ss``), ``0`` if ``q``
  never exceeds ``q_ss`` by more than ``peak_tol`` (1 %) of the step. The
  steady state itself is only known to ``settle_tol`` (2 %) of the step, so a
  smaller "overshoot" is not resolved, and the ratio of two sub-percent
  quantities is not a damping measure (measured: a bank design whose response
  rose to 0.02 % above its final value and then 0.27 % below it read
  Δq2/Δq1 = 12.9, "Level 3", for a visibly well-damped step);
* ``Δq2``      the following dip below ``q_ss`` (``q_ss - min q`` between that
  downward crossing and the next upward one), ``0`` if none;
* ``Δq2/Δq1``  their ratio, ``0`` when there is no overshoot.

Level 1 / Level 2 limits (``VT`` true airspeed in ft/s)::

    t1 max          0.12 s      0.17 s
    Δq2/Δq1 max     0.30        0.60
    Δt max          500/VT s    1600/VT s
    Δt min          9/VT s      3.2/VT s

The level is 1 if every Level 1 limit is met, 2 if every Level 2 limit is met,
else 3. :class:`Assessment` lists every check with its value, limit and margin,
and names the failing ones.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from lpv_design.errors import DataError
from lpv_design.models.atmosphere import mach_to_tas

__all__ = ["StepMetrics", "Check", "Assessment", "step_metrics", "level_limits", "assess",
           "true_airspeed_fps", "handling_qualities"]

from lpv_design.units import FT

LIMITS = {
    # name: (kind, level-1 limit, level-2 limit) ; Δt limits are coefficients of 1/VT
    "t1": ("max", 0.12, 0.17),
    "dq2_dq1": ("max", 0.30, 0.60),
    "dt_max": ("max", 500.0, 1600.0),
    "dt_min": ("min", 9.0, 3.2),
}


#: result key of each checked quantity (the ``hq[]`` vocabulary, docs/cli.md "JSON results")
CRITERION_KEY = {"t1": "t1_s", "dq2_dq1": "dq2_dq1", "dt": "delta_t_s"}


@dataclass(frozen=True)
class StepMetrics:
    """Pitch-rate step-response metrics (see the module docstring for definitions).

    Attributes
    ----------
    t1, t2, dt : float  s
    dq1, dq2 : float    units of q (>= 0, in the direction of the step)
    dq2_dq1 : float     ratio (0 without overshoot)
    q0, q_ss : float    initial and steady-state values, units of q
    t_max_slope : float s after t_step
    max_slope : float   units of q per s (signed as the step)
    """

    t1: float
    t2: float
    dt: float
    dq1: float
    dq2: float
    dq2_dq1: float
    q0: float
    q_ss: float
    t_max_slope: float
    max_slope: float


@dataclass(frozen=True)
class Check:
    """One criterion at one level: ``passed`` and ``margin`` (>= 0 when passed, in the value's units)."""

    name: str
    level: int
    kind: str
    value: float
    limit: float
    passed: bool
    margin: float

    def describe(self) -> str:
        op = "<=" if self.kind == "max" else ">="
        state = "ok" if self.passed else f"FAILS by {abs(self.margin):.4g}"
        return f"{self.name} = {self.value:.4g} (Level {self.level} needs {op} {self.limit:.4g}): {state}"

    @property
    def margin_key(self) -> str:
        """Result key of this check's margin: ``t1_s``, ``dq2_dq1``, ``delta_t_max_s``,
        ``delta_t_min_s``."""
        if self.name == "dt":
            return f"delta_t_{self.kind}_s"
        return CRITERION_KEY[self.name]

    def as_miss(self) -> dict:
        """``{"criterion", "bound", "value", "limit", "amount", "normalised"}`` (result vocabulary:
        ``criterion`` is the hq key of the quantity, ``bound`` ``max`` or ``min``)."""
        amount = abs(self.margin)
        return {"criterion": CRITERION_KEY[self.name], "bound": self.kind,
                "value": float(self.value), "limit": float(self.limit), "amount": float(amount),
                "normalised": float(amount / abs(self.limit))}


@dataclass(frozen=True)
class Assessment:
    """Handling-quality level of one step response.

    Attributes
    ----------
    level : int        1, 2 or 3 (3 = worse than Level 2)
    vt_fps : float     true airspeed used for the Δt limits, ft/s
    metrics : StepMetrics
    checks : tuple of Check   every criterion at Level 1 and Level 2
    """

    level: int
    vt_fps: float
    metrics: StepMetrics
    checks: tuple

    @property
    def failures(self) -> list[str]:
        """Descriptions of the Level 1 checks that fail (which criterion and by how much)."""
        return [c.describe() for c in self.checks if c.level == 1 and not c.passed]

    def level1_misses(self) -> list[dict]:
        """The failed Level 1 checks as :meth:`Check.as_miss` dicts."""
        return [c.as_miss() for c in self.checks if c.level == 1 and not c.passed]

    def level1_margin(self) -> dict:
        """``{margin key: margin}`` of the Level 1 checks (>= 0 passes; units of the criterion)."""
        return {c.margin_key: float(c.margin) for c in self.checks if c.level == 1}

    def as_dict(self) -> dict:
        """JSON summary in the result vocabulary (docs/cli.md "JSON results"): ``level``,
        ``t1_s``, ``dq2_dq1``, ``delta_t_s``, ``vt_m_s`` and ``failed`` (the missed Level 1
        criteria, :meth:`level1_misses`)."""
        m = self.metrics
        return {"level": int(self.level), "t1_s": float(m.t1), "dq2_dq1": float(m.dq2_dq1),
                "delta_t_s": float(m.dt), "vt_m_s": float(self.vt_fps * FT),
                "failed": self.level1_misses()}


def true_airspeed_m_s(mach: float, altitude_m: float) -> float:
    """True airspeed in m/s from Mach and geometric altitude (ISA 1976 speed of sound)."""
    if not (np.isfinite(mach) and mach > 0):
        raise DataError(f"mach must be finite and > 0, got mach={mach!r}")
    return float(mach_to_tas(mach, altitude_m))


def true_airspeed_fps(mach: float, altitude_m: float) -> float:
    """True airspeed in ft/s from Mach and geometric altitude (ISA 1976 speed of sound)."""
    return true_airspeed_m_s(mach, altitude_m) / FT


def level_limits(vt_fps: float) -> dict:
    """Numeric limits at a given true airspeed.

    Returns
    -------
    dict name -> (kind, level-1 limit, level-2 limit); names ``t1`` (s), ``dq2_dq1``,
    ``dt_max`` and ``dt_min`` (s).
    """
    if not (np.isfinite(vt_fps) and vt_fps > 0):
        raise DataError(f"vt_fps must be finite and > 0, got vt_fps={vt_fps!r}")
    out = {}
    for name, (kind, l1, l2) in LIMITS.items():
        if name.startswith("dt_"):
            l1, l2 = l1 / vt_fps, l2 / vt_fps
        out[name] = (kind, l1, l2)
    return out


def _crossings(e: np.ndarray, start: int, upward: bool) -> int | None:
    """First index k >= start with e[k] >= 0 (upward) or e[k] < 0 (downward) after the opposite sign."""
    idx = np.nonzero(e[start:] >= 0)[0] if upward else np.nonzero(e[start:] < 0)[0]
    return int(start + idx[0]) if idx.size else None


def _peak(t, y, lo, hi, sign):
    """Extremum of sign*y on [lo, hi) with parabolic refinement; returns value of sign*y."""
    seg = sign * y[lo:hi]
    k = lo + int(np.argmax(seg))
    v = sign * y[k]
    if lo < k < hi - 1 and 0 < k < len(y) - 1:
        y0, y1, y2 = sign * y[k - 1], sign * y[k], sign * y[k + 1]
        den = y0 - 2 * y1 + y2
        if den < 0:
            v = y1 - 0.25 * (y0 - y2) ** 2 / den
    return float(v)


def step_metrics(t: Any, q: Any, *, t_step: float | None = None, q_ss: float | None = None,
                 settle_fraction: float = 0.1, settle_tol: float = 0.02, min_samples: int = 20,
                 peak_tol: float = 0.01) -> StepMetrics:
    """Compute t1, t2, Δt, Δq1, Δq2 from a sampled pitch-rate step response.

    Parameters
    ----------
    t : array_like, shape (n,)
        Time, s, strictly increasing.
    q : array_like, shape (n,)
        Pitch rate (any consistent unit, e.g. rad/s).
    t_step : float, optional
        Time the step is applied, s (default ``t[0]``).
    q_ss : float, optional
        Steady-state value; default: mean over the last ``settle_fraction`` of the record.
    settle_fraction : float
        Fraction of the record used to estimate/verify the steady state.
    settle_tol : float
        Allowed peak-to-peak variation over that window, as a fraction of ``|q_ss - q0|``.
    min_samples : int
        Minimum number of samples after ``t_step``.
    peak_tol : float
        Overshoots ``Δq1 <= peak_tol * |q_ss - q0|`` count as none (``Δq1 = Δq2 = 0``);
        default 1 % of the step (half ``settle_tol``, the resolution of ``q_ss``).

    Returns
    -------
    StepMetrics

    Raises
    ------
    DataError
        Mismatched lengths, NaN/inf, non-increasing time, too few samples, zero step
        amplitude, an unsettled record, or no positive slope.
    """
    t = np.asarray(t, dtype=float).reshape(-1)
    q = np.asarray(q, dtype=float).reshape(-1)
    if t.size != q.size:
        raise DataError(f"t and q must have the same length, got {t.size} and {q.size}")
    if not np.all(np.isfinite(t)) or not np.all(np.isfinite(q)):
        bad = int(np.argmax(~(np.isfinite(t) & np.isfinite(q))))
        raise DataError(f"t/q contain NaN or inf (first at index {bad})")
    if t.size < 2 or np.any(np.diff(t) <= 0):
        raise DataError("t must be strictly increasing with at least 2 samples")
    ts = float(t[0]) if t_step is None else float(t_step)
    if not (t[0] <= ts < t[-1]):
        raise DataError(f"t_step={ts} outside the record [{t[0]}, {t[-1]}] s")
    q0 = float(np.interp(ts, t, q))
    keep = t >= ts
    tt, qq = t[keep], q[keep]
    if tt.size < min_samples:
        raise DataError(f"record too short: {tt.size} samples after t_step, need >= {min_samples}")
    nwin = max(3, int(np.ceil(settle_fraction * tt.size)))
    win = qq[-nwin:]
    qs = float(np.mean(win)) if q_ss is None else float(q_ss)
    amp = qs - q0
    if not np.isfinite(amp) or abs(amp) <= 1e-12 * max(1.0, np.max(np.abs(qq))):
        raise DataError(f"step amplitude q_ss - q0 = {amp:.3g} is zero: no step response in the record")
    if q_ss is None and np.ptp(win) > settle_tol * abs(amp):
        raise DataError(f"response not settled: last {nwin} samples vary by {np.ptp(win):.3g} "
                        f"> {settle_tol} x step {abs(amp):.3g}; record longer or give q_ss")
    sgn = 1.0 if amp > 0 else -1.0
    y = sgn * (qq - q0)  # positive-going response from 0 to A
    A = abs(amp)
    dy = np.gradient(y, tt, edge_order=2)
    k = int(np.argmax(dy))
    # local degree-4 polynomial on up to 7 samples around the steepest sample: the tangent point is
    # where its second derivative vanishes (or a window end), O(h^4) accurate on smooth responses
    lo, hi = max(0, k - 3), min(tt.size, k + 4)
    xs = tt[lo:hi] - tt[k]
    deg = min(4, xs.size - 1)
    c = np.polyfit(xs, y[lo:hi], deg)
    d1, d2 = np.polyder(c, 1), np.polyder(c, 2)
    cand = [xs[0], xs[-1], 0.0]
    if d2.size > 1:
        cand += [float(r.real) for r in np.roots(d2) if abs(r.imag) < 1e-12 and xs[0] <= r.real <= xs[-1]]
    # stay near the sample with the largest finite-difference slope
    h = max(xs[-1] - xs[0], 1e-300)
    cand = [x for x in cand if abs(x) <= 0.5 * h + 1e-15] or [0.0]
    x_best = max(cand, key=lambda x: np.polyval(d1, x))
    resid = float(np.max(np.abs(np.polyval(c, xs) - y[lo:hi])))
    rise = float(np.ptp(y[lo:hi]))
    if resid <= 1e-6 * max(rise, 1e-300):
        slope = float(np.polyval(d1, x_best))
        tm = float(tt[k] + x_best)
        ym = float(np.polyval(c, x_best))
    else:
        # not smooth at the sample scale (kink, noise): the largest finite difference itself
        slope, tm, ym = float(dy[k]), float(tt[k]), float(y[k])
    if slope <= 0:
        raise DataError("response has no positive slope in the direction of the step")
    t_zero = tm - ym / slope
    t_ss = tm + (A - ym) / slope
    e = y - A
    i1 = _crossings(e, 0, upward=True)
    dq1 = dq2 = 0.0
    if i1 is not None:
        i2 = _crossings(e, i1, upward=False)
        hi1 = i2 if i2 is not None else e.size
        dq1 = max(_peak(tt, e, i1, hi1, +1.0), 0.0)
        if i2 is not None:
            i3 = _crossings(e, i2, upward=True)
            dq2 = max(_peak(tt, e, i2, i3 if i3 is not None else e.size, -1.0), 0.0)
    if dq1 <= peak_tol * A:
        dq1 = dq2 = 0.0  # no overshoot beyond the tolerance (steady-state estimation noise)
    ratio = dq2 / dq1 if dq1 > 0 else 0.0
    return StepMetrics(t1=t_zero - ts, t2=t_ss - ts, dt=t_ss - t_zero, dq1=dq1, dq2=dq2, dq2_dq1=ratio,
                       q0=q0, q_ss=qs, t_max_slope=tm - ts, max_slope=sgn * slope)


def assess(metrics: StepMetrics, vt_fps: float) -> Assessment:
    """Level (1, 2, 3) of a step response with every check and its margin."""
    lim = level_limits(vt_fps)
    vals = {"t1": metrics.t1, "dq2_dq1": metrics.dq2_dq1, "dt_max": metrics.dt, "dt_min": metrics.dt}
    checks = []
    ok = {1: True, 2: True}
    for lvl in (1, 2):
        for name, (kind, l1, l2) in lim.items():
            limit = l1 if lvl == 1 else l2
            v = vals[name]
            margin = (limit - v) if kind == "max" else (v - limit)
            passed = bool(margin >= 0)
            ok[lvl] &= passed
            label = "dt" if name.startswith("dt") else name
            checks.append(Check(label, lvl, kind, float(v), float(limit), passed, float(margin)))
    level = 1 if ok[1] else (2 if ok[2] else 3)
    return Assessment(level=level, vt_fps=float(vt_fps), metrics=metrics, checks=tuple(checks))


def handling_qualities(t: Any, q: Any, mach: float, altitude_m: float, **kwargs) -> Assessment:
    """Step metrics and level at a flight condition (VT from Mach and altitude, ISA).

    Parameters
    ----------
    t, q : see :func:`step_metrics`
    mach : float
    altitude_m : float   m
    **kwargs : passed to :func:`step_metrics`

    Returns
    -------
    Assessment
    """
    return assess(step_metrics(t, q, **kwargs), true_airspeed_fps(mach, altitude_m))
