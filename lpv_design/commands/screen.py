"""Screen a problem's design weights before a scheduled design: pointwise robust performance.

At every point of the problem's analysis grid the generalized plant (model, weights) is
frozen and an LTI H∞ controller is designed for the best constant scaling of the
uncertainty channels (lpv_design.synthesis.pointwise_rp; the solver's γ is re-checked by an
independent H∞ norm of the closed loop). ``gamma`` there is an upper bound on the robust-
performance μ an LTI controller reaches at that point, and a lower bound on what one
scheduled controller can do there with the same weights (up to the frequency dependence of
the D-scales), so ``gamma_max`` well above 1 says the weights ask for more than the envelope
allows. Each pointwise loop's pitch-rate step is rated (t1, Δq2/Δq1, Δt, Level, exact DC
gain): a point with γ < 1 that misses Level 1 shows the weights leave the response shape
free. Seconds per point, against minutes to an hour for `lpv-design dkd` (docs/dkd.md,
"Choosing the weights").
"""

from __future__ import annotations

import time

from lpv_design.commands.result_schema import condition, level_counts
from lpv_design.problems.problem_file import airspeed_function
from lpv_design.sweep import run_tasks
from lpv_design.synthesis.closed_loop_hq import hq_points
from lpv_design.synthesis.pointwise_rp import best_pointwise_design, controller_system

NAME = "screen"


def configure(parser):
    from lpv_design.commands.problem_options import (add_envelope_options, add_executor_options,
                                                     add_problem_option, add_source_options)

    add_problem_option(parser, required=True)
    add_source_options(parser)
    add_envelope_options(parser, "screen ")
    add_executor_options(parser, "design the points (one task per point)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def run(args):
    from lpv_design.commands.problem_options import at_least, design_sources
    from lpv_design.problems.problem_file import analysis_points
    from lpv_design.synthesis.dkd_io import say

    if args.workers is not None:
        at_least("--workers", args.workers, 1)
    t0 = time.perf_counter()
    src = design_sources(args)
    prob, model = src.problem, src.model
    plant = src.plant()
    points = analysis_points(prob, model, fraction=src.envelope_fraction)
    blocks = {b.name: b for b in plant.scheduling_blocks}
    say("screen", f"pointwise robust-performance designs at {len(points)} points of {prob.name}")
    jobs = [(plant, model, src.weights.actuator, prob, pt) for pt in points]
    rows = run_tasks(screen_point, jobs, workers=args.workers, scheduler=args.scheduler,
                     progress=True, label="screen")
    out = [{**condition(pt, blocks), "gamma": g, "d": d, **hq} for pt, g, d, hq in rows]
    worst = max(range(len(rows)), key=lambda i: rows[i][1])
    counts = level_counts(out)
    say("screen", f"gamma max {rows[worst][1]:.4g}; Level 1 at {counts['1']}/{len(out)} "
        f"pointwise loops")
    return {"points": out, "gamma_max": rows[worst][1],
            "gamma_max_at": condition(rows[worst][0], blocks),
            "gamma_min": min(r[1] for r in rows), "level_counts": counts,
            "level1_everywhere": counts["1"] == len(out),
            "steady_error_max": max(abs(p["steady_error"]) for p in out
                                    if p.get("steady_error") is not None),
            "sources": src.record(), "total_time_s": time.perf_counter() - t0}


def screen_point(job):
    """One grid point (a :func:`lpv_design.sweep.run_tasks` task): ``(point, γ, d, hq dict)``."""
    plant, model, actuator, prob, pt = job
    design = best_pointwise_design(plant, pt)
    hq = hq_points(model, actuator, controller_system(design, plant), [pt],
                   airspeed_function(prob), control=prob.control, measured=prob.measured)[0]
    d = hq.as_dict()
    keep = ("stable", "q_ss", "steady_error", "t1_s", "dq2_dq1", "delta_t_s", "level", "error")
    return pt, design.gamma, design.d, {k: d[k] for k in keep if k in d}
