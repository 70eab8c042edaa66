"""D-K-D iteration: LPV H∞ synthesis with frequency-dependent D-scales on the uncertainty (docs/dkd.md).

Builds (``--problem f16-paper``) or reads (``--plant FILE``) the weighted
plant, runs up to ``--iterations`` D-K-D iterations (inner D-scales on Δ,
outer constant LPV scaling on Θ from the synthesis LMIs, μ on a frozen
scheduling grid with a full complex performance block, D-scale fit), and
writes the controller with the lowest μ peak. Progress bar on stderr.
``--figures DIR`` writes mu_iterations.png (first and last iteration).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np


NAME = "dkd"


def configure(parser):
    from lpv_design.commands.problem_options import add_design_source_options, add_goal_option

    add_design_source_options(parser)
    parser.add_argument("--iterations", type=int, default=4, help="maximum iterations N (default 4)")
    parser.add_argument("--out", required=True, metavar="FILE", help="controller file to write")
    parser.add_argument("--figures", metavar="DIR", help="write mu_iterations.png there")
    parser.add_argument("--grid", type=int, default=3,
                        help="frozen scheduling points per parameter for mu (default 3)")
    parser.add_argument("--omega-points", type=int, default=73,
                        help="frequencies, log-spaced 1e-2..1e4 rad/s (default 73)")
    parser.add_argument("--fit-order", type=int, default=None,
                        help="fixed D-scale fit order (default: automatic up to --max-fit-order)")
    parser.add_argument("--max-fit-order", type=int, default=2, help="default 2")
    parser.add_argument("--fit-tol-db", type=float, default=1.0, help="fit tolerance, dB")
    parser.add_argument("--delta", type=float, default=0.03, help="LPV synthesis back-off")
    parser.add_argument("--retry-damped", action="store_true",
                        help="when the synthesis fails numerically on every fit order, also "
                             "try half the D-step (log d / 2); recorded in the retries")
    from lpv_design.commands.synth import add_rate_bound_arguments

    add_rate_bound_arguments(parser)
    parser.add_argument("--no-certify", action="store_true",
                        help="with --rate-bounds: skip the rate-bounded certificate of the result")
    add_goal_option(parser)
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def run(args):
    from lpv_design.io import write_lft
    from lpv_design.synthesis.dkd import default_omegas, dkd
    from lpv_design.commands.problem_options import check_goal, load_design
    from lpv_design.synthesis.dkd_io import check_dkd_arguments, controller_trim, say

    check_dkd_arguments(args)
    t0 = time.perf_counter()
    plant, source, trim, _ = load_design(args)
    say("dkd", f"plant: {plant.lft.nstates} states, blocks "
        f"{[(b.name, b.kind, b.n_in) for b in plant.lft.blocks]}")
    rates = None
    if args.rate_bounds is not None:
        from lpv_design.commands.synth import check_rate_bound_arguments
        from lpv_design.synthesis.rate_basis import parse_rate_bounds

        check_rate_bound_arguments(args)
        rates = parse_rate_bounds(args.rate_bounds, plant.scheduling_blocks)
    res = dkd(plant, iterations=args.iterations, omegas=default_omegas(args.omega_points),
              n_grid=args.grid, fit_order=args.fit_order, max_fit_order=args.max_fit_order,
              fit_tol_db=args.fit_tol_db, delta=args.delta, rates=rates,
              rate_options={"grid": args.design_grid, "basis_degree": args.basis_degree,
                            "fit_degree": args.fit_degree, "method": args.rate_synthesis},
              damped_retry=args.retry_damped, progress=True)
    summary = res.summary()
    best = res.best_iteration
    meta = {"created_by": "lpv-design " + " ".join(sys.argv[1:]), **source,
            "method": "D-K-D (docs/dkd.md)", "gamma": best.gamma,
            "mu_peak": best.mu_upper, "mu_lower": best.mu_lower, "mu_grid": res.grid_note,
            "best_iteration": res.best, "fit_orders": best.fit_orders,
            "mu_history": summary["mu_history"], "gamma_history": summary["gamma_history"],
            "stop_reason": res.stop_reason}
    if best.fits:       # the scaled plant of the best controller, for later certificates
        meta["d_scalings"] = {name: fit.as_dict() for name, fit in best.fits.items()}
    K = res.controller
    certified = None
    if rates is not None:
        from lpv_design.synthesis.dkd import scale_plant
        from lpv_design.synthesis.rate_design import certify_controller

        design = best.synthesis.design
        meta.update({k: v for k, v in design.meta().items() if k != "certified"})
        if not args.no_certify:
            say("dkd", "rate-bounded certificate of the best controller on its scaled plant")
            certified = certify_controller(scale_plant(plant, best.fits), K, rates,
                                           design_grid=args.certify_grid,
                                           basis_degree=args.basis_degree,
                                           refine=args.certify_refine,
                                           progress=lambda m: say("dkd", m))
        meta["certified"] = certified
    ktrim = controller_trim(trim, K)
    write_lft(args.out, K, kind="controller", name="dkd_controller", trim=ktrim, meta=meta)
    say("dkd", f"controller ({K.nstates} states) written to {args.out}")
    figures = []
    if args.figures:
        from lpv_design.synthesis.mu_plots import plot_mu_iterations

        d = Path(args.figures)
        d.mkdir(parents=True, exist_ok=True)
        h = res.history
        items = {f"iteration {h[0].index}": h[0].mu.envelope}
        if len(h) > 1:
            items[f"iteration {h[-1].index}"] = h[-1].mu.envelope
        p = d / "mu_iterations.png"
        import matplotlib.pyplot as plt

        inf = ", ".join(f"it {it.index}: {float(np.max(it.mu.inf_upper)):.3g}"
                        for it in (h[0], h[-1])[:len(items)])
        fig = plot_mu_iterations(items, path=str(p),
                                 title=f"μ bounds, max over {len(h[0].mu.points)} frozen points "
                                       f"(at ω = ∞: {inf})")
        plt.close(fig)
        figures.append(str(p))
    out = {k: summary[k] for k in ("mu_history", "mu_lower_history", "gamma_history", "order",
                                   "times_s")}
    from lpv_design.commands.result_schema import frozen_grid, mu_evaluation

    out.update(best_iteration=res.best, stop_reason=res.stop_reason,
               mu_evaluation=mu_evaluation(len(best.mu.points), frozen_grid(args.grid),
                                           default_omegas(args.omega_points),
                                           source.get("weights")),
               iterations=summary["iterations"], trim_kept=ktrim is not None, sources=source,
               total_time_s=time.perf_counter() - t0,
               files={"controller": str(args.out), "figures": figures})
    if rates is not None:
        out.update(rate_bounds=rates.as_dict(), design_grid=args.design_grid,
                   basis_degree=args.basis_degree, rate_synthesis=args.rate_synthesis,
                   certified=certified)
    return check_goal(args, out, best.mu_upper)
