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

import argparse
import importlib
import json
import pkgutil
import sys

import numpy as np

from lpv_design import commands
from lpv_design.errors import LPVError

EXIT_USAGE = 2
#: a design finished (files written, result printed) but missed ``--require-mu-below``
EXIT_GOAL = 3


class _Parser(argparse.ArgumentParser):
    """Argument parser whose errors are one line and exit status 2."""

    def error(self, message):
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(EXIT_USAGE)


def _command_modules():
    """The sub-command modules (those with a ``NAME``; shared option modules have none)."""
    names = sorted(m.name for m in pkgutil.iter_modules(commands.__path__))
    mods = [importlib.import_module(f"{commands.__name__}.{n}") for n in names]
    return [m for m in mods if hasattr(m, "NAME")]


def build_parser():
    """Return the full ``lpv-design`` argument parser (used by the docs too)."""
    parser = _Parser(prog="lpv-design",
                     description="LFT/LPV gain-scheduled flight-control design toolchain")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for module in _command_modules():
        p = sub.add_parser(module.NAME, help=(module.__doc__ or "").strip().splitlines()[0],
                           description=(module.__doc__ or "").strip())
        module.configure(p)
        p.set_defaults(_run=module.run)
    return parser


def _jsonable(value):
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        return value.item()
    if isinstance(value, complex):
        return {"re": value.real, "im": value.imag}
    return value


def _fmt(value):
    """Human-readable scalar: floats to 4 significant digits, lists and dicts compact."""
    if isinstance(value, bool) or value is None:
        return str(value)
    if isinstance(value, float):
        text = f"{value:.4g}"
        return f"{value:.0f}" if "e+" in text and abs(value) < 1e9 else text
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
    from lpv_design.commands.problem_options import GoalNotMet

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
    result = _jsonable(result or {})
    if getattr(args, "json", False):
        sys.stdout.write(json.dumps(result) + "\n")
    else:
        _print_human(result)
    return status


if __name__ == "__main__":
    sys.exit(main())
