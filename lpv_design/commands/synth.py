"""Gain-scheduled H∞ synthesis (Apkarian–Gahinet LMIs) and verification of the controller.

Builds (``--problem f16-paper``, optionally around another LPV model with
``--model``) or reads (``--plant``) a generalised plant, minimises γ of the
LMI conditions (docs/synthesis.md), reconstructs the scheduled controller at
γ = (1 + δ) γ_opt, verifies it (frozen θ grid, independent analysis LMI,
switching simulation) and writes it as an lpv-lft/1 controller file.
Progress goes to stderr. Exit status 2 (one-line message) when the LMIs are
infeasible, a solve fails, or the verification does not pass (the
controller file is still written, with ``meta.verified.passed: false``).
"""

from __future__ import annotations

import sys
import time

import cvxpy as cp
import numpy as np

from lpv_design.errors import SynthesisError

NAME = "synth"


def configure(parser):
    from lpv_design.commands.problem_options import add_design_source_options

    add_design_source_options(parser)
    parser.add_argument("--out", required=True, metavar="FILE", help="controller file to write")
    parser.add_argument("--save-plant", metavar="FILE", help="also write the generalised plant")
    parser.add_argument("--delta", type=float, default=0.1,
                        help="back-off: reconstruct at gamma = (1 + delta) gamma_opt (default 0.1; "
                             "larger values lower the fastest controller pole)")
    parser.add_argument("--normalization", choices=("envelope", "spec"), default="envelope",
                        help="envelope: |theta| <= 1 covered, gain < gamma (default); spec: "
                             "single-gamma form (||Theta|| <= 1/gamma, docs/synthesis.md)")
    parser.add_argument("--method", choices=("sdp", "bisection", "fixed-point"), default=None,
                        help="gamma minimisation (default sdp; bisection for spec; fixed-point: "
                             "Dinkelbach-type iteration for spec)")
    parser.add_argument("--max-pole", type=float, default=4000.0,
                        help="largest allowed |pole| of the frozen controller, rad/s (default 4000, "
                             "see docs/synthesis.md: implementable at 100-400 Hz with exact ZOH "
                             "discretisation)")
    parser.add_argument("--grid", type=int, default=9, help="verification grid points per parameter")
    add_rate_bound_arguments(parser)
    parser.add_argument("--no-verify", action="store_true", help="skip the verification")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


#: design grid points per parameter by --rate-synthesis (the explicit method's SDP is small
#: enough for a grid whose cell centres it also meets)
DEFAULT_DESIGN_GRID = {"explicit": 9, "joint": 5}


def add_rate_bound_arguments(parser):
    """The rate-bounded synthesis options (shared by synth and dkd)."""
    rb = parser.add_argument_group("rate-bounded synthesis (parameter-dependent Lyapunov function)")
    rb.add_argument("--rate-bounds", metavar="NAME=NU,...",
                    help="bounds on |d/dt| of each scheduling parameter in its own units per "
                         "second, e.g. mach=0.1,altitude=250 (altitude in m/s); omitted: the "
                         "arbitrarily fast Apkarian-Gahinet design")
    rb.add_argument("--basis-degree", type=int, default=2,
                    help="total degree of the Lyapunov basis in theta (default 2)")
    rb.add_argument("--rate-synthesis", choices=("explicit", "joint"), default="explicit",
                    help="explicit (default): projected LMIs without controller variables, "
                         "then the explicit central controller fitted by polynomials in theta; "
                         "joint: gamma and polynomial controller variables in one SDP (about "
                         "3.6x more variables on the F-16)")
    rb.add_argument("--design-grid", type=int, default=None,
                    help="design grid points per parameter (default 9 explicit, 5 joint; "
                         "1 = the LTI limit)")
    rb.add_argument("--certify-grid", type=int, default=5,
                    help="grid size n of the rate-bounded certificate of the result (its SDP "
                         "uses 2(n-1)+1 points per parameter and is re-checked at held-out "
                         "points between them; default 5)")
    rb.add_argument("--certify-refine", type=int, default=0, metavar="N",
                    help="up to N refinement rounds of the certificate, each moving the "
                         "held-out points where it fails into its SDP (one SDP each; "
                         "default 0)")
    rb.add_argument("--fit-degree", type=int, default=8,
                    help="largest total degree of the polynomial fit of the controller's "
                         "numerator (the denominator is realised exactly; the lowest degree "
                         "that is exact to 1e-8 off the fit grid is used; default 8)")


def check_rate_bound_arguments(args):
    """Integer options of :func:`add_rate_bound_arguments` in range (names the flag); fills
    the default ``--design-grid`` of the chosen ``--rate-synthesis``."""
    if args.design_grid is None:
        args.design_grid = DEFAULT_DESIGN_GRID[args.rate_synthesis]
    for name in ("basis_degree", "design_grid", "certify_grid", "certify_refine", "fit_degree"):
        v = getattr(args, name)
        lo = 1 if name in ("design_grid", "certify_grid") else 0
        if v < lo:
            raise SynthesisError(f"--{name.replace('_', '-')} must be >= {lo}, got {v}")


def _files(args):
    """``files`` of the result: the controller and, with --save-plant, the plant."""
    return {"controller": str(args.out),
            **({"plant": str(args.save_plant)} if args.save_plant else {})}


def _say(msg):
    print(f"synth: {msg}", file=sys.stderr, flush=True)


def run(args):
    from lpv_design.io import write_lft
    from lpv_design.synthesis.lpv_hinf import lpv_hinf
    from lpv_design.synthesis.plant import controller_lft, write_plant
    from lpv_design.synthesis.verify import verify_controller

    from lpv_design.commands.problem_options import load_design

    t0 = time.perf_counter()
    plant, source, _, name = load_design(args)
    if args.save_plant:
        write_plant(args.save_plant, plant, name=name,
                    meta={"created_by": "lpv-design " + " ".join(sys.argv[1:]), **source})
        _say(f"generalised plant written to {args.save_plant}")
    if args.rate_bounds is not None:
        return _run_rate_bounded(args, plant, source, name, t0)
    pd = plant.plant_data()
    _say(f"plant: {pd.n} states, scheduling blocks "
         f"{dict(zip(pd.theta_names, pd.theta_sizes))}, uncertainty blocks "
         f"{[b.name for b in plant.uncertainty_blocks]} (as unscaled performance channels)")
    method = args.method or ("sdp" if args.normalization == "envelope" else "bisection")
    res = lpv_hinf(pd, delta=args.delta, normalization=args.normalization, method=method,
                   progress=_say)
    K = controller_lft(res.controller, plant)
    verified = None
    status = "optimal"
    if not args.no_verify:
        theta_range = 1.0 if args.normalization == "envelope" else 1.0 / res.gamma
        rep = verify_controller(plant, K, res.gamma, n_grid=args.grid, theta_range=theta_range,
                                progress=_say)
        verified = {"grid_points": rep.grid_points, "all_stable": rep.all_stable,
                    "max_frozen_gain": rep.max_frozen_gain,
                    "analysis_gamma": rep.analysis_gamma,
                    "analysis_certified": rep.analysis_certified,
                    "max_controller_pole_rad_s": rep.max_controller_pole,
                    "sim_max_growth": rep.sim_max_growth,
                    "sim_v_monotone": rep.sim_v_monotone,
                    "theta_range": theta_range, "passed": rep.passed}
        fastest = max(res.fastest_pole, rep.max_controller_pole)
        if not rep.passed:
            status = "verification_failed"
    else:
        fastest = res.fastest_pole
    if fastest > args.max_pole:
        status = "pole_bound_exceeded" if status == "optimal" else status
    total = time.perf_counter() - t0
    meta = {"created_by": "lpv-design " + " ".join(sys.argv[1:]), **source,
            "gamma": res.gamma, "gamma_opt": res.gamma_opt, "delta": res.delta,
            "normalization": res.normalization, "method": method,
            "solver": f"CLARABEL via cvxpy {cp.__version__}",
            "times_s": {k: float(v) for k, v in res.times.items()},
            "fastest_controller_pole_rad_s": fastest, "cond_xcl": res.cond_xcl,
            "omega_norm": res.omega_norm, "status": status}
    if verified is not None:
        meta["verified"] = verified
    write_lft(args.out, K, kind="controller",
              name=name + "_lpv_hinf", meta=meta)
    _say(f"controller written to {args.out}")
    out = {"gamma": res.gamma, "gamma_opt": res.gamma_opt, "order": K.nstates,
           "blocks": {b.name: b.size for b in K.blocks},
           "solve_time_s": res.times["total"], "total_time_s": total, "status": status,
           "normalization": res.normalization, "delta": res.delta,
           "fastest_controller_pole_rad_s": fastest, "cond_xcl": res.cond_xcl,
           "verified": verified, "files": _files(args), "sources": source}
    if status == "verification_failed":
        raise SynthesisError(f"verification failed (controller written to {args.out}): "
                             f"all_stable={verified['all_stable']}, max_frozen_gain="
                             f"{verified['max_frozen_gain']:.4g}, analysis_gamma="
                             f"{verified['analysis_gamma']:.4g} vs gamma={res.gamma:.4g}")
    if status == "pole_bound_exceeded":
        raise SynthesisError(f"fastest controller pole {fastest:.4g} rad/s exceeds --max-pole "
                             f"{args.max_pole:g} (controller written to {args.out}); increase "
                             f"--delta (now {args.delta:g})")
    return out


def _run_rate_bounded(args, plant, source, name, t0):
    """``--rate-bounds``: rate-bounded design, LFT fit, certificate of the shipped file."""
    from lpv_design.io import write_lft
    from lpv_design.synthesis.rate_basis import parse_rate_bounds
    from lpv_design.synthesis.rate_design import rate_bounded_design

    check_rate_bound_arguments(args)
    if args.normalization != "envelope" or args.method:
        raise SynthesisError("--normalization/--method apply to the arbitrarily fast design only")
    rates = parse_rate_bounds(args.rate_bounds, plant.scheduling_blocks)
    design = rate_bounded_design(plant, rates, grid=args.design_grid,
                                 basis_degree=args.basis_degree, delta=args.delta,
                                 fit_degree=args.fit_degree, verify=not args.no_verify,
                                 method=args.rate_synthesis, certify_grid=args.certify_grid,
                                 refine=args.certify_refine, progress=_say)
    res, cert = design.synthesis, design.certificate
    K = design.controller
    poles = [abs(p) for th in res.thetas for p in np.linalg.eigvals(
        K.close({b.name: float(t) for b, t in zip(K.scheduling_blocks, th)},
                normalised=True).A)] if K.nstates else [0.0]
    fastest = float(max(poles))
    status = "optimal"
    if cert is not None:
        status = "certified" if cert["sim_gain_max"] <= cert["gamma"] else "verification_failed"
    meta = {"created_by": "lpv-design " + " ".join(sys.argv[1:]), **source, **design.meta(),
            "delta": args.delta, "solver": "CLARABEL (direct conic form)",
            "times_s": {k: float(v) for k, v in res.times.items()},
            "sdp_size": res.size, "fastest_controller_pole_rad_s": fastest, "status": status}
    write_lft(args.out, K, kind="controller",
              name=name + "_rate_bounded", meta=meta)
    _say(f"controller written to {args.out}")
    certified = None if cert is None else {
        "gamma": cert["gamma"], "grid_points": int(len(res.thetas)),
        "dense_grid_points": cert["dense_grid_points"], "between_points": cert["between_points"],
        "gamma_dense_grid": cert["gamma_dense_grid"], "gamma_between": cert["gamma_between"],
        "rounds": cert["rounds"],
        "sim_gain_max": cert["sim_gain_max"], "ratio_to_gamma": cert["gamma"] / res.gamma,
        "time_s": cert["time_s"]}
    out = {"gamma": res.gamma, "gamma_opt": res.gamma_opt, "rate_bounds": rates.as_dict(),
           "design_grid": args.design_grid, "basis_degree": args.basis_degree,
           "rate_synthesis": args.rate_synthesis, "delta": args.delta, "order": K.nstates, "blocks": {b.name: b.size for b in K.blocks},
           "fit": {k: design.fit[k] for k in ("degree", "max_rel_error")},
           "frozen_gamma_max": design.frozen_gamma_max, "certified": certified,
           "sdp_size": res.size, "solve_time_s": res.times["total_s"],
           "total_time_s": time.perf_counter() - t0, "status": status,
           "fastest_controller_pole_rad_s": fastest, "files": _files(args), "sources": source}
    if status == "verification_failed":
        raise SynthesisError(f"simulated time-varying gain {cert['sim_gain_max']:.4g} exceeds the "
                             f"certified gamma {cert['gamma']:.4g} (controller written to "
                             f"{args.out})")
    return out
