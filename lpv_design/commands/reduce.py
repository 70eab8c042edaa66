"""Reduce the order of a scheduled controller (balanced truncation / residualisation of K(s)).

The LTI part K(s) (scheduling channels kept as inputs/outputs, so the result
is scheduled by the same Θ) is split into stable and unstable/marginal parts;
the unstable part is kept, the stable part is balanced and truncated or
residualised (or, with ``--method modal``, its fastest modes are
residualised). Reports the Hankel-singular-value bound 2Σσ_tail (modal: the
exact error) on ‖K - K_r‖∞ and the closed-loop robust-performance μ peak (max over a frozen
scheduling grid) and the largest frozen closed-loop H∞ norm before and after.
The output file keeps the source's trim schedule and meta (plus the reduction).
"""

from __future__ import annotations

import sys
import time

import numpy as np

from lpv_design.errors import LPVError
from lpv_design.progress import progress_bar

NAME = "reduce"


def configure(parser):
    from lpv_design.commands.problem_options import (add_envelope_options, add_goal_option,
                                                     add_override_option, add_problem_option,
                                                     add_source_options)

    parser.add_argument("--controller", required=True, metavar="FILE", help="controller file")
    parser.add_argument("--order", required=True, type=int, help="target number of states")
    parser.add_argument("--out", required=True, metavar="FILE", help="reduced controller file")
    parser.add_argument("--method", choices=("truncate", "residualize", "modal"),
                        default="residualize",
                        help="balanced truncation or residualisation (default residualize: keeps "
                             "the DC gain), or modal: residualise the fastest modes (keeps the DC "
                             "gain; for controllers whose fastest poles are far beyond the loop "
                             "bandwidth)")
    parser.add_argument("--residualize-above", type=float, default=None, metavar="RAD_S",
                        help="first residualise every stable mode faster than RAD_S rad/s "
                             "(modal), then reduce what is left by --method (for a few very "
                             "fast, high-gain modes that mislead the balancing)")
    src = parser.add_mutually_exclusive_group()
    add_problem_option(src, help_extra="; default: the problem the controller file records")
    src.add_argument("--plant", metavar="FILE",
                     help="rate μ against this lpv-lft/1 generalized_plant file instead of the "
                          "controller's recorded design plant")
    add_source_options(parser, "the controller's recorded")
    add_envelope_options(parser, "μ grid and model over (default: the recorded envelope) ")
    add_override_option(parser)
    parser.add_argument("--refit-scalings", action="store_true",
                        help="record D-scalings fitted for the reduced controller (a D-step on "
                             "its μ, same fit order as the recorded ones) instead of the full "
                             "controller's, for the rate-bounded certificate of `analyze`")
    parser.add_argument("--grid", type=int, default=3, help="frozen points per parameter for μ")
    parser.add_argument("--omega-points", type=int, default=73, help="frequencies for μ")
    add_goal_option(parser)
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def _closed_loop_stats(plant, K, omegas, n_grid, bar):
    from lpv_design.synthesis.dkd import closed_loop_open, mu_on_grid
    from lpv_design.synthesis.riccati import hinf_norm

    g = mu_on_grid(plant, K, omegas, n_grid=n_grid, bar=bar)
    cl = closed_loop_open(plant, K)
    gmax = 0.0
    for th in g.points:
        f = cl.close({n: float(v) for n, v in zip(g.names, th)}, normalised=True)
        if np.linalg.eigvals(f.A).real.max() >= 0:
            gmax = float("inf")
            break
        gmax = max(gmax, hinf_norm(f.A, f.B, f.C, f.D))
    return g, gmax


def _refitted_scalings(cf, path, plant, gmu):
    """``meta.d_scalings`` fitted to the reduced controller's μ (``gmu``), at the order of the
    recorded ones; LPVError when the file records none."""
    from lpv_design.synthesis.dkd import fit_dscales
    from lpv_design.synthesis.dkd_io import recorded_scalings

    old = recorded_scalings(cf.meta, path, [b.name for b in plant.uncertainty_blocks])
    if not old:
        raise LPVError(f"--refit-scalings: {path} records no D-scalings (meta.d_scalings, "
                       f"written by `lpv-design dkd`)")
    order = max(f.order for f in old.values())
    fits, _, _ = fit_dscales(gmu, plant, order=order, max_order=order)
    return {name: fit.as_dict() for name, fit in fits.items()}


def run(args):
    from lpv_design.commands.result_schema import frozen_grid, mu_evaluation
    from lpv_design.io import write_lft
    from lpv_design.synthesis.controller_reduction import reduce_controller
    from lpv_design.synthesis.dkd import default_omegas
    from lpv_design.commands.problem_options import check_goal, load_design, recorded_sources
    from lpv_design.synthesis.dkd_io import read_controller, say

    t0 = time.perf_counter()
    if args.grid < 1:
        raise LPVError(f"--grid={args.grid} must be >= 1")
    if args.omega_points < 8:
        raise LPVError(f"--omega-points={args.omega_points} must be >= 8")
    cf = read_controller(args.controller)
    K = cf.lft
    rep = reduce_controller(K, args.order, args.method,
                            residualize_above=args.residualize_above)
    if args.plant:
        plant, source, _, _ = load_design(args)
    else:
        srcs = recorded_sources(args, cf.meta, args.controller)
        plant, source = srcs.plant(), srcs.record()
    w = default_omegas(args.omega_points)
    say("reduce", f"{K.nstates} -> {rep.order_after} states ({rep.n_unstable} unstable/marginal "
        f"kept), bound 2*sum(tail hsv) = {rep.error_bound:.4g}; closed-loop μ before/after")
    bar = progress_bar(2 * args.grid ** len(plant.scheduling_blocks), "reduce: μ points")
    try:
        before, gb = _closed_loop_stats(plant, K, w, args.grid, bar)
        after, ga = _closed_loop_stats(plant, rep.controller, w, args.grid, bar)
    finally:
        bar.close()
    meta = dict(cf.meta or {})
    if args.refit_scalings:
        meta["d_scalings"] = _refitted_scalings(cf, args.controller, plant, after)
    meta.update({"created_by": "lpv-design " + " ".join(sys.argv[1:]),
                 "reduced_from": {"file": args.controller, "order": K.nstates,
                                  "mu_peak": before.peak_upper},
                 "reduction": {"method": args.method, "hsv": rep.hsv.tolist(),
                               "residualize_above_rad_s": rep.residualize_above,
                               "n_fast_residualized": rep.n_fast_residualized,
                               "error_bound": rep.error_bound, "n_unstable_kept": rep.n_unstable,
                               "d_scalings_refitted": bool(args.refit_scalings)},
                 "mu_peak": after.peak_upper, "mu_grid_points": int(len(after.points)),
                 "mu_sources": source})
    write_lft(args.out, rep.controller, kind="controller", name=f"{cf.name}_r{rep.order_after}",
              trim=cf.trim, meta=meta)
    say("reduce", f"reduced controller written to {args.out}")
    out = {"order": rep.order_after, "order_before": rep.order_before,
           "mu_peak_before": before.peak_upper, "mu_peak_after": after.peak_upper,
           "mu_lower_before": before.peak_lower, "mu_lower_after": after.peak_lower,
           "stable_after": after.all_stable,
           "gamma_frozen_before": gb, "gamma_frozen_after": ga,
           "error_bound": rep.error_bound, "hsv": rep.hsv.tolist(),
           "n_unstable_kept": rep.n_unstable, "method": args.method,
           "residualize_above_rad_s": rep.residualize_above,
           "n_fast_residualized": rep.n_fast_residualized,
           "trim_kept": cf.trim is not None, "d_scalings_refitted": bool(args.refit_scalings),
           "mu_evaluation": mu_evaluation(len(after.points), frozen_grid(args.grid), w,
                                          source.get("weights")),
           "sources": source, "files": {"controller": str(args.out)},
           "total_time_s": time.perf_counter() - t0}
    return check_goal(args, out, after.peak_upper)
