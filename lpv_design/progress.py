"""Progress bars for long commands: tqdm on stderr, so ``--json`` on stdout stays clean."""

from __future__ import annotations

import sys

from tqdm import tqdm

__all__ = ["progress_bar"]


def progress_bar(total: int, label: str, stream=None) -> tqdm:
    """A tqdm bar of ``total`` steps labelled ``label``, drawn on ``stream`` (default stderr).

    Advance it with ``bar.update(n)`` and say what runs with ``bar.set_postfix_str(text)``;
    ``bar.close()`` ends the line. Never pass ``sys.stdout``: the CLI's JSON goes there.
    """
    return tqdm(total=max(int(total), 1), desc=label, file=stream or sys.stderr, unit="step",
                dynamic_ncols=True, leave=True)
