"""Validate an uncertain LFT model against a recorded run (frequency-domain SDP test).

`lpv-design validate --model plant.yaml --bag run1/ --json` reads the
elevator command and pitch rate (and Mach/altitude) from a rosbag2 directory
(MCAP or SQLite3) or a CSV file, checks that the flight condition was steady,
freezes the model's scheduling blocks at the run's mean Mach/altitude, turns
the periodic (multisine) excitation into period-averaged frequency data
(leading --transient-periods discarded) and computes per frequency the
smallest gamma such that some Delta with ||Delta|| <= gamma W_Delta and
noise ||w|| <= gamma W_w explain the data. Invalidated iff gamma > 1 + tol at
some frequency. Weights: --weights FILE (lpv-weights/1) or --delta-bound /
--noise-gain. Full block (exact) or --structure structured (S-procedure,
sufficient condition; certified lower bound and witness upper bound).
"""

from __future__ import annotations

import sys

import numpy as np

from lpv_design.errors import DataError, LPVError

NAME = "validate"


def parse_topics(items):
    """``["role=/topic", ...]`` -> dict (defaults for roles not given)."""
    from lpv_design.validation.data import DEFAULT_TOPICS

    topics = dict(DEFAULT_TOPICS)
    for item in items or []:
        if "=" not in item:
            raise LPVError(f"--topics entry {item!r} must be ROLE=TOPIC (roles: "
                           f"{sorted(DEFAULT_TOPICS)})")
        role, topic = item.split("=", 1)
        topics[role.strip()] = topic.strip()
    return topics


def add_data_arguments(parser):
    """Arguments shared by ``validate`` and ``weights``."""
    parser.add_argument("--model", required=True, help="lpv-lft/1 plant model with uncertainty blocks")
    parser.add_argument("--topics", nargs="*", default=[], metavar="ROLE=TOPIC",
                        help="topic per role (mach, altitude, pitch_rate, elevator_cmd); "
                             "defaults per DESIGN.md")
    parser.add_argument("--input-role", default="elevator_cmd", help="data role of the model input")
    parser.add_argument("--output-role", default="pitch_rate", help="data role of the model output")
    parser.add_argument("--output", default=None, help="model output name (if it has several)")
    parser.add_argument("--period", type=float, default=None,
                        help="multisine period, s (default: detected from the input)")
    parser.add_argument("--transient-periods", type=int, default=1,
                        help="leading periods discarded as transient")
    parser.add_argument("--resample", type=float, default=None, metavar="DT",
                        help="resample all topics onto a DT-s grid (explicit; warns)")
    parser.add_argument("--mach-tol", type=float, default=0.01,
                        help="steadiness: largest |Mach - mean| accepted")
    parser.add_argument("--altitude-tol", type=float, default=30.0,
                        help="steadiness: largest |altitude - mean| accepted, m")
    parser.add_argument("--allow-unsteady", action="store_true",
                        help="accept a non-steady run (noted in the output)")
    parser.add_argument("--alpha", type=float, default=1e-3,
                        help="noise coverage: false-invalidation probability over all bins")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def configure(parser):
    """Add the ``validate`` arguments."""
    parser.add_argument("--bag", required=True, help="rosbag2 directory or CSV file")
    add_data_arguments(parser)
    parser.add_argument("--weights", default=None, help="lpv-weights/1 file (W_Delta(s), noise)")
    parser.add_argument("--delta-bound", type=float, default=1.0,
                        help="|W_Delta| when no weights file (normalised Delta bound)")
    parser.add_argument("--noise-gain", type=float, default=1.0,
                        help="noise bound = gain x coverage x estimated noise std")
    parser.add_argument("--structure", choices=["full", "structured"], default="full",
                        help="one full complex block (exact) or the model's blocks (sufficient)")
    parser.add_argument("--tol", type=float, default=1e-3, help="invalidated iff gamma > 1 + tol")
    parser.add_argument("--plot", default=None, help="save gamma(omega) figure to this file")


def load(args, bag):
    from lpv_design.io import read_lft
    from lpv_design.validation.offline import load_run

    mf = read_lft(args.model)
    run = load_run(bag, mf.lft, parse_topics(args.topics), args.input_role, args.output_role,
                   args.period, args.transient_periods, args.resample,
                   {"mach": args.mach_tol, "altitude": args.altitude_tol}, args.allow_unsteady)
    return mf, run


def run(args):
    """Run the test; JSON summary."""
    import warnings

    from lpv_design.validation import frequency as F
    from lpv_design.validation.data import DataWarning
    from lpv_design.validation.offline import frozen_for_run

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", DataWarning)
        mf, rn = load(args, args.bag)
    for w in caught:
        sys.stderr.write(f"warning: {w.message}\n")
    fm = frozen_for_run(mf.lft, rn, args.output)
    fd = rn.fd
    if args.weights:
        from lpv_design.validation.weights import read_weights

        wf = read_weights(args.weights)
        wdelta, wnoise = wf.delta_weight(fd.omega), wf.noise_bound(fd)
        source = f"weights file {args.weights}"
    else:
        if not args.delta_bound >= 0:
            raise LPVError(f"--delta-bound={args.delta_bound} must be >= 0")
        if not args.noise_gain > 0:
            raise LPVError(f"--noise-gain={args.noise_gain} must be > 0")
        c = F.noise_coverage(fd.omega.size, args.alpha, fd.Y.shape[1])
        wdelta = args.delta_bound
        wnoise = args.noise_gain * c * F.smooth_sigma(F.noise_sigma(fm, fd))
        source = (f"|W_Delta| = {args.delta_bound:g}; noise bound = {args.noise_gain:g} x "
                  f"{c:.3f} (coverage alpha {args.alpha:g}) x noise std estimated from the "
                  f"period-to-period scatter of the nominal-model residual")
    if not np.isfinite(np.asarray(wnoise, float)).all():
        raise DataError("noise level not estimable (fewer than 2 averaged periods)")
    sys.stderr.write(f"validate: {fd.omega.size} frequencies "
                     f"{fd.omega.min():.3g}..{fd.omega.max():.3g} rad/s, {fd.n_periods} periods\n")
    res = F.validate(fm, fd, wdelta=wdelta, wnoise=wnoise, structure=args.structure, tol=args.tol)
    out = res.summary()
    out["notes"] = list(rn.notes) + [source] + [n for n in res.notes if n not in rn.notes]
    out["schedule"] = rn.schedule
    out["schedule_spread"] = rn.spread
    out["period_s"] = fd.period * fd.dt
    out["n_frequencies"] = int(fd.omega.size)
    if args.plot:
        from lpv_design.validation.plot import plot_gamma

        plot_gamma(res, args.plot, title=f"{mf.name}: {'invalidated' if res.invalidated else 'not invalidated'}")
        out["plot"] = args.plot
    return out
