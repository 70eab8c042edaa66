"""Design validation weights from recorded runs (smallest W_Delta(omega), low-order over-bound).

`lpv-design weights --model plant.yaml --bag run1/ --bag run2/ --order 1
--out weights.yaml --json`: per frequency the smallest uncertainty weight
|W_Delta| for which no run is invalidated (noise bound fixed from each
run's period-to-period scatter x coverage factor x --noise-gain), then a
stable minimum-phase W_Delta(s) of order K (real poles/zeros) fitted in
log-magnitude and lifted to over-bound every required value. Writes an
lpv-weights/1 file (format in docs/validation.md) for `validate --weights`.
It weights the validated model's own uncertainty blocks; the design commands
read design weights (lpv-design-weights/1) and refuse this file with a
message saying so.
"""

from __future__ import annotations

import sys

from lpv_design.errors import LPVError
from lpv_design.progress import progress_bar

NAME = "weights"


def configure(parser):
    """Add the ``weights`` arguments."""
    from lpv_design.commands.validate import add_data_arguments

    parser.add_argument("--bag", required=True, action="append",
                        help="rosbag2 directory or CSV file (repeat for several runs)")
    add_data_arguments(parser)
    parser.add_argument("--order", type=int, default=1, help="order K of the fitted weight")
    parser.add_argument("--noise-gain", type=float, default=1.0,
                        help="noise bound = gain x coverage x estimated noise std")
    parser.add_argument("--out", required=True, help="weights file to write")
    parser.add_argument("--plot", default=None, help="save the weight figure to this file")


def run(args):
    """Design and write the weights; JSON summary."""
    import warnings

    import numpy as np

    from lpv_design.commands.validate import load
    from lpv_design.validation import weights as Wt
    from lpv_design.validation.data import DataWarning
    from lpv_design.validation.offline import frozen_for_run

    if args.order < 0 or args.order > 6:
        raise LPVError(f"--order={args.order} must be between 0 and 6")
    fds, notes, mf, fm = [], [], None, None
    bar = progress_bar(len(args.bag) + 1, "weights: runs, then the fit")
    for bag in args.bag:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", DataWarning)
            mf, rn = load(args, bag)
        for w in caught:
            sys.stderr.write(f"warning: {w.message}\n")
        fm = frozen_for_run(mf.lft, rn, args.output)   # each run at its own mean schedule
        fds.append((fm, rn))
        notes.extend(f"{bag}: {n}" for n in rn.notes)
        bar.update(1)
    machs = [rn.schedule for _, rn in fds]
    # weights are designed at one frozen model: all runs must share the condition
    from lpv_design.commands.validate import tolerances

    tols = tolerances(args, mf)
    ref = fds[0][1].schedule
    for _, rn in fds[1:]:
        for k, v in rn.schedule.items():
            tol = tols.get(k, 0.0)
            if abs(v - ref[k]) > tol:
                raise LPVError(f"runs at different flight conditions: {k} {v:.6g} vs {ref[k]:.6g} "
                               f"(tolerance {tol:g}); design weights per condition")
    fm = fds[0][0]
    mw = Wt.minimal_weights(fm, [rn.fd for _, rn in fds], coverage_alpha=args.alpha,
                            noise_gain=args.noise_gain)
    w, stats = Wt.fit_overbound(mw.omega, mw.w_delta, order=args.order)
    bar.update(1)
    bar.close()
    blocks = [b.name for b in fm.structure]
    Wt.write_weights(args.out, w, mw, blocks, name=f"{mf.name}_weights",
                     outputs=[fm.outputs[0]] if fm.outputs else ["y"],
                     meta={"created_by": "lpv-design weights", "runs": list(args.bag),
                           "model": args.model, "schedule": ref}, fit_stats=stats)
    from lpv_design.commands.validate import role_conditions

    out = {"order": w.order, "gain": w.gain, "zeros_rad_s": [-z for z in w.zeros],
           "poles_rad_s": [-p for p in w.poles], "fit": stats, "n_runs": len(fds),
           "frequencies_rad_s": mw.omega, "w_delta_min": mw.w_delta,
           "noise_sigma_per_sample": float(np.max(mw.w_noise_sigma)),
           "schedules": [role_conditions(s) for s in machs], "notes": notes,
           "files": {"weights": str(args.out), "figures": []}}
    if args.plot:
        from lpv_design.validation.plot import plot_weights

        plot_weights(mw, w, args.plot)
        out["files"]["figures"].append(str(args.plot))
    return out
