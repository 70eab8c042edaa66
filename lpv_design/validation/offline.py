"""Offline validation of recorded runs: bag/CSV -> frozen model + frequency data -> verdict.

Shared by ``lpv-design validate``, ``lpv-design weights`` and the demo. The
scheduling blocks of the model are frozen at the run's *mean* scheduling
values (e.g. mean Mach and altitude), after checking that the flight
condition was steady (largest deviation from the mean within tolerances).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lpv_design.errors import DataError
from lpv_design.validation import data as D
from lpv_design.validation import frequency as F

#: default steadiness tolerances per scheduling role (physical units)
STEADY_TOL = {"mach": 0.01, "altitude": 30.0}


@dataclass(frozen=True)
class Run:
    """One recorded run prepared for the frequency-domain test."""

    fd: F.FrequencyData
    schedule: dict
    spread: dict
    source: str
    notes: tuple


def detect_period(u, min_period=20, threshold=0.995):
    """Excitation period [samples] of a periodic input from its autocorrelation.

    Returns the smallest lag ``L >= min_period`` at which the normalised
    correlation between ``u[:-L]`` and ``u[L:]`` exceeds ``threshold``.

    Raises
    ------
    DataError
        When no lag up to half the record qualifies.
    """
    u = np.asarray(u, float)
    u = u - u.mean()
    n = u.size
    best = (0.0, None)
    for L in range(int(min_period), n // 2 + 1):
        a, b = u[:-L], u[L:]
        den = np.sqrt(np.dot(a, a) * np.dot(b, b))
        c = np.dot(a, b) / den if den > 0 else 0.0
        if c > best[0]:
            best = (c, L)
        if c > threshold:
            # refine: the local maximum just after the threshold crossing
            while L + 1 <= n // 2:
                a2, b2 = u[:-(L + 1)], u[L + 1:]
                c2 = np.dot(a2, b2) / np.sqrt(np.dot(a2, a2) * np.dot(b2, b2))
                if c2 <= c:
                    break
                L, c = L + 1, c2
            return L
    raise DataError(f"cannot detect a periodic excitation in the input (best correlation "
                    f"{best[0]:.3f} at lag {best[1]}); pass the multisine period explicitly "
                    f"(--period SECONDS)")


def load_run(path, model_lft, topics=None, input_role="elevator_cmd", output_role="pitch_rate",
             period_s=None, n_transient=1, resample=None, steady_tol=None,
             allow_unsteady=False):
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
        Multisine period [s]; detected from the input when ``None``.
    n_transient : int
        Leading periods discarded.
    resample : float, optional
        Explicit resampling step [s] (see :func:`lpv_design.validation.data.align`).
    steady_tol : dict role -> tolerance, optional
        Largest allowed ``|value - mean|`` per scheduling role.

    Returns
    -------
    Run
    """
    topics = dict(D.DEFAULT_TOPICS if topics is None else topics)
    roles = [input_role, output_role] + [b.name for b in model_lft.scheduling_blocks]
    missing = [r for r in roles if r not in topics]
    if missing:
        raise DataError(f"no topic given for role(s) {missing}; pass --topics ROLE=TOPIC "
                        f"(model scheduling blocks: {[b.name for b in model_lft.scheduling_blocks]})")
    fl = D.load(path, {r: topics[r] for r in roles}, resample=resample)
    tol = dict(STEADY_TOL)
    tol.update(steady_tol or {})
    schedule, spread, notes = {}, {}, list(fl.notes)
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
    u, y = fl[input_role], fl[output_role]
    if period_s is None:
        N = detect_period(u)
        notes.append(f"excitation period detected: {N} samples ({N * fl.dt:g} s)")
    else:
        N = int(round(period_s / fl.dt))
        if abs(N * fl.dt - period_s) > 1e-6 * period_s:
            raise DataError(f"--period {period_s} s is not a whole number of samples of "
                            f"{fl.dt:g} s")
    fd = F.frequency_data(u, y, fl.dt, N, n_transient=n_transient)
    notes.extend(fd.notes)
    notes.append("scheduling frozen at the run means: " +
                 ", ".join(f"{k}={v:.6g}" for k, v in schedule.items()))
    return Run(fd, schedule, spread, str(path), tuple(notes))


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
                        "(use --delta-bound 0 semantics by adding a block, or a plant model)")
    return F.frozen_model(lft, run.schedule)
