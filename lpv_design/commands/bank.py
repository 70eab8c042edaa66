"""Design a controller bank: one D-K-D + reduced LPV controller per overlapping envelope patch.

The (Mach, altitude) ranges of the aircraft model are split into
``--patches NxM`` cells (Mach x altitude), each enlarged by ``--overlap``
(normalised units of the full envelope) on both sides. For every patch in turn
the model is re-normalised to the patch box (exact, as ``dkd --envelope-box``),
D-K-D runs ``--iterations`` times, the best controller is reduced to
``--order`` states and μ is re-evaluated. Writes DIR/<patch>.yaml (reduced,
with the trim schedule), DIR/<patch>.full.yaml (D-K-D order) and
DIR/bank.yaml (lpv-bank/1, docs/bank.md). Progress on stderr.

``--hq-tune``: per patch, a ladder of performance-weight multipliers
(``--wp-gains``, Wp -> g*Wp) is designed in order; each design's reduced
controller (residualise/truncate at every ``--tune-orders`` order, picked by
handling qualities then μ) is rated on the frozen linear closed loops at the
points of the analyze 5x5 grid that the bank assigns to the patch. The first g
with μ < 1 and Level 1 at all of them is kept, else the μ < 1 try with most
Level 1 points (ties: smallest summed normalised miss). Every try is recorded in
the JSON output, the bank meta and the patch controller's meta.
"""

from __future__ import annotations

import sys
import time

from lpv_design.errors import LPVError

NAME = "bank"


def configure(parser):
    from lpv_design.commands.problem_options import (add_executor_options, add_goal_option,
                                                     add_problem_option, add_source_options)

    add_problem_option(parser, help_extra="; default f16-paper (scheduled on mach and altitude)")
    add_source_options(parser)
    parser.add_argument("--patches", default="2x2", metavar="NxM",
                        help="Mach x altitude splits (default 2x2)")
    parser.add_argument("--overlap", type=float, default=0.1,
                        help="normalised overlap beyond each cell (default 0.1: 2 splits give "
                             "[-1, 0.1] and [-0.1, 1])")
    parser.add_argument("--iterations", type=int, default=3, help="D-K-D iterations (default 3)")
    parser.add_argument("--order", type=int, default=7, help="reduced controller states "
                                                             "(default 7)")
    parser.add_argument("--method", choices=("best", "residualize", "truncate"), default="best",
                        help="reduction: balanced residualisation, truncation, or best = both and "
                             "keep the lower μ (default)")
    parser.add_argument("--grid", type=int, default=3,
                        help="frozen points per parameter for μ in each patch (default 3)")
    parser.add_argument("--omega-points", type=int, default=73,
                        help="frequencies, log-spaced 1e-2..1e4 rad/s (default 73)")
    parser.add_argument("--hq-tune", action="store_true",
                        help="tune each patch's performance weight by the handling qualities at "
                             "its grid points (see --wp-gains, --tune-orders)")
    parser.add_argument("--wp-gains", default="1,1.5,2,3", metavar="G1,G2,...",
                        help="with --hq-tune: multipliers g of Wp tried in this order "
                             "(default 1,1.5,2,3)")
    parser.add_argument("--tune-orders", metavar="N1,N2,...",
                        help="with --hq-tune: reduced orders rated (each with residualise and "
                             "truncate per --method; default: --order)")
    parser.add_argument("--hq-grid", type=int, default=5, metavar="N",
                        help="with --hq-tune: rate on an NxN grid over M 0.4..0.8 x h "
                             "5000..25000 ft; 5 (default) = the analyze grid, 9, 13, ... refine "
                             "it (contain its points)")
    parser.add_argument("--out", required=True, metavar="DIR", help="output directory")
    add_executor_options(parser, "design the patches")
    add_goal_option(parser)
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def run(args):
    from lpv_design.commands.problem_options import at_least, check_goal, design_sources
    from lpv_design.synthesis.bank_design import design_bank, parse_patches
    from lpv_design.synthesis.dkd import default_omegas
    from lpv_design.synthesis.dkd_io import check_dkd_arguments, say

    nm, nh = parse_patches(args.patches)
    check_dkd_arguments(args)
    if args.order < 1:
        raise LPVError(f"--order={args.order} must be >= 1")
    if args.workers is not None:
        at_least("--workers", args.workers, 1)
    from lpv_design.synthesis.bank_tuning import parse_gains

    gains = parse_gains(args.wp_gains)
    orders = None
    if args.tune_orders is not None:
        try:
            orders = tuple(int(v) for v in args.tune_orders.split(","))
        except ValueError:
            raise LPVError(f"--tune-orders: expected comma-separated integers, got "
                           f"{args.tune_orders!r}") from None
        if any(o < 1 for o in orders) or len(set(orders)) != len(orders):
            raise LPVError(f"--tune-orders: orders must be distinct and >= 1, got "
                           f"{args.tune_orders!r}")
    if not args.hq_tune and (orders is not None or args.wp_gains != "1,1.5,2,3"
                             or args.hq_grid != 5):
        raise LPVError("--wp-gains/--tune-orders/--hq-grid need --hq-tune")
    from lpv_design.synthesis.bank_tuning import rating_grid

    rating_grid(args.hq_grid)
    t0 = time.perf_counter()
    if args.problem is None:
        args.problem = "f16-paper"
    srcs = design_sources(args)
    if {p.name for p in srcs.problem.scheduling} != {"mach", "altitude"}:
        raise LPVError(f"bank: patches split mach x altitude; {srcs.problem.path} schedules on "
                       f"{[p.name for p in srcs.problem.scheduling]}")
    source, trim = srcs.record(), srcs.trim
    designs, path = design_bank(
        srcs.model, srcs.weights, args.out, n_mach=nm, n_alt=nh, overlap=args.overlap,
        iterations=args.iterations, order=args.order, n_grid=args.grid,
        omegas=default_omegas(args.omega_points), method=args.method, trim=trim, source=source,
        progress=lambda m: say("bank", m), created_by="lpv-design " + " ".join(sys.argv[1:]),
        hq_tune=args.hq_tune, gains=gains, orders=orders, hq_grid=args.hq_grid,
        workers=args.workers, scheduler=args.scheduler)
    say("bank", f"bank written to {path}")
    from lpv_design.commands.result_schema import frozen_grid, mu_evaluation

    out = {"patches": [d.as_dict() for d in designs],
           "mu_peak": max(d.mu_reduced for d in designs),
           "mu_evaluation": mu_evaluation(args.grid ** 2,
                                          "per patch " + frozen_grid(args.grid, "the patch box"),
                                          default_omegas(args.omega_points), source.get("weights")),
           "sources": source, "total_time_s": time.perf_counter() - t0,
           "files": {"bank": str(path),
                     "controllers": [str(path.parent / f"{d.name}.yaml") for d in designs]}}
    if args.hq_tune:
        out["hq_tune"] = {"wp_gains": list(gains), "orders": list(orders or (args.order,)),
                          "hq_grid": args.hq_grid,
                          "wp_gain_per_patch": {d.name: d.wp_gain for d in designs}}
    return check_goal(args, out, out["mu_peak"])
