"""``lpv-design`` command-line entry point.

Every sub-command lives in its own module under :mod:`lpv_design.commands`
and exposes three names:

``NAME``
    the sub-command word, e.g. ``"model"``;
``configure(parser)``
    adds the sub-command's arguments to an :class:`argparse.ArgumentParser`;
``run(args) -> dict``
    does the work and returns a JSON-serialisable summary.

The entry point prints that summary as one JSON object with ``--json`` and
as ``key: value`` lines otherwise. Errors raised on purpose
(:class:`~lpv_design.errors.LPVError`) and bad arguments give a one-line
message on stderr and exit status 2, never a traceback.
"""

from __future__ import annotations

import json
import sys

from lpv_design.commands.parser import EXIT_USAGE, build_parser
from lpv_design.commands.problem_options import GoalNotMet
from lpv_design.errors import LPVError
from lpv_design.io import plain_data

#: a design finished (files written, result printed) but missed ``--require-mu-below``
EXIT_GOAL = 3


def _fmt(value):
    """Human-readable scalar: floats to 4 significant digits, lists and dicts compact."""
    if isinstance(value, bool) or value is None:
        return str(value)
    if isinstance(value, float):
        text = f"{value:.4g}"
        return f"{value:.0f}" if "e+" in text and abs(value) < 1e9 else text
    if isinstance(value, dict) and {"criterion", "bound", "value", "limit"} <= value.keys():
        # a missed criterion (docs/cli.md "JSON results": misses[].failed[])
        op = ">" if value["bound"] == "max" else "<"
        return f"{value['criterion']} {_fmt(value['value'])} {op} {_fmt(value['limit'])}"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k}: {_fmt(v)}" for k, v in value.items()) + "}"
    if isinstance(value, list):
        return "[" + ", ".join(_fmt(v) for v in value) + "]"
    return str(value)


def _print_table(rows, indent):
    """A list of dicts as an aligned table, one row per item (columns: every key seen)."""
    cols = []
    for row in rows:
        cols.extend(k for k in row if k not in cols)
    cells = [[_fmt(row.get(c, "")) if c in row else "" for c in cols] for row in rows]
    widths = [max(len(c), *(len(r[i]) for r in cells)) for i, c in enumerate(cols)]
    print(indent + "  ".join(c.ljust(w) for c, w in zip(cols, widths)).rstrip())
    for r in cells:
        print(indent + "  ".join(v.ljust(w) for v, w in zip(r, widths)).rstrip())


def _print_human(result, indent=""):
    for key, value in result.items():
        if isinstance(value, dict):
            print(f"{indent}{key}:")
            _print_human(value, indent + "  ")
        elif isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
            print(f"{indent}{key}:")
            _print_table(value, indent + "  ")
        else:
            print(f"{indent}{key}: {_fmt(value)}")


def _one_line(exc):
    return " ".join(str(exc).split()) or type(exc).__name__


def main(argv=None):
    """Run the CLI; returns the process exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    status = 0
    try:
        result = args._run(args)
    except GoalNotMet as exc:
        sys.stderr.write(f"lpv-design {args.command}: goal not met: {_one_line(exc)}\n")
        result, status = exc.result, EXIT_GOAL
    except (LPVError, ValueError) as exc:
        # ValueError: invalid argument values caught by the numerical code (e.g. xcg=nan)
        sys.stderr.write(f"lpv-design {args.command}: error: {_one_line(exc)}\n")
        return EXIT_USAGE
    except (OSError, KeyboardInterrupt) as exc:
        sys.stderr.write(f"lpv-design {args.command}: error: {exc}\n")
        return EXIT_USAGE
    result = plain_data(result or {})
    if getattr(args, "json", False):
        sys.stdout.write(json.dumps(result) + "\n")
    else:
        _print_human(result)
    return status


if __name__ == "__main__":
    sys.exit(main())
