"""Offline validation of recorded runs: bag/CSV -> frozen model + frequency data -> verdict.

Shared by ``lpv-design validate``, ``lpv-design weights`` and the demo. The
scheduling blocks of the model are frozen at the run's *mean* scheduling
values (e.g. mean Mach and altitude), after checking that the flight
condition was steady (largest deviation from the mean within tolerances).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from lpv_design.errors import DataError
from lpv_design.validation import data as D, frequency as F
from lpv_design.validation.data import read_excitation

#: default steadiness tolerances per scheduling role (physical units)
STEADY_TOL = {"mach": 0.01, "altitude": 30.0}
#: relative line threshold when the excited lines are detected from the command (no
#: recorded excitation): in closed loop the command also carries periodic components the
#: pilot does not excite (actuator rate-limit distortion measured at 15 % of the largest
#: line, drift leakage 2-8 %); the excitation message avoids the guess
DETECT_REL = 0.05


@dataclass(frozen=True)
class Run:
    """One recorded run prepared for the frequency-domain test.

    Attributes
    ----------
    fd : FrequencyData
    schedule, spread : dict
        Mean and largest deviation from the mean of each scheduling role.
    source : str
    notes : tuple of str
    excitation : dict
        ``source`` (``bag``, ``--period`` or ``detected``), ``period_s``,
        ``lines`` and, from the bag, the recorded description.
    condition : dict
        Per checked flight-condition role: ``mean``, ``min``, ``max`` and,
        against a stated operating point, ``point`` and ``tolerance``.
    """

    fd: F.FrequencyData
    schedule: dict
    spread: dict
    source: str
    notes: tuple
    excitation: dict = field(default_factory=dict)
    condition: dict = field(default_factory=dict)


def lag_correlation(u, max_lag):
    """Normalised correlation ``corr(u[:-L], u[L:])`` for ``L = 0..max_lag`` (mean removed)."""
    u = np.asarray(u, float)
    u = u - u.mean()
    n = u.size
    nfft = 1 << int(np.ceil(np.log2(2 * n)))
    f = np.fft.rfft(u, nfft)
    num = np.fft.irfft(np.abs(f) ** 2, nfft)[:max_lag + 1]
    c2 = np.concatenate([[0.0], np.cumsum(u ** 2)])
    L = np.arange(max_lag + 1)
    head = c2[n - L]                  # sum of u[:n-L]^2
    tail = c2[n] - c2[L]              # sum of u[L:]^2
    den = np.sqrt(head * tail)
    return np.where(den > 0, num / np.where(den > 0, den, 1.0), 0.0)


def detect_period(u, dt=1.0, min_period=20, threshold=0.9, rel_tol=0.01):
    """Excitation period [samples] of a periodic input from its autocorrelation.

    The normalised correlation ``r(L)`` between ``u[:-L]`` and ``u[L:]`` is
    computed for every lag up to half the record; ``L* = argmax r``. The
    period is the smallest local maximum ``L >= min_period`` with
    ``r(L) >= r(L*) - rel_tol`` (the fundamental, not a multiple of it),
    accepted when its correlation is at least ``threshold``. In closed loop
    the fed-back, non-periodic part of the command lowers every ``r(L)``
    alike (measured 0.986 on the demo's flight), so the threshold is on the
    correlation itself, not on a fixed closeness to 1.

    Parameters
    ----------
    u : ndarray
    dt : float
        Sample time [s], for the messages.

    Raises
    ------
    DataError
        When no lag reaches ``threshold``; the message lists the best
        candidate lags and their correlations.
    """
    u = np.asarray(u, float)
    n = u.size
    max_lag = n // 2
    if max_lag < min_period + 1:
        raise DataError(f"record of {n} samples too short to detect a period of at least "
                        f"{min_period} samples (need two periods)")
    r = lag_correlation(u, max_lag)
    L = np.arange(min_period, max_lag)
    peaks = L[(r[L] >= r[L - 1]) & (r[L] >= r[L + 1])]
    if peaks.size == 0:
        peaks = L[[int(np.argmax(r[L]))]]
    best = peaks[np.argsort(r[peaks])[::-1]]
    top = float(r[best[0]])

    def show(k):
        return f"{r[k]:.3f} at lag {k} ({k * dt:g} s)"

    if top < threshold:
        listed = ", ".join(show(k) for k in best[:3])
        raise DataError(f"cannot detect a periodic excitation in the input: best correlations "
                        f"{listed}; a period needs >= {threshold:g}. Pass the multisine period "
                        f"explicitly (--period SECONDS) or record the excitation with the "
                        f"flight")
    return int(peaks[r[peaks] >= top - rel_tol].min())


def _excitation_window(path, fl, u, period_s, notes):
    """Period [samples], excited bins (or None) and the sample range of the excitation."""
    n = fl.n
    if period_s is not None:
        N = int(round(period_s / fl.dt))
        if N < 4 or abs(N * fl.dt - period_s) > 1e-6 * period_s:
            raise DataError(f"--period {period_s} s is not a whole number of samples of "
                            f"{fl.dt:g} s")
        notes.append(f"excitation period {period_s:g} s given (--period); excited lines "
                     f"detected from the input (significant and above {DETECT_REL:g} of the "
                     f"largest: may include periodic components the pilot did not excite)")
        return N, None, (0, n), {"source": "--period", "period_s": N * fl.dt}
    rec = read_excitation(path)
    if rec is None:
        N = detect_period(u, fl.dt)
        notes.append(f"no excitation recorded in the data: period detected from the input "
                     f"autocorrelation: {N} samples ({N * fl.dt:g} s); excited lines detected "
                     f"(significant and above {DETECT_REL:g} of the largest: may include "
                     f"periodic components the pilot did not excite)")
        return N, None, (0, n), {"source": "detected", "period_s": N * fl.dt}
    exc, stamp = rec
    N, bins = exc.lines(fl.dt)
    t_start = (stamp - fl.t_origin_ns) * 1e-9
    i0 = int(np.searchsorted(fl.t, t_start - 0.5 * fl.dt))
    i1 = int(np.searchsorted(fl.t, t_start + exc.width_s - 0.5 * fl.dt))
    if i1 - i0 < 2 * N:
        raise DataError(f"{path}: the recorded excitation is active on {(i1 - i0) * fl.dt:g} s "
                        f"of the data (from t = {t_start:g} s); need two periods of "
                        f"{exc.period_s:g} s")
    notes.append(f"excitation from the recording ({exc.signal}): multisine, period "
                 f"{exc.period_s:g} s, {bins.size} lines {min(exc.frequencies_hz):g}.."
                 f"{max(exc.frequencies_hz):g} Hz, amplitude {exc.amplitude:g}; only these "
                 f"lines are used, samples {i0}..{i1} (excitation active)")
    return N, bins, (i0, i1), {"source": "bag", "period_s": exc.period_s,
                               "recorded": exc.to_dict()}


def _check_condition(path, fl, roles, point, tol, allow, notes):
    """Flight condition against the model's operating point (every sample within tolerance)."""
    cond, inside = {}, True
    for role in roles:
        v = fl[role]
        c = {"mean": float(v.mean()), "min": float(v.min()), "max": float(v.max())}
        if point is not None:
            c.update(point=float(point[role]), tolerance=float(tol[role]))
            dev = float(np.max(np.abs(v - point[role])))
            if dev > tol[role]:
                inside = False
                msg = (f"{path}: flight condition outside the model's operating point: {role} "
                       f"ranges {c['min']:.6g}..{c['max']:.6g} (mean {c['mean']:.6g}), the model "
                       f"is frozen at {point[role]:.6g} +- {tol[role]:g}")
                if not allow:
                    raise DataError(msg + "; freeze the model at the flight's condition, use "
                                          "a scheduled model, or --allow-unsteady")
                notes.append(msg + " (accepted: --allow-unsteady)")
        cond[role] = c
    if point is not None and inside:
        notes.append("flight condition within the model's operating point: " + ", ".join(
            f"{r} mean {cond[r]['mean']:.6g} (point {point[r]:g} +- {tol[r]:g})" for r in roles))
    return cond


def load_run(path, model_lft, topics=None, input_role="elevator_cmd", output_role="pitch_rate",
             period_s=None, n_transient=1, resample=None, steady_tol=None,
             allow_unsteady=False, operating_point=None, detrend=True):
    """Read one run and turn it into frequency data at the frozen mean schedule.

    Parameters
    ----------
    path : str or Path
        rosbag2 directory or CSV file.
    model_lft : LFTSystem
        Its scheduling block names are data roles (e.g. ``mach``, ``altitude``).
    topics : dict role -> topic, optional
        Defaults: :data:`lpv_design.validation.data.DEFAULT_TOPICS`.
    period_s : float, optional
        Multisine period [s] (excited lines then detected from the input).
        ``None``: the excitation recorded in the bag (period, lines and the
        active window), or else detected from the input.
    n_transient : int
        Leading periods discarded.
    resample : float, optional
        Explicit resampling step [s] (see :func:`lpv_design.validation.data.align`).
    steady_tol : dict role -> tolerance, optional
        Largest allowed ``|value - mean|`` per scheduling role (scheduled
        models), or ``|value - point|`` around the operating point.
    operating_point : dict role -> value, optional
        A frozen model's flight condition: every sample must lie within
        ``steady_tol`` of it.
    detrend : bool
        Remove a linear drift (see :func:`lpv_design.validation.frequency.frequency_data`).

    Returns
    -------
    Run
    """
    topics = dict(D.DEFAULT_TOPICS if topics is None else topics)
    sched = [b.name for b in model_lft.scheduling_blocks]
    point_roles = [r for r in (operating_point or {}) if r not in sched]
    roles = [input_role, output_role] + sched + point_roles
    missing = [r for r in roles if r not in topics]
    if missing:
        raise DataError(f"no topic given for role(s) {missing}; pass --topics ROLE=TOPIC "
                        f"(model scheduling blocks: {sched}, operating point: {point_roles})")
    fl = D.load(path, {r: topics[r] for r in roles}, resample=resample)
    notes = list(fl.notes)
    N, bins, (i0, i1), exc = _excitation_window(path, fl, fl[input_role], period_s, notes)
    if (i0, i1) != (0, fl.n):
        fl = D.FlightData(fl.t[i0:i1], fl.dt, {r: v[i0:i1] for r, v in fl.values.items()},
                          fl.source, fl.notes, fl.t_origin_ns)
    tol = dict(STEADY_TOL)
    tol.update(steady_tol or {})
    schedule, spread = {}, {}
    for b in model_lft.scheduling_blocks:
        v = fl[b.name]
        schedule[b.name] = float(np.mean(v))
        spread[b.name] = float(np.max(np.abs(v - v.mean())))
        limit = tol.get(b.name)
        if limit is None:
            raise DataError(f"no steadiness tolerance for scheduling role {b.name!r}")
        if spread[b.name] > limit:
            msg = (f"{path}: flight condition not steady: {b.name} deviates up to "
                   f"{spread[b.name]:.4g} {b.units} from its mean {schedule[b.name]:.6g} "
                   f"(tolerance {limit:g})")
            if not allow_unsteady:
                raise DataError(msg + "; use the time-domain test or --allow-unsteady")
            notes.append(msg + " (accepted: --allow-unsteady)")
    cond = {}
    if point_roles:
        lack = [r for r in point_roles if r not in tol]
        if lack:
            raise DataError(f"no tolerance for operating-point role(s) {lack}")
        cond = _check_condition(path, fl, point_roles, operating_point, tol, allow_unsteady,
                                notes)
    elif not sched:
        notes.append("the model states no operating point (validation.operating_point): the "
                     "flight condition is not checked against it")
    u, y = fl[input_role], fl[output_role]
    fd = F.frequency_data(u, y, fl.dt, N, n_transient=n_transient, bins=bins, detrend=detrend,
                          rel_threshold=DETECT_REL)
    notes.extend(fd.notes)
    if schedule:
        notes.append("scheduling frozen at the run means: " +
                     ", ".join(f"{k}={v:.6g}" for k, v in schedule.items()))
    exc["lines"] = int(fd.omega.size)
    return Run(fd, schedule, spread, str(path), tuple(notes), exc, cond)


def frozen_for_run(model_lft, run, output=None):
    """Frozen model at the run's mean schedule, restricted to one physical output."""
    lft = model_lft
    if lft.ninputs != 1:
        raise DataError(f"model has {lft.ninputs} physical inputs; validation uses one "
                        f"(the elevator command)")
    if lft.noutputs != 1:
        names = [s.name for s in lft.outputs]
        if output is None:
            raise DataError(f"model has outputs {names}; choose one with --output")
        lft = lft.select(outputs=[output])
    if not lft.uncertainty_blocks:
        raise DataError("model has no uncertainty blocks; validation needs Delta channels "
                        "(add a block with 'bound: 0' to test the nominal model alone)")
    return F.frozen_model(lft, run.schedule)
