"""ROS-free core of the live validator: sliding window -> readiness checks -> verdict.

``lpv_ros/validator_node.py`` is a thin shell over :class:`LiveValidator`:
it collects the flight topics into :class:`SampleWindow` and hands a snapshot
to :meth:`LiveValidator.evaluate` on a worker thread.

The hypothesis is the model file's (:mod:`lpv_design.validation.hypothesis`):
its blocks' uncertainty bounds (or a weights file), the sensor noise spec or
the model-free noise estimate, and a frozen model's operating point. A
model file without an uncertainty bound is rejected when the validator is
built.

Readiness (all parameters of :class:`LiveConfig`): the window holds
``window_s`` of samples, the flight condition is steady (scheduled model:
largest deviation of Mach / altitude from their window means; frozen model
with an operating point: from that point; within ``mach_tol`` /
``altitude_tol``, by default the model file's ``operating_tolerance``), and
the excitation is rich enough (RMS of the input deviation at least
``min_input_rms`` and at least ``min_frequencies`` excited lines). The
lines are those of the pilot's excitation message when one was received,
else the significantly excited bins of the command
(:func:`lpv_design.validation.frequency.excited_bins`). Verdict levels:
``OK`` (gamma_max <= warn_level), ``WARN`` (warn_level < gamma_max <= 1 +
tol: consistent, but close to the bound), ``ERROR`` (invalidated),
``STALE`` (not evaluated: the reason says why).
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from lpv_design.errors import DataError, LPVError
from lpv_design.validation import frequency as F
from lpv_design.validation.hypothesis import hypothesis
from lpv_design.validation.offline import DETECT_REL, STEADY_TOL, detect_period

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
        Excitation period [s] when no excitation message is received;
        0 = detect from the input.
    n_transient : int
        Leading periods of the window discarded.
    mach_tol, altitude_tol : float or None
        Steadiness tolerances (Mach [1], altitude [m]); ``None``: the model
        file's ``validation.operating_tolerance``, else 0.01 / 30 m.
    min_input_rms : float
        Smallest RMS of the input deviation [rad] accepted as excitation.
    min_frequencies : int
        Smallest number of excited lines.
    noise_source : {"auto", "spec", "data"}
        See :func:`lpv_design.validation.hypothesis.hypothesis`.
    noise_gain, alpha : float
        Noise bound = gain x coverage(alpha) x noise std.
    structure : {"auto", "full", "structured"}
    warn_level : float
        ``gamma_max`` above this (and <= 1 + tol) gives WARN.
    tol : float
        Invalidated iff ``gamma_max > 1 + tol``.
    """

    window_s: float = 30.0
    dt: float = 0.01
    period_s: float = 5.0
    n_transient: int = 1
    mach_tol: float | None = None
    altitude_tol: float | None = None
    min_input_rms: float = 1e-4
    min_frequencies: int = 5
    noise_source: str = "auto"
    noise_gain: float = 1.0
    alpha: float = 1e-3
    structure: str = "auto"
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
        if self.structure not in ("auto", "full", "structured"):
            raise LPVError(f"structure={self.structure!r} must be 'auto', 'full' or "
                           f"'structured'")
        if not 0 < self.warn_level <= 1:
            raise LPVError(f"warn_level={self.warn_level} must be in (0, 1]")
        for name in ("mach_tol", "altitude_tol"):
            v = getattr(self, name)
            if v is not None and not v > 0:
                raise LPVError(f"{name}={v!r} must be > 0 (or None: the model file's)")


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
    model_file : LFTFile
        Plant with uncertainty blocks and their bounds (or a weights file);
        scheduling blocks (``mach``, ``altitude``) frozen at each window's
        means.
    config : LiveConfig
    weights_file : str, optional
        ``lpv-weights/1`` file (uncertainty weight and noise spec).
    output : str, optional
        Model output to compare with the pitch rate (if it has several).

    Raises
    ------
    LPVError
        No uncertainty bound (see :func:`lpv_design.validation.hypothesis.hypothesis`),
        or not a one-input one-output model with uncertainty blocks.
    """

    def __init__(self, model_file, config, weights_file=None, output=None):
        lft = model_file.lft
        self.model = lft if (lft.noutputs == 1 or output is None) else lft.select(outputs=[output])
        if self.model.noutputs != 1 or self.model.ninputs != 1:
            raise LPVError(f"model must have one input and one output, has "
                           f"{self.model.ninputs}/{self.model.noutputs}")
        if not self.model.uncertainty_blocks:
            raise LPVError("model has no uncertainty blocks")
        self.config = config
        self.hypothesis = hypothesis(model_file, weights_file, None, config.noise_source,
                                     config.noise_gain, config.alpha)
        tol = dict(STEADY_TOL)
        tol.update(self.hypothesis.operating_tolerance or {})
        for role, v in (("mach", config.mach_tol), ("altitude", config.altitude_tol)):
            if v is not None:
                tol[role] = v
        self.tolerance = tol

    def readiness(self, w):
        """(ready, reason) for a snapshot dict from :meth:`SampleWindow.snapshot`."""
        c = self.config
        need = int(round(c.window_s / c.dt))
        if w is None or w["t"].size < need:
            have = 0 if w is None else w["t"].size
            return False, f"window filling: {have}/{need} samples"
        point = self.hypothesis.operating_point or {}
        for role in ("mach", "altitude"):
            v, tol = w[role], self.tolerance[role]
            if role in point:
                dev = float(np.max(np.abs(v - point[role])))
                if dev > tol:
                    return False, (f"flight condition off the model's operating point: {role} "
                                   f"deviates {dev:.4g} from {point[role]:g} (tolerance {tol:g})")
            else:
                dev = float(np.max(np.abs(v - v.mean())))
                if dev > tol:
                    return False, f"flight condition not steady: {role} deviates {dev:.4g} " \
                                  f"from its mean (tolerance {tol:g})"
        rms = float(np.std(w["elevator_cmd"]))
        if rms < c.min_input_rms:
            return False, f"excitation too weak: input RMS {rms:.3g} rad < {c.min_input_rms:g}"
        return True, "ready"

    def evaluate(self, w, excitation=None):
        """Verdict for one snapshot (never raises for data problems: STALE with the reason).

        Parameters
        ----------
        w : dict
            From :meth:`SampleWindow.snapshot`.
        excitation : Excitation, optional
            The pilot's excitation message: its period and lines are used.
        """
        ok, reason = self.readiness(w)
        if not ok:
            return Verdict("STALE", reason)
        c = self.config
        t0 = time.perf_counter()
        try:
            u, y = w["elevator_cmd"], w["pitch_rate"]
            bins = None
            if excitation is not None:
                N, bins = excitation.lines(c.dt)
            elif c.period_s > 0:
                N = int(round(c.period_s / c.dt))
            else:
                N = detect_period(u, c.dt)
            P = u.size // N
            u, y = u[-P * N:], y[-P * N:]
            fd = F.frequency_data(u, y, c.dt, N, n_transient=c.n_transient, bins=bins,
                                  detrend=True, alpha=c.alpha, rel_threshold=DETECT_REL)
            if fd.omega.size < c.min_frequencies:
                return Verdict("STALE", f"excitation too narrow: {fd.omega.size} lines < "
                                        f"{c.min_frequencies}")
            sched = {b.name: float(np.mean(w[b.name])) for b in self.model.scheduling_blocks}
            fm = F.frozen_model(self.model, sched)
            wd = self.hypothesis.delta_weight(fd.omega, [b.name for b in fm.structure])
            wn, _ = self.hypothesis.noise_weight(fd, list(fm.outputs))
            structure = c.structure
            if structure == "auto" and self.hypothesis.structure is not None:
                structure = self.hypothesis.structure
            res = F.validate(fm, fd, wdelta=wd, wnoise=wn, structure=structure, tol=c.tol)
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
        return Verdict(level, msg + f" at {worst:.3g} rad/s ({res.method})", g,
                       bool(res.invalidated), int(fd.omega.size), sched,
                       time.perf_counter() - t0,
                       (w["t"], w["elevator_cmd"], w["pitch_rate"], w["mach"], w["altitude"]))
