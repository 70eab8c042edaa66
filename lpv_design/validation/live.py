"""ROS-free core of the live validator: sliding window -> readiness checks -> verdict.

``lpv_ros/validator_node.py`` is a thin shell over :class:`LiveValidator`:
it collects the flight topics into :class:`SampleWindow` and hands a snapshot
to :meth:`LiveValidator.evaluate` on a worker thread.

Readiness (all parameters of :class:`LiveConfig`): the window holds
``window_s`` of samples, the flight condition is steady (largest deviation
of Mach / altitude from their window means within ``mach_tol`` /
``altitude_tol``), and the excitation is rich enough (RMS of the input
deviation at least ``min_input_rms`` and at least ``min_frequencies``
excited bins). Verdict levels: ``OK`` (gamma_max <= warn_level), ``WARN``
(warn_level < gamma_max <= 1 + tol: consistent, but close to the bound),
``ERROR`` (invalidated), ``STALE`` (not evaluated: the reason says why).
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from lpv_design.errors import LPVError
from lpv_design.validation import frequency as F

LEVELS = ("OK", "WARN", "ERROR", "STALE")


@dataclass(frozen=True)
class LiveConfig:
    """Live validation settings (SI).

    Attributes
    ----------
    window_s : float
        Sliding-window length [s] (whole excitation periods are used).
    dt : float
        Sample time [s].
    period_s : float
        Excitation period [s]; 0 = detect from the input.
    n_transient : int
        Leading periods of the window discarded.
    mach_tol, altitude_tol : float
        Steadiness tolerances (Mach [1], altitude [m]).
    min_input_rms : float
        Smallest RMS of the input deviation [rad] accepted as excitation.
    min_frequencies : int
        Smallest number of excited bins.
    rel_excitation : float
        A bin is excited when its input coefficient exceeds this fraction of
        the largest one (closed loop: the fed-back noise spreads the input).
    delta_bound, noise_gain, alpha : float
        Weights when no weights file is given (see ``lpv-design validate``).
    structure : {"full", "structured"}
    warn_level : float
        ``gamma_max`` above this (and <= 1 + tol) gives WARN.
    tol : float
        Invalidated iff ``gamma_max > 1 + tol``.
    """

    window_s: float = 30.0
    dt: float = 0.01
    period_s: float = 5.0
    n_transient: int = 1
    mach_tol: float = 0.01
    altitude_tol: float = 30.0
    min_input_rms: float = 1e-4
    min_frequencies: int = 5
    rel_excitation: float = 0.01
    delta_bound: float = 1.0
    noise_gain: float = 1.0
    alpha: float = 1e-3
    structure: str = "full"
    warn_level: float = 0.9
    tol: float = 1e-3

    def __post_init__(self):
        for name in ("window_s", "dt"):
            v = getattr(self, name)
            if not (v > 0 and math.isfinite(v)):
                raise LPVError(f"{name}={v!r} must be positive")
        if self.period_s < 0 or (self.period_s and self.window_s < 2 * self.period_s):
            raise LPVError(f"window_s={self.window_s} must hold at least 2 periods of "
                           f"period_s={self.period_s}")
        if self.structure not in ("full", "structured"):
            raise LPVError(f"structure={self.structure!r} must be 'full' or 'structured'")
        if not 0 < self.warn_level <= 1:
            raise LPVError(f"warn_level={self.warn_level} must be in (0, 1]")


@dataclass(frozen=True)
class Verdict:
    """Outcome of one evaluation (or why there was none)."""

    level: str
    message: str
    gamma_max: float = float("nan")
    invalidated: bool = False
    n_frequencies: int = 0
    schedule: dict = field(default_factory=dict)
    solve_time_s: float = 0.0
    window: tuple = ()          # (t, u, y, mach, altitude) arrays evaluated

    @property
    def evaluated(self):
        return self.level != "STALE"


class SampleWindow:
    """Thread-safe bounded history of paired samples ``(u, y, mach, altitude)``.

    Samples are paired by arrival order (lockstep: one command per
    measurement): the k-th command pairs with the k-th pitch-rate sample,
    Mach/altitude with the same index; sample k is at ``t = k dt``.
    """

    ROLES = ("elevator_cmd", "pitch_rate", "mach", "altitude")

    def __init__(self, maxlen):
        self._q = {r: deque(maxlen=int(maxlen) + 16) for r in self.ROLES}
        self._count = {r: 0 for r in self.ROLES}
        self._lock = threading.Lock()
        self.maxlen = int(maxlen)

    def add(self, role, value):
        with self._lock:
            self._q[role].append(float(value))
            self._count[role] += 1

    def counts(self):
        with self._lock:
            return dict(self._count)

    def snapshot(self, dt):
        """Arrays of the last ``maxlen`` complete samples (index-aligned), or None."""
        with self._lock:
            n = min(self._count.values())
            if n <= 0:
                return None
            out = {}
            for r in self.ROLES:
                q = self._q[r]
                drop = self._count[r] - n            # newest samples not yet paired
                vals = list(q)[:len(q) - drop] if drop else list(q)
                out[r] = np.asarray(vals[-self.maxlen:], float)
            m = min(v.size for v in out.values())
            out = {r: v[-m:] for r, v in out.items()}
            out["t"] = dt * (n - m + np.arange(m))
            return out


class LiveValidator:
    """Evaluate windows of flight data against a model file (see module docstring).

    Parameters
    ----------
    model_lft : LFTSystem
        Plant with uncertainty blocks; scheduling blocks (``mach``,
        ``altitude``) frozen at each window's means.
    config : LiveConfig
    weights : WeightsFile, optional
    output : str, optional
        Model output to compare with the pitch rate (if it has several).
    """

    def __init__(self, model_lft, config, weights=None, output=None):
        self.model = model_lft if (model_lft.noutputs == 1 or output is None) \
            else model_lft.select(outputs=[output])
        if self.model.noutputs != 1 or self.model.ninputs != 1:
            raise LPVError(f"model must have one input and one output, has "
                           f"{self.model.ninputs}/{self.model.noutputs}")
        if not self.model.uncertainty_blocks:
            raise LPVError("model has no uncertainty blocks")
        self.config = config
        self.weights = weights

    def readiness(self, w):
        """(ready, reason) for a snapshot dict from :meth:`SampleWindow.snapshot`."""
        c = self.config
        need = int(round(c.window_s / c.dt))
        if w is None or w["t"].size < need:
            have = 0 if w is None else w["t"].size
            return False, f"window filling: {have}/{need} samples"
        for role, tol in (("mach", c.mach_tol), ("altitude", c.altitude_tol)):
            v = w[role]
            dev = float(np.max(np.abs(v - v.mean())))
            if dev > tol:
                return False, f"flight condition not steady: {role} deviates {dev:.4g} from " \
                              f"its mean (tolerance {tol:g})"
        rms = float(np.std(w["elevator_cmd"]))
        if rms < c.min_input_rms:
            return False, f"excitation too weak: input RMS {rms:.3g} rad < {c.min_input_rms:g}"
        return True, "ready"

    def evaluate(self, w):
        """Verdict for one snapshot (never raises for data problems: STALE with the reason)."""
        from lpv_design.errors import DataError

        ok, reason = self.readiness(w)
        if not ok:
            return Verdict("STALE", reason)
        c = self.config
        t0 = time.perf_counter()
        try:
            u, y = w["elevator_cmd"], w["pitch_rate"]
            if c.period_s > 0:
                N = int(round(c.period_s / c.dt))
            else:
                from lpv_design.validation.offline import detect_period
                N = detect_period(u)
            P = u.size // N
            u, y = u[-P * N:], y[-P * N:]
            fd = F.frequency_data(u, y, c.dt, N, n_transient=c.n_transient,
                                  rel_threshold=c.rel_excitation)
            if fd.omega.size < c.min_frequencies:
                return Verdict("STALE", f"excitation too narrow: {fd.omega.size} bins < "
                                        f"{c.min_frequencies}")
            sched = {b.name: float(np.mean(w[b.name])) for b in self.model.scheduling_blocks}
            fm = F.frozen_model(self.model, sched)
            if self.weights is not None:
                wd, wn = self.weights.delta_weight(fd.omega), self.weights.noise_bound(fd)
            else:
                cov = F.noise_coverage(fd.omega.size, c.alpha, 1)
                wd = c.delta_bound
                wn = c.noise_gain * cov * F.smooth_sigma(F.noise_sigma(fm, fd))
            res = F.validate(fm, fd, wdelta=wd, wnoise=wn, structure=c.structure, tol=c.tol)
        except (DataError, LPVError, ValueError, np.linalg.LinAlgError) as exc:
            return Verdict("STALE", f"evaluation failed: {exc}")
        g = float(res.gamma_max)
        if res.invalidated:
            level, msg = "ERROR", f"model invalidated: gamma_max {g:.4g} > 1"
        elif g > c.warn_level:
            level, msg = "WARN", f"consistent but near the bound: gamma_max {g:.4g}"
        else:
            level, msg = "OK", f"consistent: gamma_max {g:.4g}"
        worst = float(fd.omega[int(np.argmax(res.gamma))])
        return Verdict(level, msg + f" at {worst:.3g} rad/s", g, bool(res.invalidated),
                       int(fd.omega.size), sched, time.perf_counter() - t0,
                       (w["t"], w["elevator_cmd"], w["pitch_rate"], w["mach"], w["altitude"]))
