"""Handling qualities and μ of a scheduled pitch-rate controller on frozen linear closed loops.

The design model, weights, envelope and rate bounds are those the controller
file records (its meta), checked against any ``--problem``/``--model``/
``--weights``/``--envelope-*``/``--rate-bounds`` given (a contradiction is an
error unless ``--override``). At every point of the problem's analysis grid
(F-16: M ∈ {0.4, ..., 0.8} × h ∈ {5000, ..., 25000} ft; a problem without a grid:
evenly over its envelope) the aircraft model, the weights' actuator and the
frozen controller are connected; a pitch-rate command step is simulated
(exact ZOH, 2 ms, 10 s) and rated with lpv_design.handling (t1, Δq2/Δq1, Δt,
Level; the true airspeed as the problem file says). ``q_ss`` is the exact
closed-loop DC gain r → q. ``mu_peak`` is the robust-performance μ upper bound
of the weighted closed loop, max over the same frozen points. ``--figures DIR``
writes step_grid.png with the Level 1 limits.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from lpv_design.commands.result_schema import condition, level_counts, mu_evaluation
from lpv_design.errors import LPVError
from lpv_design.problems.problem_file import airspeed_function
from lpv_design.sweep import run_tasks
from lpv_design.synthesis.closed_loop_hq import hq_points
from lpv_design.synthesis.dkd import default_omegas, mu_on_grid

NAME = "analyze"


#: largest step-response sample time: >= 12 samples inside the Level 1 t1 limit (0.12 s)
MAX_DT_S = 0.01
#: points per axis of the default off-grid handling-quality check (9: the 5-point F-16 axes
#: and their midpoints)
CHECK_GRID = 9
#: simulated time range: long enough for the Δq2/Δq1 and Δt peaks, short enough to fit memory
T_END_RANGE_S = (2.0, 600.0)


def configure(parser):
    from lpv_design.commands.problem_options import (add_envelope_options, add_executor_options,
                                                     add_override_option, add_problem_option,
                                                     add_source_options)

    parser.add_argument("--controller", required=True, metavar="FILE",
                        help="controller file, or an lpv-bank/1 bank file (each grid point uses "
                             "the patch the switching rule selects there)")
    add_problem_option(parser, help_extra="; default: the problem the controller file records")
    add_source_options(parser, "the controller's recorded")
    add_envelope_options(parser, "grid and model over (default: the recorded envelope) ")
    add_override_option(parser)
    parser.add_argument("--figures", metavar="DIR", help="write step_grid.png there")
    parser.add_argument("--t-end", type=float, default=10.0,
                        help=f"simulated time, s ({T_END_RANGE_S[0]:g}..{T_END_RANGE_S[1]:g}; "
                             f"default 10)")
    parser.add_argument("--dt", type=float, default=0.002,
                        help=f"sample time, s (0 < dt <= {MAX_DT_S:g}; default 0.002)")
    parser.add_argument("--omega-points", type=int, default=73, help="frequencies for μ (>= 8)")
    parser.add_argument("--check-grid", type=int, default=None, metavar="N",
                        help="also rate the handling qualities on an N x N grid over the same "
                             f"envelope (off-grid check; default {CHECK_GRID}, 0: skip; not for "
                             "a bank file)")
    parser.add_argument("--no-mu", action="store_true", help="skip the μ evaluation")
    parser.add_argument("--rate-bounds", metavar="NAME=NU,...",
                        help="also certify the closed loop for these rate bounds, e.g. "
                             "mach=0.1,altitude=250 (docs/synthesis.md), on the D-scaled plant "
                             "the controller's meta records (a D-K-D controller: robust "
                             "performance), else on the design plant with the uncertainty as "
                             "performance channels; default: the rate bounds in the "
                             "controller's meta, if any")
    parser.add_argument("--no-certify", action="store_true",
                        help="skip the rate-bounded certificate (minutes)")
    parser.add_argument("--certify-grid", type=int, default=5,
                        help="with rate bounds: design-grid size n (the SDP uses 2(n-1)+1 points "
                             "per parameter; default 5)")
    parser.add_argument("--certify-refine", type=int, default=0, metavar="N",
                        help="with rate bounds: up to N refinement rounds, each moving the "
                             "held-out points where the certificate fails into its SDP and "
                             "solving again (one SDP each; default 0)")
    add_executor_options(parser, "rate the grid points (one task per point)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def check_options(args):
    """Refuse out-of-range numeric options, naming the option, its value and the limit."""
    from lpv_design.commands.problem_options import at_least, positive

    positive("--dt", args.dt, MAX_DT_S)
    lo, hi = T_END_RANGE_S
    if not lo <= args.t_end <= hi:
        raise LPVError(f"--t-end={args.t_end!r}: need {lo:g} <= --t-end <= {hi:g} s")
    at_least("--omega-points", args.omega_points, 8)
    at_least("--certify-grid", args.certify_grid, 2)
    at_least("--certify-refine", args.certify_refine, 0)
    if args.check_grid not in (None, 0):
        at_least("--check-grid", args.check_grid, 2)
    if args.workers is not None:
        at_least("--workers", args.workers, 1)


def run(args):
    from lpv_design.bank import is_bank_file
    from lpv_design.commands.problem_options import recorded_sources
    from lpv_design.problems.problem_file import analysis_points, check_points
    from lpv_design.synthesis.dkd_io import read_controller, recorded_scalings, say

    check_options(args)
    t0 = time.perf_counter()
    if is_bank_file(args.controller):
        return _run_bank(args, t0)
    cf = read_controller(args.controller)
    K = cf.lft
    src = recorded_sources(args, cf.meta, args.controller)
    prob, model = src.problem, src.model
    if src.envelope_box is not None:
        from dataclasses import replace

        points = analysis_points(replace(prob, grid=None), model)
    else:
        points = analysis_points(prob, model, fraction=src.envelope_fraction)
    plant = src.plant()
    names = [b.name for b in plant.scheduling_blocks]
    blk = {b.name: b for b in plant.scheduling_blocks}
    say("analyze", f"frozen closed loops{'' if args.no_mu else ' and μ'} at {len(points)} "
        f"points of {prob.name}")
    omegas = None if args.no_mu else default_omegas(args.omega_points)
    n_check = CHECK_GRID if args.check_grid is None else args.check_grid
    off_grid = check_points(points, n_check) if n_check else []
    # one task per point: the analysis points (HQ and μ), then the check points (HQ only)
    jobs = [(model, src.weights.actuator, K, prob, pt, plant, omegas,
             [float(blk[n].normalize(pt[n])) for n in names], args.t_end, args.dt)
            for pt in points]
    jobs += [(model, src.weights.actuator, K, prob, pt, None, None, None, args.t_end, args.dt)
             for pt in off_grid]
    done = run_tasks(_frozen_point, jobs, workers=args.workers, scheduler=args.scheduler,
                     progress=True, label="analyze")
    done, checked = done[:len(points)], done[len(points):]
    pts = [p for p, _ in done]
    hq = [p.as_dict() for p in pts]
    stable = all(p.stable for p in pts)
    misses = _misses(pts, hq)
    check = None
    if n_check:
        cpts = [p for p, _ in checked]
        chq = [p.as_dict() for p in cpts]
        check = {"points_per_axis": n_check, "hq": chq,
                 "level_counts": level_counts(chq), "misses": _misses(cpts, chq),
                 "stable_everywhere": all(p.stable for p in cpts)}
        say("analyze", f"off-grid check: {check['level_counts']['1']}/{len(chq)} points "
            f"Level 1 on the {n_check}-per-axis check grid")
    mu_peak = None
    mu_where = None
    mu_eval = None
    if not args.no_mu:
        peaks = np.array([m for _, m in done])
        worst = int(np.argmax(peaks))
        mu_peak = float(peaks[worst])
        mu_where = condition({n: blk[n].physical(v) for n, v in zip(names, jobs[worst][7])},
                             blk)
        mu_eval = mu_evaluation(len(points), f"the {len(points)} analysis points of "
                                f"{prob.name} (the hq grid)", omegas, src.weights.source)
    certified = None if args.no_certify else _rate_certificate(
        plant, src.rate_bounds, K, args.certify_grid,
        recorded_scalings(cf.meta, args.controller, [b.name for b in plant.uncertainty_blocks]),
        refine=args.certify_refine)
    figures = _step_grid_figure(args.figures, pts)
    return {"hq": hq, "envelope_fraction": src.envelope_fraction,
            "certified_rate_bounded": certified,
            "envelope_box": _box(src.envelope_box, blk),
            "mu_peak": mu_peak, "mu_peak_at": mu_where, "mu_evaluation": mu_eval,
            "stable_everywhere": stable, "level1_everywhere": not misses,
            "level_counts": level_counts(hq), "misses": misses, "check_grid": check,
            "controller_file": args.controller, "controller_order": K.nstates,
            "files": {"figures": figures}, "sources": src.record(),
            "total_time_s": time.perf_counter() - t0}


def _box(box, blocks):
    """``{condition key: [low, high]}`` of an envelope box (None stays None)."""
    if box is None:
        return None
    keys = condition({n: 0.0 for n in box}, blocks)
    return {k: [float(v) for v in box[n]] for n, k in zip(box, keys)}


def _frozen_point(job):
    """One analysis point (a :func:`lpv_design.sweep.run_tasks` task): its
    :class:`~lpv_design.synthesis.closed_loop_hq.HQPoint` and its μ upper-bound peak (None
    without frequencies); the μ is :func:`mu_on_grid`'s at that single point."""
    model, actuator, K, prob, pt, plant, omegas, theta, t_end, dt = job
    hq = hq_points(model, actuator, K, [pt], airspeed_function(prob), control=prob.control,
                   measured=prob.measured, t_end=t_end, dt=dt)[0]
    if omegas is None:
        return hq, None
    return hq, float(mu_on_grid(plant, K, omegas, points=np.array([theta])).peaks_upper[0])


def _rate_certificate(plant, rate_bounds, K, design_grid, scalings, **options):
    """Rate-bounded certificate of ``K`` for ``rate_bounds`` (None: no certificate).

    With the D-scalings the controller file records (``scalings``, from its D-K-D), the
    loop certified is ``Fl(P_s, K)`` on the scaled plant: γ < 1 there certifies robust
    performance for every parameter trajectory within the rates (the time-varying
    counterpart of μ < 1). Without them it is the design loop ``Fl(P, K)`` with the
    uncertainty channels as performance channels. ``options`` go to
    :func:`~lpv_design.synthesis.rate_design.certify_controller`.
    """
    from lpv_design.synthesis.dkd import scale_plant
    from lpv_design.synthesis.dkd_io import say
    from lpv_design.synthesis.rate_basis import parse_rate_bounds
    from lpv_design.synthesis.rate_design import certify_controller

    if not rate_bounds:
        return None
    rates = parse_rate_bounds(rate_bounds, plant.scheduling_blocks)
    loop = ("the D-scaled design plant (scalings " + ", ".join(
        f"{b}: order {f.order}" for b, f in scalings.items()) + ")") if scalings else \
        "the design plant (uncertainty channels as performance channels)"
    say("analyze", f"rate-bounded certificate for {rates.as_dict()} on {loop}")
    cert = certify_controller(scale_plant(plant, scalings) if scalings else plant, K, rates,
                              design_grid=design_grid, progress=lambda m: say("analyze", m),
                              **options)
    return {"rate_bounds": rates.as_dict(), "scaled_plant": bool(scalings),
            "d_scalings": {b: f.as_dict() for b, f in scalings.items()}, **cert}


def _misses(points, hq):
    """The grid points that are not Level 1 (:meth:`HQPoint.miss`, with the bank patch)."""
    out = []
    for p, d in zip(points, hq):
        m = p.miss()
        if m is not None:
            out.append({**m, "patch": d["patch"]} if "patch" in d else m)
    return out


def _step_grid_figure(directory, points, patches=None):
    """Write ``directory/step_grid.png`` of the rated grid points (with each point's bank patch
    if given); returns the paths written."""
    if not directory:
        return []
    cases = [{"condition": p.condition(), "t": p.t, "q": p.q, "assessment": p.assessment,
              "patch": patches[k] if patches else None}
             for k, p in enumerate(points) if p.assessment is not None]
    if not cases:
        return []
    import matplotlib.pyplot as plt

    from lpv_design.handling_plots import plot_step_grid

    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    path = d / "step_grid.png"
    plt.close(plot_step_grid(cases, path=str(path)))
    return [str(path)]


def _run_bank(args, t0):
    """``analyze --controller BANK.yaml``: full grid, each point with its selected patch."""
    from lpv_design.bank import read_bank
    from lpv_design.commands.problem_options import recorded_sources
    from lpv_design.synthesis.bank_design import bank_grid_analysis
    from lpv_design.synthesis.closed_loop_hq import FT
    from lpv_design.synthesis.dkd_io import say

    if args.envelope_fraction is not None or args.envelope_box is not None:
        raise LPVError("--envelope-fraction/--envelope-box do not apply to a bank file (its "
                       "patch controllers define their boxes)")
    if args.check_grid:
        raise LPVError(f"--check-grid {args.check_grid}: the off-grid check is for one "
                       f"scheduled controller, not a bank file (its patches serve the grid "
                       f"points only)")
    if args.workers is not None or args.scheduler is not None:
        raise LPVError("--workers/--scheduler: a bank file's grid is rated serially (not "
                       "distributed yet); leave them out")
    bank = read_bank(args.controller)
    src = recorded_sources(args, bank.meta, args.controller)
    grid = src.problem.grid or {}
    if set(grid) != {"mach", "altitude"} or src.problem.parameter("altitude").units != "m":
        raise LPVError(f"analyze of a bank needs a problem with an analysis grid over mach and "
                       f"altitude [m]; {src.problem.path} has {sorted(grid) or 'no grid'}")
    machs, alts_ft = grid["mach"], tuple(h / FT for h in grid["altitude"])
    say("analyze", f"bank of {len(bank.patches)} patches; frozen closed loops on "
        f"{len(machs)}x{len(alts_ft)} grid")
    res = bank_grid_analysis(bank, src.model, src.weights, machs, alts_ft, t_end=args.t_end,
                             dt=args.dt, mu=not args.no_mu,
                             omegas=default_omegas(args.omega_points))
    pts = [p for p, _ in res["points"]]
    hq = [dict(p.as_dict(), patch=bank.patches[i].name) for p, i in res["points"]]
    misses = _misses(pts, hq)
    stable = all(p.stable for p in pts)
    mu_peak = mu_where = mu_eval = None
    per_patch = {}
    units = {p.name: p.units for p in src.problem.scheduling}
    if res["mu"]:
        for name, m in res["mu"].items():
            per_patch[name] = {"mu_peak": m["peak"], "mu_peak_at": condition(m["peak_at"], units),
                               "points": len(m["points"]), "stable": m["stable"]}
        worst = max(res["mu"], key=lambda n: res["mu"][n]["peak"])
        mu_peak = res["mu"][worst]["peak"]
        mu_where = dict(condition(res["mu"][worst]["peak_at"], units), patch=worst)
        mu_eval = mu_evaluation(len(pts), f"the {len(pts)} analysis points of "
                                f"{src.problem.name}, each with the patch serving it",
                                default_omegas(args.omega_points), src.weights.source)
    counts = level_counts(hq)
    return {"hq": hq, "patches": [p.name for p in bank.patches],
            "mu_peak": mu_peak, "mu_peak_at": mu_where, "mu_per_patch": per_patch,
            "mu_evaluation": mu_eval, "stable_everywhere": stable,
            "level1_everywhere": not misses, "level_counts": counts, "misses": misses,
            "controller_file": args.controller,
            "controller_order": max(p.lft.nstates for p in bank.patches),
            "files": {"figures": _step_grid_figure(args.figures, pts, [d["patch"] for d in hq])},
            "sources": src.record(),
            "total_time_s": time.perf_counter() - t0}
