"""The ``lpv-design`` argument parser, built from the sub-command modules of this package.

Each sub-command module exposes ``NAME``, ``configure(parser)`` and ``run(args)``
(:mod:`lpv_design.cli`); modules without ``NAME`` (shared options) are skipped.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys

from lpv_design import commands

__all__ = ["build_parser", "EXIT_USAGE"]

EXIT_USAGE = 2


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
