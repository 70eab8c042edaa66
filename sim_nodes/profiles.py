"""Pitch-rate command profiles (pure functions of time; used by ``pilot_node``).

Every profile is ``0`` before ``start_s`` and returns rad/s:

``step``       ``amplitude`` for ``t >= start_s``.
``doublet``    ``+amplitude`` on ``[start, start + width)``, ``-amplitude`` on
               ``[start + width, start + 2 width)``, then 0.
``ramp``       rises linearly from 0 to ``amplitude`` over ``width`` s, then holds.
``multisine``  ``amplitude * sum_i sin(2 pi f_i (t - start) + phi_i) / sqrt(n)``
               for ``start <= t < start + width`` (Schroeder phases
               ``phi_i = -pi i (i - 1) / n``), 0 outside.
``csv``        linear interpolation of a two-column file ``t [s], value [rad/s]``
               (``#`` comments and one header line allowed), holding the end
               values; ``start_s`` shifts it in time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lpv_design.errors import DataError
from lpv_design.validation.excitation import Excitation, common_period

KINDS = ("step", "doublet", "ramp", "multisine", "csv")


@dataclass(frozen=True)
class Profile:
    """A pitch-rate command profile (see module docstring).

    Parameters
    ----------
    kind : {"step", "doublet", "ramp", "multisine", "csv"}
    amplitude : float, rad/s
    start_s : float, s
    width_s : float, s
        Doublet half-period, ramp rise time, multisine duration.
    frequencies_hz : tuple of float
        Multisine only.
    table : tuple of (t, value) pairs
        CSV only (already loaded).
    """

    kind: str = "step"
    amplitude: float = 0.0
    start_s: float = 1.0
    width_s: float = 1.0
    frequencies_hz: tuple = ()
    table: tuple = ()

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"profile kind must be one of {KINDS}, got {self.kind!r}")
        for name in ("amplitude", "start_s", "width_s"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"profile {name} must be finite, got {getattr(self, name)!r}")
        if self.kind in ("doublet", "ramp", "multisine") and not self.width_s > 0:
            raise ValueError(f"profile width_s must be > 0 for {self.kind}, got {self.width_s!r}")
        if self.kind == "multisine":
            if not self.frequencies_hz or not all(f > 0 and math.isfinite(f)
                                                  for f in self.frequencies_hz):
                raise ValueError(f"multisine needs positive frequencies_hz, got "
                                 f"{self.frequencies_hz!r}")
        if self.kind == "csv":
            if len(self.table) < 1:
                raise ValueError("csv profile needs a non-empty table")
            ts = [p[0] for p in self.table]
            if any(b <= a for a, b in zip(ts, ts[1:])):
                raise ValueError("csv profile times must be strictly increasing")

    def __call__(self, t):
        """Command at time ``t`` [s], rad/s."""
        tau = float(t) - self.start_s
        a = self.amplitude
        k = self.kind
        if k == "csv":
            ts = [p[0] for p in self.table]
            vs = [p[1] for p in self.table]
            return float(np.interp(tau, ts, vs))
        if tau < 0.0:
            return 0.0
        if k == "step":
            return a
        w = self.width_s
        if k == "doublet":
            return a if tau < w else (-a if tau < 2.0 * w else 0.0)
        if k == "ramp":
            return a * min(tau / w, 1.0)
        if tau >= w:
            return 0.0
        n = len(self.frequencies_hz)
        return a * sum(math.sin(2.0 * math.pi * f * tau - math.pi * i * (i - 1) / n)
                       for i, f in enumerate(self.frequencies_hz, start=1)) / math.sqrt(n)

    def excitation(self, signal="/pilot/pitch_rate_cmd"):
        """The ``lpv-excitation/1`` description of a periodic multisine, else ``None``.

        Periodic when the frequencies have a common period
        (:func:`lpv_design.validation.excitation.common_period`); ``signal``
        names the topic the profile is published on.
        """
        if self.kind != "multisine":
            return None
        T = common_period(self.frequencies_hz)
        if T is None:
            return None
        return Excitation(signal, self.amplitude, self.start_s, self.width_s,
                          tuple(self.frequencies_hz), T)

    def sample(self, times):
        """Vectorised convenience: ``[self(t) for t in times]`` as an array."""
        return np.array([self(t) for t in np.asarray(times, dtype=float)])


def read_csv_table(path):
    """Two-column ``t, value`` table from a CSV file.

    Raises
    ------
    DataError
        Missing file, non-numeric rows, wrong column count, non-increasing time
        (names the file and the line).
    """
    p = Path(path)
    try:
        lines = p.read_text().splitlines()
    except OSError as exc:
        raise DataError(f"{path}: cannot read profile CSV: {exc.strerror or exc}") from None
    rows = []
    for i, line in enumerate(lines, start=1):
        s = line.split("#", 1)[0].strip()
        if not s:
            continue
        parts = [x.strip() for x in s.split(",")]
        if len(parts) != 2:
            raise DataError(f"{path}:{i}: expected 2 columns 't, value', got {len(parts)}")
        try:
            t, v = float(parts[0]), float(parts[1])
        except ValueError:
            if not rows and i == next(j for j, ln in enumerate(lines, 1)
                                      if ln.split("#", 1)[0].strip()):
                continue   # header line
            raise DataError(f"{path}:{i}: not numbers: {s!r}") from None
        if not (math.isfinite(t) and math.isfinite(v)):
            raise DataError(f"{path}:{i}: values must be finite, got {s!r}")
        if rows and t <= rows[-1][0]:
            raise DataError(f"{path}:{i}: time {t} is not after {rows[-1][0]}")
        rows.append((t, v))
    if not rows:
        raise DataError(f"{path}: no data rows")
    return tuple(rows)


def make_profile(kind, amplitude=0.0, start_s=1.0, width_s=1.0, frequencies_hz=(),
                 csv_file=""):
    """Build a :class:`Profile`; ``csv_file`` is read for ``kind="csv"``."""
    table = read_csv_table(csv_file) if kind == "csv" else ()
    return Profile(kind, float(amplitude), float(start_s), float(width_s),
                   tuple(float(f) for f in frequencies_hz), table)
