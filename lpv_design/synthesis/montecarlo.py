"""Monte Carlo runs of a scheduled controller against randomly perturbed frozen plants.

Run ``i`` of a sweep with seed ``S`` draws from its own stream
``numpy.random.default_rng([S, i])``, so a run is the same whichever process flies it and
in whatever order (:func:`draw`). It draws, in this order:

* the flight condition: every scheduling block uniformly over its range (``|θ| <= 1``, the
  model's envelope), in block order;
* the input multiplicative uncertainty of the design weights, ``de_true = (1 + δ(s) Wu(s))
  de``: ``δ(s) = g (a - s)/(a + s)`` with the gain ``g`` uniform in ``[-1, 1]`` and the
  all-pass corner ``a`` log-uniform over :data:`ALLPASS_RAD_S`. ``|δ(jω)| = |g| <= 1`` at
  every frequency, so ``δ`` lies in the unit ball the design's complex block ``input_unc``
  stands for (a real, stable, dynamic member of it: gain and phase both vary);
* every uncertainty block of the aircraft model, in block order: a real value uniform in
  ``[-b, b]`` (``b`` the block's bound, 1 for a normalised block without one).

:func:`fly` connects the model (uncertainty blocks closed at the drawn values), the
perturbed actuator and the frozen controller at the drawn condition, simulates a unit
pitch-rate command step and rates it (:func:`lpv_design.synthesis.closed_loop_hq.hq_points`:
exact ZOH step response, the Level 1/2/3 criteria of :mod:`lpv_design.handling`, ``q_ss``
the exact DC gain). :func:`summarize` gives the level counts and the worst runs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lpv_design.errors import LPVError
from lpv_design.synthesis.closed_loop_hq import hq_points

__all__ = ["ALLPASS_RAD_S", "Draw", "draw", "perturbed_actuator", "fly", "run_record",
           "summarize"]

#: range of the all-pass corner ``a`` of the input uncertainty ``δ(s) = g (a - s)/(a + s)``,
#: rad/s (log-uniform): from a phase flip over the whole pitch band (0.1) to a plain gain
#: error (1000)
ALLPASS_RAD_S = (0.1, 1000.0)


@dataclass(frozen=True)
class Draw:
    """One run's random choices.

    Attributes
    ----------
    point : dict
        ``{scheduling block: value}`` in block units.
    input_gain : float
        ``g`` of ``δ(s) = g (a - s)/(a + s)``, in ``[-1, 1]``.
    input_allpass_rad_s : float
        ``a``, rad/s.
    deltas : dict
        ``{model uncertainty block: normalised value}``.
    """

    point: dict
    input_gain: float
    input_allpass_rad_s: float
    deltas: dict


def draw(seed, index, scheduling_blocks, uncertainty_bounds=None):
    """Run ``index``'s draw from ``default_rng([seed, index])`` (module docstring).

    Parameters
    ----------
    seed, index : int
        ``>= 0``.
    scheduling_blocks : sequence of lpv_design.lft.Block
        The envelope (each block's ``center ± half_range``).
    uncertainty_bounds : dict, optional
        ``{block name: b}``: the model's uncertainty blocks and the bound ``b >= 0`` of each.

    Returns
    -------
    Draw
    """
    for name, v in (("seed", seed), ("index", index)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
            raise LPVError(f"Monte Carlo {name} must be an integer >= 0, got {name}={v!r}")
    rng = np.random.default_rng([int(seed), int(index)])
    point = {b.name: float(b.physical(rng.uniform(-1.0, 1.0))) for b in scheduling_blocks}
    gain = float(rng.uniform(-1.0, 1.0))
    lo, hi = np.log10(ALLPASS_RAD_S)
    corner = float(10.0 ** rng.uniform(lo, hi))
    deltas = {n: float(b * rng.uniform(-1.0, 1.0)) for n, b in (uncertainty_bounds or {}).items()}
    return Draw(point, gain, corner, deltas)


def perturbed_actuator(actuator, uncertainty_weight, gain, allpass_rad_s):
    """``(num, den)`` of ``act(s) (1 + δ(s) Wu(s))``, ``δ(s) = gain (a - s)/(a + s)``.

    Parameters
    ----------
    actuator, uncertainty_weight : (num, den)
        Polynomial coefficients in descending powers of ``s`` (the weights file's);
        the actuator strictly proper, ``Wu`` proper.
    gain : float
    allpass_rad_s : float
        ``a > 0``.

    Returns
    -------
    (ndarray, ndarray)
        Strictly proper when the actuator is.
    """
    a = float(allpass_rad_s)
    if not (np.isfinite(a) and a > 0):
        raise LPVError(f"all-pass corner must be finite and > 0 rad/s, got {allpass_rad_s!r}")
    na, da = (np.asarray(p, float) for p in actuator)
    nw, dw = (np.asarray(p, float) for p in uncertainty_weight)
    # (1 + g (a - s)/(s + a) Wu) = (dw (s + a) + g nw (a - s)) / (dw (s + a))
    one = np.polyadd(np.polymul(dw, [1.0, a]), float(gain) * np.polymul(nw, [-1.0, a]))
    return np.polymul(na, one), np.polymul(da, np.polymul(dw, [1.0, a]))


def fly(model, actuator, uncertainty_weight, controller, run_draw, airspeed, control="elevator",
        measured="q", t_end=10.0, dt=0.002):
    """The frozen closed loop of one draw: step response and handling-quality rating.

    Parameters
    ----------
    model : LFTSystem
        Aircraft model; its uncertainty blocks are closed at ``run_draw.deltas`` (each needs a
        value), its scheduling blocks at ``run_draw.point``.
    actuator, uncertainty_weight : (num, den)
        The weights file's actuator and ``Wu``.
    controller : LFTSystem
        Scheduled controller, inputs ``[pitch_rate_cmd, pitch_rate]``, output ``elevator_cmd``.
    run_draw : Draw
    airspeed : callable
        ``airspeed(point) -> m/s`` for the Δt limits.
    control, measured : str
    t_end, dt : float
        s.

    Returns
    -------
    lpv_design.synthesis.closed_loop_hq.HQPoint
    """
    names = {b.name for b in model.uncertainty_blocks}
    if set(run_draw.deltas) != names:
        raise LPVError(f"the draw gives uncertainty values for {sorted(run_draw.deltas)}, the "
                       f"model has uncertainty blocks {sorted(names)}")
    plant = model.close(run_draw.deltas) if names else model
    act = perturbed_actuator(actuator, uncertainty_weight, run_draw.input_gain,
                             run_draw.input_allpass_rad_s)
    return hq_points(plant, act, controller, [run_draw.point], airspeed, control=control,
                     measured=measured, t_end=t_end, dt=dt)[0]


def run_record(index, run_draw, point):
    """The ``runs[]`` entry of run ``index``: its ``hq[]`` keys (``point.as_dict()``), ``run``
    and the drawn perturbation."""
    return {"run": int(index), **point.as_dict(), "input_gain": run_draw.input_gain,
            "input_allpass_rad_s": run_draw.input_allpass_rad_s,
            "uncertainty": dict(run_draw.deltas)}


def summarize(records):
    """Level counts and worst values over ``runs[]`` entries (:func:`run_record`).

    Returns
    -------
    dict
        ``n_runs``, ``level_counts`` (``"1"``, ``"2"``, ``"3"``, ``"none"``), ``level1_all``,
        ``unstable_runs`` (count), ``unrated_runs`` (stable but not rated), the worst rated
        values ``t1_max_s``, ``dq2_dq1_max``, ``delta_t_min_s``, ``delta_t_max_s``,
        ``steady_error_max`` (largest ``|1 - q_ss|``), and ``worst_runs`` (the run of each;
        None without a rated run).
    """
    counts = {str(lv): sum(1 for r in records if r["level"] == lv) for lv in (1, 2, 3)}
    counts["none"] = sum(1 for r in records if r["level"] is None)
    rated = [r for r in records if r["level"] is not None]
    worst = {"t1_max_s": (max, lambda r: r["t1_s"]),
             "dq2_dq1_max": (max, lambda r: r["dq2_dq1"]),
             "delta_t_min_s": (min, lambda r: r["delta_t_s"]),
             "delta_t_max_s": (max, lambda r: r["delta_t_s"]),
             "steady_error_max": (max, lambda r: abs(r["steady_error"]))}
    out = {"n_runs": len(records), "level_counts": counts,
           "level1_all": bool(records) and counts["1"] == len(records),
           "unstable_runs": sum(1 for r in records if not r["stable"]),
           "unrated_runs": sum(1 for r in records if r["stable"] and r["level"] is None)}
    runs = {}
    for key, (pick, value) in worst.items():
        if rated:
            r = pick(rated, key=value)
            out[key], runs[key] = float(value(r)), r["run"]
        else:
            out[key], runs[key] = None, None
    out["worst_runs"] = runs
    return out
