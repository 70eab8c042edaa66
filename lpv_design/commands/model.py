"""Build a named LPV model and write it as an lpv-lft/1 file.

Models: ``f16-paper`` (the paper's short-period polynomials). Other
problems register themselves in :data:`BUILDERS`.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from lpv_design.errors import LPVError
from lpv_design.io import write_lft
from lpv_design.summary import lft_summary

NAME = "model"


def _f16_paper(args):
    from lpv_design.problems import f16_pitch

    lft = f16_pitch.paper_lpv_model()
    return lft, {"max_eval_error": f16_pitch.max_eval_error(lft),
                 "lower_bound_order": 5, "naive_order": f16_pitch.naive_order()}, {
        "source": "paper 1 polynomial fits (docs/f16_model.md)"}


def _f16_nonlinear(args):
    from lpv_design.problems import f16_nonlinear

    return f16_nonlinear.build_model(args)


def _hl20(args):
    from lpv_design.problems import hl20_longitudinal

    return hl20_longitudinal.build_model(args)


#: model name -> builder(args) -> (LFTSystem, extra summary dict, meta dict)
BUILDERS = {"f16-paper": _f16_paper, "f16-nonlinear": _f16_nonlinear, "hl20": _hl20}


def _degrees(text):
    try:
        a, b = (int(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--degrees wants two integers 'A,B', got {text!r}")
    return a, b


def configure(parser):
    parser.add_argument("name", choices=sorted(BUILDERS), help="which model to build")
    parser.add_argument("--out", required=True, help="output lpv-lft/1 file")
    parser.add_argument("--xcg", type=float, default=0.30,
                        help="F-16 centre of gravity (fraction of MAC), f16-nonlinear only")
    parser.add_argument("--fit-order", type=int, choices=(2, 3), default=3,
                        help="polynomial order in Mach, hl20 only")
    parser.add_argument("--degrees", type=_degrees, metavar="A,B",
                        help="f16-nonlinear only: fit every coefficient with all monomials "
                             "dM^a dh^b, a <= A, b <= B (default: the paper's forms)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def run(args):
    if args.degrees is not None and args.name != "f16-nonlinear":
        raise LPVError(f"--degrees applies to f16-nonlinear only, not {args.name!r}")
    print(f"building model {args.name} ...", file=sys.stderr)
    lft, extra, meta = BUILDERS[args.name](args)
    meta = {"created_by": "lpv-design " + " ".join(sys.argv[1:]), **meta}
    trim = meta.pop("trim", None)  # operating-point schedule, stored as the file's `trim`
    meta.update({k: v for k, v in extra.items() if np.isscalar(v)})
    write_lft(args.out, lft, kind="model", name=args.name.replace("-", "_"), trim=trim,
              meta=meta)
    return {**lft_summary(lft, "model"), **extra, "files": {"model": str(args.out)}}
