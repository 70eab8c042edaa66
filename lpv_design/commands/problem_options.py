"""Command-line options shared by the design commands: problem, model, weights, envelope, goal.

Not a sub-command (no ``NAME``). The numerics behind the options live in
:mod:`lpv_design.problems.design_sources`.
"""

from __future__ import annotations

import math
import sys

from lpv_design.errors import LPVError

__all__ = ["add_problem_option", "add_source_options", "add_envelope_options",
           "add_design_source_options", "add_goal_option", "add_override_option",
           "design_sources", "load_design", "recorded_sources", "report_sources", "check_goal",
           "GoalNotMet", "positive", "at_least", "add_executor_options"]


class GoalNotMet(LPVError):
    """``--require-mu-below`` was not met; ``result`` is the command's full result."""

    def __init__(self, message, result):
        super().__init__(message)
        self.result = result


def add_problem_option(parser, required=False, help_extra=""):
    """``--problem NAME|FILE`` (a shipped problem or an lpv-problem/1 file)."""
    from lpv_design.problems.problem_file import problem_names

    parser.add_argument("--problem", metavar="NAME|FILE", required=required,
                        help=f"design problem: a shipped name ({', '.join(problem_names())}) or "
                             f"an lpv-problem/1 file (docs/problems.md){help_extra}")


def add_design_source_options(parser):
    """``--problem NAME|FILE`` | ``--plant FILE`` (one required), ``--model``, ``--weights``, envelope."""
    src = parser.add_mutually_exclusive_group(required=True)
    add_problem_option(src)
    src.add_argument("--plant", metavar="FILE",
                     help="lpv-lft/1 generalized_plant file (already weighted) instead of a problem")
    add_source_options(parser)
    add_envelope_options(parser, "with --problem: design for ")


def add_override_option(parser):
    """``--override``: explicit options may contradict the controller's design record."""
    parser.add_argument("--override", action="store_true",
                        help="let --problem/--model/--weights/--envelope-*/--rate-bounds replace "
                             "what the controller file records (otherwise a contradiction is an "
                             "error)")


def add_source_options(parser, what="the problem's"):
    """``--model FILE``, ``--weights FILE`` replacing ``what`` model/weights."""
    parser.add_argument("--model", metavar="FILE",
                        help=f"LPV aircraft model file (lpv-lft/1) instead of {what} model")
    parser.add_argument("--weights", metavar="FILE",
                        help=f"design weights file (lpv-design-weights/1) instead of {what} "
                             f"weights; an lpv-weights/1 file from `lpv-design weights` replaces "
                             f"only the uncertainty weight")


def add_envelope_options(parser, what="design for "):
    """``--envelope-fraction C`` | ``--envelope-box NAME=LO:HI,...`` (exclusive, default None)."""
    env = parser.add_mutually_exclusive_group()
    env.add_argument("--envelope-fraction", type=float, default=None, metavar="C",
                     help=what + "the scheduling ranges shrunk to C times their half ranges "
                          "around the centre (0 < C <= 1; default: the problem's envelope)")
    env.add_argument("--envelope-box", metavar="NAME=LO:HI,...", default=None,
                     help=what + "a sub-box of the scheduling ranges in the blocks' units, e.g. "
                          "mach=0.4:0.62,altitude=1524:4389; unnamed blocks keep their range")


def add_goal_option(parser):
    """``--require-mu-below X``: exit status 3 when the μ peak is not below X."""
    parser.add_argument("--require-mu-below", type=float, metavar="X", default=None,
                        help="exit with status 3 (result still printed and files written) when "
                             "the robust-performance μ peak is not below X (e.g. 1)")


def add_executor_options(parser, what):
    """``--workers N`` | ``--scheduler ADDRESS`` (exclusive; :func:`lpv_design.sweep.run_tasks`).

    ``what`` says what runs as independent tasks, e.g. "design the patches". The command
    checks ``--workers`` with :func:`at_least`.
    """
    ex = parser.add_mutually_exclusive_group()
    ex.add_argument("--workers", type=int, default=None, metavar="N",
                    help=f"{what} on N local worker processes (Dask LocalCluster; same results "
                         f"as serial; docs/sweeps.md)")
    ex.add_argument("--scheduler", metavar="ADDRESS",
                    help=f"{what} on the Dask cluster at ADDRESS, e.g. tcp://10.0.0.5:8786 "
                         f"(docs/sweeps.md)")


def _explicit(args):
    """The source options given on the command line (None where not given)."""
    return {"model_file": getattr(args, "model", None),
            "weights_file": getattr(args, "weights", None),
            "fraction": getattr(args, "envelope_fraction", None),
            "box": getattr(args, "envelope_box", None),
            "rate_bounds": getattr(args, "rate_bounds", None)}


def design_sources(args):
    """:class:`DesignSources` for a design command from ``--problem`` and its replacements."""
    from lpv_design.problems.design_sources import sources_from_problem

    src = sources_from_problem(args.problem, **_explicit(args))
    report_sources(args, src)
    return src


def load_design(args):
    """``(plant, source record, trim, name)`` for ``--problem`` (with replacements) or ``--plant``.

    A problem's rate bounds become ``args.rate_bounds`` when the option is not given.
    """
    from lpv_design.io import read_lft
    from lpv_design.problems.problem_file import file_digest
    from lpv_design.synthesis.plant import read_plant

    if getattr(args, "plant", None):
        given = [o for o, v in (("--model", args.model), ("--weights", args.weights),
                                ("--envelope-fraction", getattr(args, "envelope_fraction", None)),
                                ("--envelope-box", getattr(args, "envelope_box", None)))
                 if v is not None]
        if given:
            raise LPVError(f"{'/'.join(given)} apply to --problem only (a plant file already "
                           f"contains its model, weights and envelope)")
        f = read_lft(args.plant)
        return (read_plant(args.plant), {"plant_file": args.plant,
                                         "plant_sha256": file_digest(args.plant)}, f.trim,
                f.name or "plant")
    src = design_sources(args)
    if getattr(args, "rate_bounds", None) is None and src.rate_bounds is not None:
        args.rate_bounds = src.rate_bounds
        print(f"{args.command}: rate bounds {src.rate_bounds} from {src.problem.path}",
              file=sys.stderr)
    return src.plant(), src.record(), src.trim, src.problem.name.replace("-", "_")


def recorded_sources(args, meta, controller_path):
    """:class:`DesignSources` of a controller file's record, checked against the options."""
    from lpv_design.problems.design_sources import sources_from_record

    src = sources_from_record(meta, controller_path, problem=getattr(args, "problem", None),
                              override=getattr(args, "override", False), **_explicit(args))
    report_sources(args, src)
    return src


def report_sources(args, src):
    """One stderr line per replaced entry and note (nothing is replaced silently)."""
    for key, value in src.replaced.items():
        print(f"{args.command}: {key}: {value} replaces the file's {key}", file=sys.stderr)
    for note in src.notes:
        print(f"{args.command}: note: {note}", file=sys.stderr)


def check_goal(args, result, mu_peak):
    """Set ``robust_performance``, warn when μ >= 1, enforce ``--require-mu-below``.

    Returns ``result`` (with ``robust_performance``); raises :class:`GoalNotMet`
    when ``--require-mu-below X`` is given and ``mu_peak >= X`` (or not finite).
    """
    ok = mu_peak is not None and math.isfinite(mu_peak) and mu_peak < 1.0
    result["robust_performance"] = bool(ok)
    if not ok:
        print(f"{args.command}: warning: robust performance NOT achieved: μ peak "
              f"{mu_peak:.4g} >= 1 (see docs/mu.md)", file=sys.stderr)
    goal = getattr(args, "require_mu_below", None)
    if goal is not None and not (mu_peak is not None and mu_peak < goal):
        raise GoalNotMet(f"μ peak {mu_peak:.4g} is not below --require-mu-below {goal:g}", result)
    return result


def positive(option, value, upper=None):
    """``value`` if ``0 < value (<= upper)`` and finite, else LPVError naming ``option``."""
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0
            and (upper is None or value <= upper)):
        lim = f"0 < {option} <= {upper:g}" if upper is not None else f"{option} > 0"
        raise LPVError(f"{option}={value!r}: need {lim}")
    return value


def at_least(option, value, lower):
    """``value`` if ``value >= lower``, else LPVError naming ``option`` and the limit."""
    if value < lower:
        raise LPVError(f"{option}={value!r} must be >= {lower}")
    return value
