"""Validate an uncertain LFT model against a recorded run (frequency-domain test).

`lpv-design validate --model plant.yaml --bag run1/ --json` reads the
elevator command and pitch rate (and Mach/altitude) from a rosbag2 directory
(MCAP or SQLite3) or a CSV file. The hypothesis comes with the files: the
uncertainty bound from the model's blocks (`bound:`), a weights file
(--weights) or --delta-bound, never a default; the noise bound from the
sensor spec (model file `validation.noise_std` or the weights file) or a
model-free estimate from the data, the same for every candidate model. The
excitation (period, lines, active window) comes from the bag's
/pilot/excitation message when the stack recorded it, else --period or a
period detected from the input. A frozen model's stated operating point is
checked against the flight (scheduled models are frozen at the run means).
Per excited line gamma is the smallest scaling of the bounds that explains
the data; invalidated iff gamma > 1 + tol at some line. Real blocks are
tested as real (--structure auto), with the complex relaxation reported.
"""

from __future__ import annotations

import sys

import numpy as np

from lpv_design.errors import LPVError
from lpv_design.progress import progress_bar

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


#: SI units of the flight-data roles that describe a flight condition (docs/nodes.md topics)
ROLE_UNITS = {"mach": "1", "altitude": "m"}


def role_conditions(values):
    """``{role: v}`` of flight-condition roles -> ``{condition key: v}`` (``altitude_m``)."""
    from lpv_design.synthesis.closed_loop_hq import condition_key

    return {condition_key(k, ROLE_UNITS.get(k, "")): v for k, v in values.items()}


def add_data_arguments(parser):
    """Arguments shared by ``validate`` and ``weights``."""
    parser.add_argument("--model", required=True, help="lpv-lft/1 plant model with uncertainty blocks")
    parser.add_argument("--topics", nargs="*", default=[], metavar="ROLE=TOPIC",
                        help="topic per role (mach, altitude, pitch_rate, elevator_cmd); "
                             "defaults: the topics of docs/nodes.md")
    parser.add_argument("--input-role", default="elevator_cmd", help="data role of the model input")
    parser.add_argument("--output-role", default="pitch_rate", help="data role of the model output")
    parser.add_argument("--output", default=None, help="model output name (if it has several)")
    parser.add_argument("--period", type=float, default=None,
                        help="multisine period, s (default: the excitation recorded in the bag, "
                             "else detected from the input)")
    parser.add_argument("--transient-periods", type=int, default=1,
                        help="leading periods discarded as transient")
    parser.add_argument("--resample", type=float, default=None, metavar="DT",
                        help="resample all topics onto a DT-s grid (explicit; warns)")
    parser.add_argument("--mach-tol", type=float, default=None,
                        help="largest |Mach - mean| (scheduled model) or |Mach - operating "
                             "point| (frozen model); default: the model file's "
                             "validation.operating_tolerance, else 0.01")
    parser.add_argument("--altitude-tol", type=float, default=None,
                        help="same for altitude, m (default: the model file's, else 30)")
    parser.add_argument("--allow-unsteady", action="store_true",
                        help="accept a non-steady run or one off the model's operating point "
                             "(noted in the output)")
    parser.add_argument("--alpha", type=float, default=1e-3,
                        help="noise coverage: false-invalidation probability over all bins")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def configure(parser):
    """Add the ``validate`` arguments."""
    parser.add_argument("--bag", required=True, help="rosbag2 directory or CSV file")
    add_data_arguments(parser)
    parser.add_argument("--weights", default=None,
                        help="lpv-weights/1 file (W_Delta(s) and the noise std per sample)")
    parser.add_argument("--delta-bound", type=float, default=None,
                        help="explicit |W_Delta| for every block (default: the blocks' "
                             "'bound' in the model file; none given is an error)")
    parser.add_argument("--noise-source", choices=["auto", "spec", "data"], default="auto",
                        help="noise bound from the sensor spec (model file validation.noise_std "
                             "or weights file) or model-free from the data; auto: the spec "
                             "when stated")
    parser.add_argument("--noise-gain", type=float, default=1.0,
                        help="noise bound = gain x coverage x noise std")
    parser.add_argument("--structure", choices=["auto", "full", "structured"], default="auto",
                        help="auto: the model's blocks when one is real (real parameters "
                             "judged as real), else one full complex block")
    parser.add_argument("--tol", type=float, default=1e-3, help="invalidated iff gamma > 1 + tol")
    parser.add_argument("--plot", default=None, help="save gamma(omega) figure to this file")


def tolerances(args, model_file):
    """Flight-condition tolerances: CLI, else the model file's, else the defaults."""
    from lpv_design.validation.offline import STEADY_TOL

    tol = dict(STEADY_TOL)
    tol.update((model_file.validation or {}).get("operating_tolerance", {}))
    for role, value in (("mach", args.mach_tol), ("altitude", args.altitude_tol)):
        if value is not None:
            if not value > 0:
                raise LPVError(f"--{role}-tol={value} must be > 0")
            tol[role] = value
    return tol


def load(args, bag):
    """Model file and the prepared run (excitation, condition checks)."""
    from lpv_design.io import read_lft
    from lpv_design.validation.offline import load_run

    mf = read_lft(args.model)
    point = (mf.validation or {}).get("operating_point")
    run = load_run(bag, mf.lft, parse_topics(args.topics), args.input_role, args.output_role,
                   args.period, args.transient_periods, args.resample, tolerances(args, mf),
                   args.allow_unsteady, point)
    return mf, run


def run(args):
    """Run the test; JSON summary."""
    import warnings

    from lpv_design.validation import frequency as F
    from lpv_design.validation.data import DataWarning
    from lpv_design.validation.hypothesis import hypothesis
    from lpv_design.validation.offline import frozen_for_run

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", DataWarning)
        mf, rn = load(args, args.bag)
    for w in caught:
        sys.stderr.write(f"warning: {w.message}\n")
    hyp = hypothesis(mf, args.weights, args.delta_bound, args.noise_source, args.noise_gain,
                     args.alpha)
    fm = frozen_for_run(mf.lft, rn, args.output)
    fd = rn.fd
    wdelta = hyp.delta_weight(fd.omega, [b.name for b in fm.structure])
    wnoise, noise_text = hyp.noise_weight(fd, list(fm.outputs))
    sys.stderr.write(f"validate: {fd.omega.size} frequencies "
                     f"{fd.omega.min():.3g}..{fd.omega.max():.3g} rad/s, {fd.n_periods} periods\n")
    structure = args.structure
    if structure == "auto" and hyp.structure is not None:
        structure = hyp.structure            # a weights file states the structure it bounds
    bar = progress_bar(fd.omega.size, "validate: frequencies")
    try:
        res = F.validate(fm, fd, wdelta=wdelta, wnoise=wnoise, structure=structure, tol=args.tol,
                         bar=bar)
    finally:
        bar.close()
    out = res.summary()
    out["frequencies_rad_s"] = out.pop("frequencies")
    out["inconclusive_frequencies_rad_s"] = out.pop("inconclusive_frequencies")
    out["notes"] = list(rn.notes) + [f"uncertainty bound: {hyp.delta_source}",
                                     f"noise bound: {noise_text}"] + \
        [n for n in res.notes if n not in rn.notes]
    out.update(hyp.summary())
    out["noise_bound"] = [float(x) for x in np.asarray(wnoise)[:, 0]]
    out["noise_description"] = noise_text
    out["excitation"] = rn.excitation
    out["flight_condition"] = role_conditions(rn.condition)
    out["schedule"] = role_conditions(rn.schedule)
    out["schedule_spread"] = role_conditions(rn.spread)
    out["period_s"] = fd.period * fd.dt
    out["n_frequencies"] = int(fd.omega.size)
    worst = int(np.argmax(res.gamma))
    out["worst_frequency_rad_s"] = float(fd.omega[worst])
    out["files"] = {"figures": []}
    if args.plot:
        from lpv_design.validation.plot import plot_gamma

        plot_gamma(res, args.plot, title=f"{mf.name}: {'invalidated' if res.invalidated else 'not invalidated'}")
        out["files"]["figures"].append(str(args.plot))
    return out
