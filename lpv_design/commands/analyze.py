"""Handling qualities and μ of a scheduled pitch-rate controller on frozen linear closed loops.

For every flight condition of the grid M ∈ {0.4, 0.5, 0.6, 0.7, 0.8} ×
h ∈ {5000, 10000, 15000, 20000, 25000} ft the LPV aircraft model
(``--problem f16-paper``: the paper polynomials, or ``--model FILE``), the
actuator of the weights file and the frozen controller are connected; a
pitch-rate command step is simulated (exact ZOH, 2 ms, 10 s) and rated
with lpv_design.handling (t1, Δq2/Δq1, Δt, Level; VT from the standard
atmosphere). ``mu_peak`` is the robust-performance μ upper bound of the
weighted closed loop, max over the same 25 frozen points. ``--figures DIR``
writes step_grid.png with the Level 1 limits.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from lpv_design.errors import LPVError, SynthesisError

NAME = "analyze"


def configure(parser):
    parser.add_argument("--controller", required=True, metavar="FILE",
                        help="controller file, or an lpv-bank/1 bank file (each grid point uses "
                             "the patch the switching rule selects there)")
    parser.add_argument("--problem", choices=("f16-paper",), default="f16-paper",
                     help="aircraft model and weights (default f16-paper)")
    parser.add_argument("--model", metavar="FILE",
                        help="LPV aircraft model file (input elevator, output q) instead of the "
                             "paper polynomials")
    parser.add_argument("--weights", metavar="FILE",
                        help="weights file: actuator and μ weights (default params/f16_weights.yaml)")
    from lpv_design.synthesis.dkd_io import add_envelope_arguments

    add_envelope_arguments(parser, "grid and model over (for controllers designed with the same "
                                   "dkd option) ")
    parser.add_argument("--figures", metavar="DIR", help="write step_grid.png there")
    parser.add_argument("--t-end", type=float, default=10.0, help="simulated time, s (default 10)")
    parser.add_argument("--dt", type=float, default=0.002, help="sample time, s (default 0.002)")
    parser.add_argument("--omega-points", type=int, default=73, help="frequencies for μ")
    parser.add_argument("--no-mu", action="store_true", help="skip the μ evaluation")
    parser.add_argument("--rate-bounds", metavar="NAME=NU,...",
                        help="also certify the closed loop (design plant, uncertainty as "
                             "performance channels) for these rate bounds, e.g. "
                             "mach=0.1,altitude=250 (docs/synthesis.md); default: the rate "
                             "bounds in the controller's meta, if any")
    parser.add_argument("--certify-grid", type=int, default=5,
                        help="with rate bounds: design-grid size n (the SDP uses 2(n-1)+1 points "
                             "per parameter; default 5)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def box_grid(model, n=5):
    """``n`` x ``n`` grid (Mach, altitude in ft) spanning the model's scheduling ranges."""
    from lpv_design.synthesis.closed_loop_hq import FT

    bm, bh = model.block("mach"), model.block("altitude")
    grid_m = tuple(float(v) for v in bm.physical(np.linspace(-1.0, 1.0, n)))
    grid_h = tuple(float(v) / FT for v in bh.physical(np.linspace(-1.0, 1.0, n)))
    return grid_m, grid_h


def run(args):
    from lpv_design.problems.f16_design import design_plant, load_weights
    from lpv_design.synthesis.closed_loop_hq import GRID_ALT_FT, GRID_MACH, FT, hq_grid
    from lpv_design.synthesis.dkd import default_omegas, mu_on_grid
    from lpv_design.synthesis.dkd_io import (apply_envelope, load_aircraft_model,
                                             read_controller, say)

    if not (args.t_end > 0 and args.dt > 0 and args.dt < args.t_end):
        raise LPVError(f"need 0 < --dt ({args.dt}) < --t-end ({args.t_end})")
    t0 = time.perf_counter()
    from lpv_design.bank import is_bank_file

    if is_bank_file(args.controller):
        return _run_bank(args, t0)
    cf = read_controller(args.controller)
    K = cf.lft
    weights = load_weights(args.weights)
    model = load_aircraft_model(args.model)[0]

    c = args.envelope_fraction
    model, box = apply_envelope(model, c, getattr(args, "envelope_box", None))
    if box is None:
        grid_m = tuple(0.6 + (m - 0.6) * c for m in GRID_MACH)
        grid_h = tuple(15000.0 + (h - 15000.0) * c for h in GRID_ALT_FT)
    else:
        grid_m, grid_h = box_grid(model)
    say("analyze", f"frozen closed loops on {len(GRID_MACH)}x{len(GRID_ALT_FT)} grid")
    pts = hq_grid(model, weights.actuator, K, machs=grid_m, alts_ft=grid_h, t_end=args.t_end,
                  dt=args.dt)
    hq = [p.as_dict() for p in pts]
    stable = all(p.stable for p in pts)
    misses = _misses(pts, hq)
    mu_peak = None
    mu_where = None
    if not args.no_mu:
        plant = design_plant(model, weights)
        names = [b.name for b in plant.scheduling_blocks]
        blk = {b.name: b for b in plant.scheduling_blocks}
        grid = []
        for h_ft in grid_h:
            for M in grid_m:
                phys = {"mach": M, "altitude": h_ft * FT}
                grid.append([float(blk[n].normalize(phys[n])) for n in names])
        say("analyze", "μ on the same frozen points")
        g = mu_on_grid(plant, K, default_omegas(args.omega_points), points=np.array(grid))
        mu_peak = g.peak_upper
        mu_where = {n: float(blk[n].physical(v)) for n, v in zip(names, g.points[g.worst])}
    certified = _rate_certificate(args, model, weights, K)
    figures = _step_grid_figure(args.figures, pts)
    return {"hq": hq, "envelope_fraction": c, "certified_rate_bounded": certified,
            "envelope_box": None if box is None else {k: list(v) for k, v in box.items()},
            "mu_peak": mu_peak, "mu_peak_at": mu_where, "stable_everywhere": stable,
            "level1_everywhere": not misses, "misses": misses, "controller": args.controller,
            "controller_order": K.nstates, "figures": figures,
            "total_time_s": time.perf_counter() - t0}


def _rate_certificate(args, model, weights, K):
    """Rate-bounded certificate of Fl(design plant, K) when rate bounds are given or in meta."""
    from lpv_design.io import read_lft
    from lpv_design.problems.f16_design import design_plant
    from lpv_design.synthesis.dkd_io import say
    from lpv_design.synthesis.rate_basis import parse_rate_bounds
    from lpv_design.synthesis.rate_design import certify_controller

    spec = args.rate_bounds
    if spec is None:
        meta_rates = (read_lft(args.controller).meta or {}).get("rate_bounds")
        if not meta_rates:
            return None
        spec = {n: (v["per_s"] if v.get("per_s") is not None else "inf")
                for n, v in meta_rates.items()}
    if args.certify_grid < 2:
        raise SynthesisError(f"--certify-grid must be >= 2, got {args.certify_grid}")
    plant = design_plant(model, weights)
    rates = parse_rate_bounds(spec, plant.scheduling_blocks)
    say("analyze", f"rate-bounded certificate for {rates.as_dict()}")
    cert = certify_controller(plant, K, rates, design_grid=args.certify_grid,
                              progress=lambda m: say("analyze", m))
    return {"rate_bounds": rates.as_dict(), **cert}


def _misses(points, hq):
    """The grid points that are not Level 1, with the failing criteria (or the error)."""
    return [{"mach": p.mach, "altitude_m": p.altitude_m, **({"patch": d["patch"]} if "patch" in d
                                                            else {}),
             "level": d.get("level"), "why": d.get("level1_failures") or d.get("error")}
            for p, d in zip(points, hq) if d.get("level") != 1]


def _step_grid_figure(directory, points):
    """Write ``directory/step_grid.png`` of the rated grid points; returns the paths written."""
    if not directory:
        return []
    cases = [{"mach": p.mach, "altitude_m": p.altitude_m, "t": p.t, "q": p.q,
              "assessment": p.assessment} for p in points if p.assessment is not None]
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
    from lpv_design.problems.f16_design import load_weights
    from lpv_design.synthesis.bank_design import bank_grid_analysis
    from lpv_design.synthesis.closed_loop_hq import GRID_ALT_FT, GRID_MACH
    from lpv_design.synthesis.dkd import default_omegas
    from lpv_design.synthesis.dkd_io import load_aircraft_model, say

    if args.envelope_fraction != 1.0 or getattr(args, "envelope_box", None):
        raise LPVError("--envelope-fraction/--envelope-box do not apply to a bank file (its "
                       "patch controllers define their boxes)")
    bank = read_bank(args.controller)
    weights = load_weights(args.weights)
    model = load_aircraft_model(args.model)[0]
    say("analyze", f"bank of {len(bank.patches)} patches; frozen closed loops on "
        f"{len(GRID_MACH)}x{len(GRID_ALT_FT)} grid")
    res = bank_grid_analysis(bank, model, weights, GRID_MACH, GRID_ALT_FT, t_end=args.t_end,
                             dt=args.dt, mu=not args.no_mu,
                             omegas=default_omegas(args.omega_points))
    pts = [p for p, _ in res["points"]]
    hq = [dict(p.as_dict(), patch=bank.patches[i].name) for p, i in res["points"]]
    misses = _misses(pts, hq)
    stable = all(p.stable for p in pts)
    mu_peak = mu_where = None
    per_patch = {}
    if res["mu"]:
        for name, m in res["mu"].items():
            per_patch[name] = {"mu_peak": m["peak"], "mu_peak_at": m["peak_at"],
                               "points": len(m["points"]), "stable": m["stable"]}
        worst = max(res["mu"], key=lambda n: res["mu"][n]["peak"])
        mu_peak, mu_where = res["mu"][worst]["peak"], dict(res["mu"][worst]["peak_at"],
                                                            patch=worst)
    counts = {str(lv): sum(1 for d in hq if d.get("level") == lv) for lv in (1, 2, 3)}
    counts["none"] = sum(1 for d in hq if d.get("level") is None)
    return {"hq": hq, "bank": args.controller, "patches": [p.name for p in bank.patches],
            "mu_peak": mu_peak, "mu_peak_at": mu_where, "mu_per_patch": per_patch,
            "stable_everywhere": stable, "level1_everywhere": not misses,
            "level_counts": counts, "misses": misses, "controller": args.controller,
            "controller_order": max(p.lft.nstates for p in bank.patches),
            "figures": _step_grid_figure(args.figures, pts), "total_time_s": time.perf_counter() - t0}
