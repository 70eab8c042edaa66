"""Outer-loop autopilot (ROS-free core of ``autopilot_node``): a Mach/altitude profile held
by a pitch-rate command to the inner-loop scheduler and a throttle command to the engine.

The aircraft follows a reference path in (Mach, altitude) (:class:`ClimbProfile`),
as a pilot flying a climb schedule would, with two loops (all SI):

Flight path (pitch-rate command, rad/s)::

    hdot_cmd  = hdot_ref + clip(k_h (h_ref - h), -c_max, c_max)     m/s
    gamma_cmd = asin(clip(hdot_cmd / V, -sin gamma_max, sin gamma_max))
    gamma     = theta - alpha                                       (wings level, no wind)
    q_ff      = hddot_ref / (V cos gamma_cmd)                        path curvature
    q_ap      = clip(q_ff + k_gamma (gamma_cmd - gamma) - k_d gammadot, -q_max, q_max)

``gammadot`` is the filtered derivative of gamma (time constant
``gamma_rate_filter_s``, :class:`lpv_ros.rate_monitor.FilteredRate`). The inner
loop makes q follow ``q_ap`` and gamma follows q through the path lag
``T = -1/Z_alpha`` (nonlinear F-16 trims: 0.60-2.61 s over M 0.4-0.8 x
5000-25000 ft, 1.20 s at M 0.45 / 6000 ft, 1.28 s at M 0.75 / 22000 ft):
``gamma/q ~ 1/(s (T s + 1))``, so with a fast inner loop the flight-path loop
closes to ``T s^2 + (1 + k_d) s + k_gamma``: no steady gamma error in a steady
climb, and the damping term keeps it damped over that range of ``T`` and with
a slow inner loop (defaults ``k_gamma`` 0.6 /s, ``k_d`` 0.5: natural frequency
0.63 rad/s and damping ratio 0.79 at ``T`` = 1.5 s, 0.48 rad/s and 0.60 at
2.61 s, 1.0 rad/s and 1.25 at 0.60 s). The curvature feed-forward ``q_ff`` (the
reference's vertical acceleration) removes the loop's lag behind a changing
climb angle (``(1 + k_d) / k_gamma`` = 2.5 s of it without). With the
climb-rate feed-forward the altitude error decays at about ``k_h``, at most
at ``c_max`` (an altitude recapture at a bounded vertical speed instead of a
pitch-rate command at its limit); keep ``k_gamma`` well below the inner
loop's bandwidth and ``k_h`` well below the flight-path loop's.

Speed (throttle 0..1)::

    e  = M_ref - M
    u  = u0 + k_e (hdot_ref + V^2 Mdot_ref / (g M)) / V + k_p e + k_i int e

a PI on the Mach error plus a specific-excess-power feed-forward: ``k_e``
[throttle per unit of (climb angle + acceleration / g)] is roughly the weight
over the thrust gained per unit throttle (F-16 at military power:
20500 lbf / 14000 lbf ~ 1.4). The integral stops while the throttle saturates
in the direction of the error (anti-windup). ``u0`` makes the engagement
bumpless: on the first sample ``u`` equals the measured throttle (NaN: the
``throttle_initial`` value).

Superimposed pitch-rate doublets (:class:`DoubletTrain`, for handling-quality
ratings) are flown as a pilot flies them with control-wheel steering: from
``lead_s`` before a doublet until its end the flight-path loop is faded out
over ``hold_fade_s``, leaving only the curvature feed-forward ``q_ff`` (zero
in the steady part of the profile): the inner loop holds the attitude, q has
settled when the first step comes and the autopilot does not fight the input;
afterwards the loop fades back in over ``hold_fade_s`` and recaptures the
path. The speed loop keeps running. Each doublet gives two rated steps:
``+a`` at its start and ``-2a`` at its middle (:meth:`DoubletTrain.edges`).
The altitude excursion this costs is measured (``sim_nodes.envelope_flight``):
the doublet itself leaves about ``V a w^2`` (half period ``w``; gamma follows
the triangular attitude excursion), which every second doublet, having the
opposite sign, takes back; holding the attitude in an accelerating climb adds
a climb-angle drift as alpha falls with speed. Place the doublets in the
steady part of the profile (not in the blends), where ``q_ap`` is small.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from lpv_ros.rate_monitor import FilteredRate

from lpv_design.units import FT, G0
#: ``/flight/state`` labels (:data:`sim_nodes.plant_sim.STATE_LAYOUT`) of :meth:`Autopilot.step`'s
#: arguments, in order
STATE_INPUTS = ("t", "mach", "altitude_m", "vt_mps", "alpha_rad", "theta_rad", "throttle")


def state_inputs(values, labels=None):
    """:meth:`Autopilot.step` arguments from a ``/flight/state`` row.

    Parameters
    ----------
    values : sequence of float
    labels : sequence of str, optional
        Label of each value (default :data:`sim_nodes.plant_sim.STATE_LAYOUT`).

    Raises
    ------
    ValueError
        A label of :data:`STATE_INPUTS` missing (``throttle`` may be: NaN then), or
        fewer values than labels.
    """
    if labels is None:
        from sim_nodes.plant_sim import STATE_LAYOUT as labels
    labels = list(labels)
    if len(values) < len(labels):
        raise ValueError(f"state has {len(values)} values for {len(labels)} labels {labels}")
    missing = [k for k in STATE_INPUTS[:-1] if k not in labels]
    if missing:
        raise ValueError(f"state labels {labels} lack {missing}")
    return tuple(float(values[labels.index(k)]) if k in labels else math.nan
                 for k in STATE_INPUTS)


def _finite(name, value, positive=False, nonnegative=False):
    v = float(value)
    if not math.isfinite(v) or (positive and not v > 0) or (nonnegative and v < 0):
        need = "> 0" if positive else (">= 0" if nonnegative else "finite")
        raise ValueError(f"{name} must be {need}, got {value!r}")
    return v


@dataclass(frozen=True)
class ClimbProfile:
    """Reference path from ``(mach0, altitude0_m)`` to ``(mach1, altitude1_m)``.

    Before ``start_s`` the reference is the start point, after
    ``start_s + duration_s`` the end point. In between both follow one
    progress variable ``s(t)`` from 0 to 1 whose rate is a trapezoid with
    raised-cosine ramps of ``blend_s`` at both ends (continuous rates), so the
    reference rates peak at ``ΔM / (duration_s - blend_s)`` and
    ``Δh / (duration_s - blend_s)``.

    Parameters
    ----------
    mach0, altitude0_m, mach1, altitude1_m : float
        Start and end (Mach, m).
    start_s, duration_s, blend_s : float
        s; ``0 <= blend_s <= duration_s / 2``.
    """

    mach0: float = 0.45
    altitude0_m: float = 6000 * FT
    mach1: float = 0.75
    altitude1_m: float = 22000 * FT
    start_s: float = 5.0
    duration_s: float = 125.0
    blend_s: float = 15.0

    def __post_init__(self):
        for name in ("mach0", "mach1"):
            _finite(name, getattr(self, name), positive=True)
        for name in ("altitude0_m", "altitude1_m", "start_s"):
            _finite(name, getattr(self, name))
        _finite("duration_s", self.duration_s, positive=True)
        _finite("blend_s", self.blend_s, nonnegative=True)
        if self.blend_s > 0.5 * self.duration_s:
            raise ValueError(f"blend_s={self.blend_s!r} must be <= duration_s / 2 = "
                             f"{0.5 * self.duration_s!r}")

    @property
    def end_s(self):
        """End of the transition, s."""
        return self.start_s + self.duration_s

    @property
    def peak_progress_rate(self):
        """Largest ``ds/dt``, 1/s."""
        return 1.0 / (self.duration_s - self.blend_s)

    @property
    def peak_mach_rate(self):
        """Largest ``|dM_ref/dt|``, 1/s."""
        return abs(self.mach1 - self.mach0) * self.peak_progress_rate

    @property
    def peak_climb_rate(self):
        """Largest ``|dh_ref/dt|``, m/s."""
        return abs(self.altitude1_m - self.altitude0_m) * self.peak_progress_rate

    def _ramp(self, tau):
        """Progress and its rate ``tau`` s into the first blend (``0 <= tau <= blend_s``)."""
        r, b = self.peak_progress_rate, self.blend_s
        return (r * (0.5 * tau - b / (2 * math.pi) * math.sin(math.pi * tau / b)),
                r * 0.5 * (1.0 - math.cos(math.pi * tau / b)))

    def progress(self, t):
        """``(s, ds/dt, d2s/dt2)`` at time ``t`` [s]."""
        tau = float(t) - self.start_s
        d, b, r = self.duration_s, self.blend_s, self.peak_progress_rate
        if tau <= 0.0 or tau >= d:
            return (0.0 if tau <= 0.0 else 1.0), 0.0, 0.0
        if tau < b:
            return (*self._ramp(tau), self._ramp_acceleration(tau))
        if tau <= d - b:
            return r * (0.5 * b + tau - b), r, 0.0
        s, sd = self._ramp(d - tau)
        return 1.0 - s, sd, -self._ramp_acceleration(d - tau)

    def _ramp_acceleration(self, tau):
        b = self.blend_s
        return self.peak_progress_rate * 0.5 * math.pi / b * math.sin(math.pi * tau / b)

    def reference(self, t):
        """``(mach, altitude_m, mach_rate [1/s], climb_rate [m/s])`` of the path at ``t``."""
        s, sd, _ = self.progress(t)
        dm, dh = self.mach1 - self.mach0, self.altitude1_m - self.altitude0_m
        return self.mach0 + dm * s, self.altitude0_m + dh * s, dm * sd, dh * sd

    def vertical_acceleration(self, t):
        """``d2h_ref/dt2`` at ``t``, m/s^2."""
        return (self.altitude1_m - self.altitude0_m) * self.progress(t)[2]


@dataclass(frozen=True)
class DoubletTrain:
    """Pitch-rate doublets ``+amplitude`` for ``half_period_s``, then ``-amplitude`` as long,
    every ``period_s`` from ``start_s`` on, ``count`` of them (rad/s, s); the odd-numbered
    ones (second, fourth, ...) with the opposite sign. ``lead_s``: the outer loop's
    hold begins that long before each doublet (:meth:`holding`).
    """

    amplitude: float = math.radians(2.0)
    half_period_s: float = 3.0
    period_s: float = 12.0
    start_s: float = 21.0
    count: int = 0
    lead_s: float = 2.5

    def __post_init__(self):
        _finite("amplitude", self.amplitude)
        _finite("half_period_s", self.half_period_s, positive=True)
        _finite("period_s", self.period_s, positive=True)
        _finite("start_s", self.start_s)
        _finite("lead_s", self.lead_s, nonnegative=True)
        if self.period_s < 2 * self.half_period_s + self.lead_s:
            raise ValueError(f"period_s={self.period_s!r} must be >= 2 x half_period_s + "
                             f"lead_s = {2 * self.half_period_s + self.lead_s!r} (doublets "
                             f"must not overlap)")
        if int(self.count) != self.count or self.count < 0:
            raise ValueError(f"count must be a whole number >= 0, got {self.count!r}")

    def _sign(self, i):
        return 1.0 if i % 2 == 0 else -1.0

    def _phase(self, t):
        """(index, time into that doublet, may be negative down to -lead_s) or None outside
        every hold window."""
        tau = float(t) - self.start_s + self.lead_s
        if tau < 0.0 or self.amplitude == 0.0:
            return None
        i = int(tau // self.period_s)
        if i >= self.count:
            return None
        u = tau - i * self.period_s - self.lead_s
        return (i, u) if u < 2.0 * self.half_period_s else None

    def holding(self, t):
        """True from ``lead_s`` before a doublet until its end."""
        return self._phase(t) is not None

    def __call__(self, t):
        """Doublet command at ``t``, rad/s."""
        ph = self._phase(t)
        if ph is None or ph[1] < 0.0:
            return 0.0
        a = self._sign(ph[0]) * self.amplitude
        return a if ph[1] < self.half_period_s else -a

    def edges(self):
        """``[(t, change), ...]``: every rated step (two per doublet), s and rad/s."""
        out = []
        if self.amplitude == 0.0:
            return out
        for i in range(self.count):
            t0, a = self.start_s + i * self.period_s, self._sign(i) * self.amplitude
            out += [(t0, a), (t0 + self.half_period_s, -2.0 * a)]
        return out


@dataclass(frozen=True)
class AutopilotGains:
    """Outer-loop gains and limits (module docstring; SI)."""

    altitude_gain: float = 0.1          #: k_h, 1/s
    flight_path_gain: float = 0.6       #: k_gamma, 1/s
    flight_path_damping: float = 0.5    #: k_d, s
    gamma_rate_filter_s: float = 0.2    #: s
    climb_rate_correction_limit: float = 10.0       #: c_max, m/s
    flight_path_limit: float = math.radians(30.0)   #: gamma_max, rad
    pitch_rate_limit: float = math.radians(5.0)     #: q_max, rad/s
    mach_kp: float = 15.0               #: throttle per Mach
    mach_ki: float = 1.0                #: throttle per (Mach s)
    energy_feedforward: float = 1.4     #: k_e, throttle per unit (climb angle + accel / g)
    throttle_min: float = 0.0
    throttle_max: float = 1.0
    hold_fade_s: float = 1.0            #: s

    def __post_init__(self):
        for name in ("altitude_gain", "flight_path_gain", "flight_path_damping", "mach_kp",
                     "mach_ki", "energy_feedforward", "hold_fade_s"):
            _finite(name, getattr(self, name), nonnegative=True)
        for name in ("flight_path_limit", "pitch_rate_limit", "gamma_rate_filter_s",
                     "climb_rate_correction_limit"):
            _finite(name, getattr(self, name), positive=True)
        if self.flight_path_limit >= math.pi / 2:
            raise ValueError(f"flight_path_limit must be < pi/2 rad, got "
                             f"{self.flight_path_limit!r}")
        lo, hi = _finite("throttle_min", self.throttle_min), _finite("throttle_max",
                                                                      self.throttle_max)
        if not 0.0 <= lo < hi <= 1.0:
            raise ValueError(f"need 0 <= throttle_min < throttle_max <= 1, got {lo!r}, {hi!r}")


@dataclass(frozen=True)
class AutopilotOutput:
    """Commands and loop signals of one sample (SI)."""

    t_profile: float          #: s since engagement
    pitch_rate_cmd: float     #: rad/s, to the inner loop
    throttle: float           #: 0..1, to the engine
    mach_ref: float
    altitude_ref_m: float
    mach_error: float         #: M_ref - M
    altitude_error_m: float   #: h_ref - h
    gamma_cmd: float          #: rad
    gamma: float              #: rad
    gamma_rate: float         #: rad/s, filtered
    q_outer: float            #: rad/s, flight-path loop output (before hold/doublet)
    excitation: float         #: rad/s, superimposed doublet
    holding: bool             #: flight-path loop faded out (doublet or its lead)
    outer_weight: float       #: 0..1, weight of q_outer in the command (fades)
    pitch_limited: bool       #: q_outer at +-pitch_rate_limit
    throttle_limited: bool    #: throttle at a limit


class Autopilot:
    """The outer loop (module docstring): call :meth:`step` once per measurement.

    Parameters
    ----------
    profile : ClimbProfile
    gains : AutopilotGains
    excitation : DoubletTrain or None
    throttle_initial : float
        Throttle assumed at engagement when the measured one is NaN (no engine data).
    start_from_measurement : bool
        Replace the profile's start point by the (Mach, altitude) measured at engagement.

    Times in ``profile`` and ``excitation`` count from the first :meth:`step` (engagement).
    """

    def __init__(self, profile, gains=None, excitation=None, throttle_initial=0.5,
                 start_from_measurement=False):
        self.profile = profile
        self.start_from_measurement = bool(start_from_measurement)
        self.gains = gains or AutopilotGains()
        self.excitation = excitation or DoubletTrain(amplitude=0.0)
        if self.excitation.amplitude != 0.0 and self.excitation.lead_s < self.gains.hold_fade_s:
            raise ValueError(f"doublet lead_s={self.excitation.lead_s!r} must be >= "
                             f"hold_fade_s={self.gains.hold_fade_s!r} (the flight-path loop "
                             f"must be faded out before the first step)")
        self.throttle_initial = _finite("throttle_initial", throttle_initial)
        self.t_engage = None
        self._t_prev = None
        self._u0 = 0.0
        self._integral = 0.0
        self._weight = 1.0
        self._gamma_rate = FilteredRate(self.gains.gamma_rate_filter_s)

    def _speed_terms(self, tau, mach, vt):
        m_ref, _, mdot_ref, hdot_ref = self.profile.reference(tau)
        ff = self.gains.energy_feedforward * (hdot_ref + vt * vt * mdot_ref / (G0 * mach)) / vt
        return m_ref - mach, ff

    def step(self, t, mach, altitude_m, vt_mps, alpha_rad, theta_rad, throttle=math.nan):
        """Commands for the measurement taken at ``t`` [s].

        Parameters
        ----------
        t : float
            Measurement time, s (non-decreasing).
        mach, altitude_m, vt_mps, alpha_rad, theta_rad : float
            Mach, m, m/s, rad, rad.
        throttle : float
            Applied throttle (used once, for a bumpless engagement).

        Returns
        -------
        AutopilotOutput

        Raises
        ------
        ValueError
            A non-finite measurement, ``mach``/``vt_mps`` not > 0, or time going back.
        """
        vals = {"t": t, "mach": mach, "altitude_m": altitude_m, "vt_mps": vt_mps,
                "alpha_rad": alpha_rad, "theta_rad": theta_rad}
        for name, v in vals.items():
            _finite(name, v, positive=name in ("mach", "vt_mps"))
        g = self.gains
        t = float(t)
        if self.t_engage is None:
            self.t_engage = self._t_prev = t
            if self.start_from_measurement:
                self.profile = replace(self.profile, mach0=float(mach),
                                       altitude0_m=float(altitude_m))
            e0, ff0 = self._speed_terms(0.0, mach, vt_mps)
            u_meas = float(throttle) if math.isfinite(throttle) else self.throttle_initial
            self._u0 = u_meas - ff0 - g.mach_kp * e0
        if t < self._t_prev:
            raise ValueError(f"time went back: t={t!r} after {self._t_prev!r}")
        dt, self._t_prev = t - self._t_prev, t
        tau = t - self.t_engage
        m_ref, h_ref, _, hdot_ref = self.profile.reference(tau)

        # flight path -> pitch rate
        c = g.climb_rate_correction_limit
        hdot_cmd = hdot_ref + min(max(g.altitude_gain * (h_ref - altitude_m), -c), c)
        smax = math.sin(g.flight_path_limit)
        gamma_cmd = math.asin(min(max(hdot_cmd / vt_mps, -smax), smax))
        gamma = theta_rad - alpha_rad
        gamma_rate = self._gamma_rate.update(t, gamma)
        q_ff = self.profile.vertical_acceleration(tau) / (vt_mps * math.cos(gamma_cmd))
        q_raw = q_ff + g.flight_path_gain * (gamma_cmd - gamma) - g.flight_path_damping * gamma_rate
        q_outer = min(max(q_raw, -g.pitch_rate_limit), g.pitch_rate_limit)
        holding = self.excitation.holding(tau)
        target = 0.0 if holding else 1.0
        step = math.inf if g.hold_fade_s == 0 else dt / g.hold_fade_s
        self._weight = target if abs(target - self._weight) <= step else \
            self._weight + math.copysign(step, target - self._weight)
        q_base = self._weight * q_outer + (1.0 - self._weight) * q_ff
        exc = self.excitation(tau)

        # speed -> throttle
        e, ff = self._speed_terms(tau, mach, vt_mps)
        u_free = self._u0 + ff + g.mach_kp * e + self._integral
        if not ((u_free >= g.throttle_max and e > 0) or (u_free <= g.throttle_min and e < 0)):
            self._integral += g.mach_ki * e * dt
        u = self._u0 + ff + g.mach_kp * e + self._integral
        u_sat = min(max(u, g.throttle_min), g.throttle_max)
        return AutopilotOutput(t_profile=tau, pitch_rate_cmd=q_base + exc, throttle=u_sat,
                               mach_ref=m_ref, altitude_ref_m=h_ref, mach_error=e,
                               altitude_error_m=h_ref - altitude_m, gamma_cmd=gamma_cmd,
                               gamma=gamma, gamma_rate=gamma_rate,
                               q_outer=q_outer, excitation=exc, holding=holding,
                               outer_weight=self._weight,
                               pitch_limited=q_outer != q_raw, throttle_limited=u_sat != u)
