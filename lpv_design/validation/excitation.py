"""Excitation metadata that travels with a recorded flight (``lpv-excitation/1``).

The pilot publishes what it excites on :data:`EXCITATION_TOPIC`
(``std_msgs/msg/String``, one JSON object, stamped at the start of the
excitation); recorders store that message in the rosbag2 next to the flight
topics, and ``lpv-design validate`` takes the period and the excited lines
from it instead of guessing them from the data::

    {"format": "lpv-excitation/1", "kind": "multisine",
     "signal": "/pilot/pitch_rate_cmd", "amplitude": 0.02,
     "start_s": 0.0, "width_s": 1000000.0,
     "frequencies_hz": [0.2, 0.4, ...], "period_s": 5.0}

``start_s`` and ``width_s`` are in the pilot's own time; the active window
in a recording starts at the message's time stamp and lasts ``width_s``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

import numpy as np

from lpv_design.errors import DataError

FORMAT = "lpv-excitation/1"
EXCITATION_TOPIC = "/pilot/excitation"
STRING = "std_msgs/msg/String"


def common_period(frequencies_hz, max_period_s=600.0, tol=1e-6):
    """Smallest ``T <= max_period_s`` [s] with every ``f_i T`` an integer, or ``None``.

    ``T`` is searched as ``k / min(f)``; ``f_i T`` must be within ``tol``
    cycles of an integer.
    """
    f = np.asarray(frequencies_hz, float)
    if f.size == 0 or not np.all(f > 0):
        return None
    f0 = float(f.min())
    for k in range(1, int(max_period_s * f0) + 1):
        T = k / f0
        x = f * T
        if np.all(np.abs(x - np.round(x)) <= tol):
            return T
    return None


@dataclass(frozen=True)
class Excitation:
    """A periodic multisine excitation (see module docstring). SI units."""

    signal: str
    amplitude: float
    start_s: float
    width_s: float
    frequencies_hz: tuple
    period_s: float
    kind: str = "multisine"

    def to_dict(self):
        return {"format": FORMAT, "kind": self.kind, "signal": self.signal,
                "amplitude": float(self.amplitude), "start_s": float(self.start_s),
                "width_s": float(self.width_s),
                "frequencies_hz": [float(x) for x in self.frequencies_hz],
                "period_s": float(self.period_s)}

    def to_json(self):
        return json.dumps(self.to_dict())

    def lines(self, dt):
        """``(N, bins)``: period in samples of ``dt`` and the excited DFT bins.

        Raises
        ------
        DataError
            The period is not a whole number of samples, or a line is at or
            above the Nyquist frequency.
        """
        N = int(round(self.period_s / dt))
        if N < 4 or abs(N * dt - self.period_s) > 1e-6 * self.period_s:
            raise DataError(f"excitation period {self.period_s:g} s is not a whole number of "
                            f"{dt:g} s samples")
        bins = np.round(np.asarray(self.frequencies_hz) * self.period_s).astype(int)
        if bins.min() < 1 or bins.max() > (N - 1) // 2:
            raise DataError(f"excitation lines {self.frequencies_hz} Hz reach the Nyquist "
                            f"frequency {0.5 / dt:g} Hz of the data")
        return N, np.unique(bins)


def from_dict(d, source="excitation"):
    """Validate a decoded ``lpv-excitation/1`` object.

    Raises
    ------
    DataError
        Naming ``source`` and the field.
    """
    if not isinstance(d, dict):
        raise DataError(f"{source}: expected a JSON object, got {type(d).__name__}")
    if d.get("format") != FORMAT:
        raise DataError(f"{source}: field 'format': expected {FORMAT!r}, got {d.get('format')!r}")
    if d.get("kind") != "multisine":
        raise DataError(f"{source}: field 'kind': only 'multisine' excitations are periodic, "
                        f"got {d.get('kind')!r}")
    out = {}
    for key in ("amplitude", "start_s", "width_s", "period_s"):
        v = d.get(key)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise DataError(f"{source}: field {key!r}: expected a finite number, got {v!r}")
        out[key] = float(v)
    if not (out["width_s"] > 0 and out["period_s"] > 0):
        raise DataError(f"{source}: fields 'width_s' and 'period_s' must be > 0")
    f = d.get("frequencies_hz")
    if not isinstance(f, list) or not f or not all(
            isinstance(x, (int, float)) and not isinstance(x, bool) and x > 0 for x in f):
        raise DataError(f"{source}: field 'frequencies_hz': expected a list of positive "
                        f"numbers, got {f!r}")
    T = out["period_s"]
    x = np.asarray(f, float) * T
    if np.any(np.abs(x - np.round(x)) > 1e-6):
        raise DataError(f"{source}: field 'frequencies_hz': not all multiples of "
                        f"1/period_s = {1 / T:g} Hz")
    sig = d.get("signal")
    if not isinstance(sig, str):
        raise DataError(f"{source}: field 'signal': expected a topic name, got {sig!r}")
    return Excitation(sig, out["amplitude"], out["start_s"], out["width_s"],
                      tuple(float(v) for v in f), T)


def from_json(text, source="excitation"):
    """:func:`from_dict` of a JSON string."""
    try:
        d = json.loads(text)
    except json.JSONDecodeError as exc:
        raise DataError(f"{source}: not valid JSON ({exc.msg})") from None
    return from_dict(d, source)
