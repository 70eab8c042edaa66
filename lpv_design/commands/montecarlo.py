"""Monte Carlo runs of a scheduled controller against randomly perturbed plants, each rated.

Every run draws a flight condition uniformly over the envelope the controller records (or
``--envelope-*``), the design weights' input multiplicative uncertainty as ``δ(s) = g (a -
s)/(a + s)`` (g uniform in [-1, 1], a log-uniform in [0.1, 1000] rad/s: |δ(jω)| <= 1) and
every uncertainty block of the aircraft model uniformly within its bound; it then simulates
a pitch-rate command step of the frozen closed loop (model, perturbed actuator, frozen
controller; exact ZOH, --dt, --t-end) and rates it with lpv_design.handling (t1, Δq2/Δq1,
Δt, Level; q_ss the exact DC gain). Run i draws from numpy.random.default_rng([SEED, i]),
so the results do not depend on --workers/--scheduler or the order the runs finish in.
The summary gives the level counts, the unstable runs and the worst t1, Δq2/Δq1, Δt and
steady error with the run of each (docs/sweeps.md).
"""

from __future__ import annotations

import time

from lpv_design.commands.result_schema import condition
from lpv_design.errors import LPVError
from lpv_design.problems.problem_file import airspeed_function
from lpv_design.sweep import run_tasks
from lpv_design.synthesis.montecarlo import ALLPASS_RAD_S, draw, fly, run_record, summarize

NAME = "montecarlo"

#: runs without --runs
DEFAULT_RUNS = 100


def configure(parser):
    from lpv_design.commands.analyze import MAX_DT_S
    from lpv_design.commands.problem_options import (add_envelope_options, add_executor_options,
                                                     add_override_option, add_problem_option,
                                                     add_source_options)

    parser.add_argument("--controller", required=True, metavar="FILE",
                        help="controller file (lpv-lft/1, kind controller)")
    parser.add_argument("--runs", type=int, default=DEFAULT_RUNS,
                        help=f"number of runs (>= 1; default {DEFAULT_RUNS})")
    parser.add_argument("--seed", type=int, default=0,
                        help="seed (>= 0); run i draws from default_rng([seed, i])")
    add_problem_option(parser, help_extra="; default: the problem the controller file records")
    add_source_options(parser, "the controller's recorded")
    add_envelope_options(parser, "draw the flight conditions from (default: the recorded "
                                 "envelope) ")
    add_override_option(parser)
    parser.add_argument("--t-end", type=float, default=10.0, help="simulated time, s (default 10)")
    parser.add_argument("--dt", type=float, default=0.002,
                        help=f"sample time, s (0 < dt <= {MAX_DT_S:g}; default 0.002)")
    add_executor_options(parser, "fly the runs (one task per run)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def check_options(args):
    """Refuse out-of-range options, naming the option, its value and the limit."""
    from lpv_design.commands.analyze import MAX_DT_S, T_END_RANGE_S
    from lpv_design.commands.problem_options import at_least, positive

    at_least("--runs", args.runs, 1)
    at_least("--seed", args.seed, 0)
    positive("--dt", args.dt, MAX_DT_S)
    lo, hi = T_END_RANGE_S
    if not lo <= args.t_end <= hi:
        raise LPVError(f"--t-end={args.t_end!r}: need {lo:g} <= --t-end <= {hi:g} s")
    if args.workers is not None:
        at_least("--workers", args.workers, 1)


def uncertainty_bounds(model, model_source):
    """``{block: b}`` for the model's uncertainty blocks: the model file's numeric ``bound``,
    else 1 (normalised blocks). A full complex block or a frequency-dependent bound is
    refused: a run draws one real value per block."""
    from lpv_design.io import read_lft

    blocks = model.uncertainty_blocks
    if not blocks:
        return {}
    bounds = {} if model_source.startswith("generator ") else read_lft(model_source).bounds
    out = {}
    for b in blocks:
        if b.kind == "complex_full":
            raise LPVError(f"{model_source}: uncertainty block {b.name!r} is complex_full "
                           f"{b.shape}; montecarlo draws one real value per scalar block")
        bound = bounds.get(b.name, 1.0)
        if not isinstance(bound, (int, float)):
            raise LPVError(f"{model_source}: uncertainty block {b.name!r} has the frequency-"
                           f"dependent bound {bound!r}; montecarlo draws a real value within "
                           f"a numeric bound (give a number)")
        out[b.name] = float(bound)
    return out


def run(args):
    from lpv_design.bank import is_bank_file
    from lpv_design.commands.problem_options import recorded_sources
    from lpv_design.synthesis.dkd_io import read_controller, say

    check_options(args)
    t0 = time.perf_counter()
    if is_bank_file(args.controller):
        raise LPVError(f"--controller {args.controller}: a bank file; montecarlo flies one "
                       f"scheduled controller (give one of the bank's patch files)")
    cf = read_controller(args.controller)
    src = recorded_sources(args, cf.meta, args.controller)
    model = src.model
    bounds = uncertainty_bounds(model, src.model_source)
    say("montecarlo", f"{args.runs} runs of {src.problem.name}, seed {args.seed}")
    done = run_tasks(one_run, sweep_jobs(src, cf.lft, args.runs, args.seed, args.t_end,
                                          args.dt, bounds),
                     workers=args.workers, scheduler=args.scheduler, progress=True,
                     label="montecarlo")
    runs = [r for r, _ in done]
    summary = summarize(runs)
    misses = [{"run": r["run"], **m} for r, m in done if m is not None]
    say("montecarlo", f"Level 1 in {summary['level_counts']['1']}/{len(runs)} runs, "
        f"{summary['unstable_runs']} unstable")
    blocks = {b.name: b for b in model.scheduling_blocks}
    box = {b.name: (b.center - b.half_range, b.center + b.half_range) for b in blocks.values()}
    keys = condition({n: 0.0 for n in box}, blocks)
    return {"seed": args.seed, "runs": runs, "summary": summary,
            "misses": misses,
            "sampling": {"envelope_box": {k: [float(v) for v in box[n]]
                                          for n, k in zip(box, keys)},
                         "input_allpass_range_rad_s": [float(a) for a in ALLPASS_RAD_S],
                         "uncertainty_bounds": bounds},
            "envelope_fraction": src.envelope_fraction,
            "controller_file": args.controller, "controller_order": cf.lft.nstates,
            "sources": src.record(), "total_time_s": time.perf_counter() - t0}


def sweep_jobs(src, controller, runs, seed, t_end, dt, bounds=None):
    """The task items of a sweep: one per run ``0 .. runs-1`` (the argument of :func:`one_run`).

    Parameters
    ----------
    src : lpv_design.problems.design_sources.DesignSources
        Model (its envelope is where the conditions are drawn), weights, problem.
    controller : LFTSystem
    runs, seed : int
    t_end, dt : float
        s.
    bounds : dict, optional
        The model's uncertainty bounds (default :func:`uncertainty_bounds` of ``src``).
    """
    if bounds is None:
        bounds = uncertainty_bounds(src.model, src.model_source)
    w = src.weights
    return [(seed, i, src.model, bounds, w.actuator, w.uncertainty_weight, controller,
             src.problem, t_end, dt) for i in range(runs)]


def one_run(job):
    """Run ``index`` of the sweep (a :func:`lpv_design.sweep.run_tasks` task): its
    ``runs[]`` entry and its ``misses[]`` entry (None when Level 1)."""
    seed, index, model, bounds, actuator, wu, K, prob, t_end, dt = job
    d = draw(seed, index, model.scheduling_blocks, bounds)
    point = fly(model, actuator, wu, K, d, airspeed_function(prob), control=prob.control,
                measured=prob.measured, t_end=t_end, dt=dt)
    return run_record(index, d, point), point.miss()
