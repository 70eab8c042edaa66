"""Handling-quality driven tuning of bank patches (``lpv-design bank --hq-tune``).

The pieces used by :func:`lpv_design.synthesis.bank_design.tune_patch`:

* :func:`parse_gains`, :func:`scaled_weights`: the ladder of performance-weight
  multipliers ``g`` and the weights with ``Wp -> g * Wp`` (numerator scaled).
* :func:`assigned_points`: the full-grid points each patch gets from the switching rule
  (:meth:`lpv_design.bank.ControllerBank.select`, no active patch), i.e. exactly the
  points ``lpv-design analyze --controller BANK.yaml`` rates with that patch.
* :func:`rate_hq`, :func:`hq_score`: Level 1 count and summed normalised Level 1 miss of
  a controller at those points (frozen linear closed loops,
  :func:`lpv_design.synthesis.closed_loop_hq.hq_grid`).
* :func:`candidate_key`, :func:`select_try`: the selection rules (pure functions on the
  records, so they can be tested without a design).

Normalised miss of a point: sum over its failed Level 1 checks of
``|margin| / limit`` (e.g. Δt 0.2 s over a 0.79 s limit -> 0.25). A point without
a rating (unstable loop or unrateable response) counts as not Level 1 with miss
:data:`UNRATED_MISS`.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from lpv_design.bank import ControllerBank, Patch
from lpv_design.errors import LPVError, SynthesisError
from lpv_design.synthesis.closed_loop_hq import GRID_ALT_FT, GRID_MACH, hq_grid
from lpv_design.units import FT

__all__ = ["UNRATED_MISS", "rating_grid", "parse_gains", "scaled_weights", "assigned_points", "rate_hq",
           "hq_score", "candidate_key", "select_try"]

#: miss charged to a grid point whose closed loop is unstable or cannot be rated
UNRATED_MISS = 10.0


def rating_grid(n=5):
    """Mach and altitude (ft) values of the ``n x n`` rating grid.

    ``n = 5`` is exactly the grid of ``lpv-design analyze`` (``closed_loop_hq.GRID_MACH``,
    ``GRID_ALT_FT``); ``n = 9, 13, ...`` (``(n - 1) % 4 == 0``) refine it evenly and contain
    its points exactly (every ``(n - 1) / 4``-th value), so a finer rating also judges every
    point analyze reports.

    Returns
    -------
    (tuple of float, tuple of float)
    """
    if isinstance(n, bool) or int(n) != n or n < 5 or (int(n) - 1) % 4:
        raise LPVError(f"--hq-grid must be 5, 9, 13, ... ((n - 1) divisible by 4), got {n!r}")
    n = int(n)
    step = (n - 1) // 4

    def axis(grid):
        out = []
        for k in range(4):
            out += list(np.linspace(grid[k], grid[k + 1], step + 1)[:-1])
        out.append(grid[-1])
        vals = [round(float(v), 12) for v in out]
        for k in range(5):            # the analyze grid values exactly
            vals[k * step] = float(grid[k])
        return tuple(vals)

    return axis(GRID_MACH), axis(GRID_ALT_FT)


def parse_gains(text):
    """``"1,1.5,2,3"`` -> ``(1.0, 1.5, 2.0, 3.0)``; LPVError on a bad entry.

    Each gain must be finite and > 0; the ladder is used in the given order (no sorting)
    and must not repeat a value.
    """
    parts = [p.strip() for p in str(text).split(",")]
    out = []
    for p in parts:
        try:
            v = float(p)
        except ValueError:
            raise LPVError(f"--wp-gains: expected comma-separated numbers > 0, got {text!r} "
                           f"(bad entry {p!r})") from None
        if not (math.isfinite(v) and v > 0):
            raise LPVError(f"--wp-gains: every gain must be finite and > 0, got {p!r} in "
                           f"{text!r}")
        out.append(v)
    if len(set(out)) != len(out):
        raise LPVError(f"--wp-gains: repeated gain in {text!r}")
    return tuple(out)


def scaled_weights(weights, gain):
    """The weights with the performance weight ``Wp(s)`` replaced by ``gain * Wp(s)``.

    Parameters
    ----------
    weights : lpv_design.synthesis.pitch_rate_plant.Weights
    gain : float
        > 0, finite.

    Returns
    -------
    Weights
        Same object for ``gain == 1``; otherwise a copy with the numerator of
        ``performance_weight`` multiplied by ``gain`` (poles unchanged) and ``source``
        marked ``"... (Wp x gain)"``.
    """
    g = float(gain)
    if not (math.isfinite(g) and g > 0):
        raise LPVError(f"Wp gain must be finite and > 0, got {gain!r}")
    if g == 1.0:
        return weights
    num, den = weights.performance_weight
    return dataclasses.replace(weights, performance_weight=(tuple(g * c for c in num), tuple(den)),
                               source=f"{weights.source} (Wp x {g:g})")


def assigned_points(boxes, machs, alts_ft):
    """Grid points each patch is used at (switching rule, no active patch).

    Parameters
    ----------
    boxes : dict
        Patch name -> ``{block: (lo, hi)}`` physical (:func:`bank_design.patch_boxes`).
    machs, alts_ft : sequence of float
        The grid (Mach; altitude in ft), e.g. ``closed_loop_hq.GRID_MACH`` / ``GRID_ALT_FT``.

    Returns
    -------
    dict
        Patch name -> list of ``(mach, altitude_ft)`` in the order of
        :func:`closed_loop_hq.hq_grid` (altitude outer). Patches used nowhere map to ``[]``.
    """
    patches = tuple(Patch(name=n, path="<design>", lft=None,
                          box={k: (float(v[0]), float(v[1])) for k, v in b.items()})
                    for n, b in boxes.items())
    bank = ControllerBank(patches=patches)
    out = {n: [] for n in boxes}
    for h_ft in alts_ft:
        for M in machs:
            phys = {"mach": float(M), "altitude": float(h_ft) * FT}
            i = bank.select(phys)
            if not bank.contains(i, phys):
                raise LPVError(f"grid point M {M}, h {h_ft} ft is outside every patch box "
                               f"(envelope {bank.envelope})")
            out[patches[i].name].append((float(M), float(h_ft)))
    return out


def rate_hq(model, actuator, controller, points, t_end=10.0, dt=0.002):
    """HQ of ``controller`` at ``points`` (frozen linear closed loops).

    Parameters
    ----------
    model : LFTSystem
        Full-envelope aircraft model (physical scheduling).
    actuator : (num, den)
    controller : LFTSystem
    points : list of (mach, altitude_ft)
    t_end, dt : float
        s, as ``lpv-design analyze``.

    Returns
    -------
    list of dict
        Per point ``mach``, ``altitude_m``, ``level`` (None if unrated), ``t1_s``,
        ``dq2_dq1``, ``delta_t_s`` and ``failed``: the failed Level 1 checks as
        :meth:`lpv_design.handling.Check.as_miss` dicts (``criterion``, ``bound``,
        ``value``, ``limit``, ``amount``, ``normalised``), or ``error``.
    """
    out = []
    for M, h_ft in points:
        (p,) = hq_grid(model, actuator, controller, machs=(M,), alts_ft=(h_ft,), t_end=t_end,
                       dt=dt)
        rec = {"mach": float(M), "altitude_m": float(h_ft) * FT}
        if p.assessment is None:
            rec.update(level=None, error=p.error, failed=[])
        else:
            m = p.assessment.metrics
            rec.update(level=int(p.assessment.level), t1_s=float(m.t1),
                       dq2_dq1=float(m.dq2_dq1), delta_t_s=float(m.dt),
                       failed=p.assessment.level1_misses())
        out.append(rec)
    return out


def hq_score(records):
    """``(n_level1, n_points, summed normalised miss)`` of :func:`rate_hq` records."""
    n1 = sum(1 for r in records if r.get("level") == 1)
    miss = 0.0
    for r in records:
        if r.get("level") is None:
            miss += UNRATED_MISS
        else:
            miss += sum(m["normalised"] for m in r["failed"])
    return n1, len(records), float(miss)


def candidate_key(mu, n_level1, miss):
    """Sort key of a reduced controller (smaller is better): HQ first, then μ.

    ``μ < 1`` first, then more Level 1 points, then smaller summed normalised miss,
    then smaller μ. A non-finite μ (unstable frozen loop) sorts last.
    """
    mu = float(mu)
    ok = math.isfinite(mu) and mu < 1.0
    return (0 if ok else 1, -int(n_level1), float(miss), mu if math.isfinite(mu) else math.inf)


def select_try(tries):
    """Index of the kept try of a Wp-gain ladder.

    Parameters
    ----------
    tries : list of dict
        In ladder order; each ``{"gain", "mu_reduced", "n_level1", "n_points", "miss"}``
        or ``{"gain", "error"}`` (a failed design).

    Returns
    -------
    (int, str)
        The index and the reason: ``"all Level 1"`` (the first try with μ < 1 and
        Level 1 at all its points) or ``"most Level 1"`` (no such try: among the
        tries with μ < 1 the most Level 1 points, ties by the smaller summed
        normalised miss, then the smaller μ, then ladder order).

    Raises
    ------
    SynthesisError
        No try reached μ < 1 (the message lists every gain with its μ or error).
    """
    ok = [k for k, t in enumerate(tries) if "error" not in t
          and math.isfinite(t["mu_reduced"]) and t["mu_reduced"] < 1.0]
    for k in ok:
        if tries[k]["n_level1"] == tries[k]["n_points"]:
            return k, "all Level 1"
    if not ok:
        desc = ", ".join(f"g {t['gain']:g}: " + (f"error {t['error']}" if "error" in t else
                                                 f"μ {t['mu_reduced']:.4g}") for t in tries)
        raise SynthesisError(f"no Wp gain of the ladder gives μ < 1 ({desc})")
    k = min(ok, key=lambda k: (-tries[k]["n_level1"], tries[k]["miss"], tries[k]["mu_reduced"],
                               k))
    return k, "most Level 1"
