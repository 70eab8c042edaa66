"""Figures quoted in docs/*.md are what the code gives today.

Each check finds a sentence of a doc by a regular expression whose groups are the quoted
numbers and compares every quoted number with the value computed here: they must agree to
the precision quoted (half a unit of the last digit written). A doc edited to another
number, or code that changes the figure, fails the check. (README.md, docs/dkd.md and
docs/rate_bounded_curve.md have their own checks.)
"""

from __future__ import annotations

import re
from decimal import Decimal
from pathlib import Path

import numpy as np
import pytest

DOCS = Path(__file__).resolve().parents[1] / "docs"


def quoted(doc, pattern):
    """The numbers (as written) captured by ``pattern`` in ``docs/<doc>``, whitespace-folded."""
    text = re.sub(r"\s+", " ", (DOCS / doc).read_text())
    m = re.search(pattern, text)
    assert m, f"docs/{doc}: no text matches {pattern!r} (reworded? update this check)"
    return m.groups()


def agrees(written, value):
    """``value`` rounds to ``written`` (half a unit of its last digit, e.g. 0.095 -> 5e-4)."""
    exp = Decimal(written).as_tuple().exponent
    return abs(float(written) - value) <= 0.5 * 10.0 ** exp * (1 + 1e-9)


def check(doc, pattern, values):
    got = quoted(doc, pattern)
    assert len(got) == len(values), (doc, got)
    bad = [(w, v) for w, v in zip(got, values) if not agrees(w, v)]
    assert not bad, f"docs/{doc}: quoted vs computed {bad} (pattern {pattern!r})"


def test_handling_reference_model_figures():
    """docs/handling.md: the paper's reference model 16/(s²+4s+16) at M 0.6 / 15000 ft."""
    from scipy import signal

    from lpv_design.handling import handling_qualities, true_airspeed_fps
    from lpv_design.units import FT

    t = np.arange(0.0, 10.0, 1e-3)
    _, q = signal.step(([16.0], [1.0, 4.0, 16.0]), T=t)
    a = handling_qualities(t, q, mach=0.6, altitude_m=15000 * FT)
    vt = true_airspeed_fps(0.6, 15000 * FT)
    assert a.level == 1
    check("handling.md", r"`16/\(s²\+4s\+16\)` gives t1 = ([\d.]+) s, Δq2/Δq1 = ([\d.]+), "
          r"Δt = ([\d.]+) s \(Level 1 at M 0\.6, 15000 ft: VT = (\d+) ft/s, Δt window "
          r"\[([\d.]+), ([\d.]+)\] s\)",
          [a.metrics.t1, a.metrics.dq2_dq1, a.metrics.dt, vt, 9.0 / vt, 500.0 / vt])


def test_handling_limit_table():
    """docs/handling.md: the Level 1 / Level 2 limit table is lpv_design.handling.LIMITS."""
    from lpv_design.handling import LIMITS

    rows = {"t1 max": ("t1", r"([\d.]+) s \| ([\d.]+) s"),
            "Δq2/Δq1 max": ("dq2_dq1", r"([\d.]+) \| ([\d.]+)"),
            "Δt max": ("dt_max", r"([\d.]+)/VT \| ([\d.]+)/VT"),
            "Δt min": ("dt_min", r"([\d.]+)/VT \| ([\d.]+)/VT")}
    for label, (key, cells) in rows.items():
        _, l1, l2 = LIMITS[key]
        check("handling.md", re.escape(f"| {label} | ") + cells + r" \|", [l1, l2])


@pytest.mark.parametrize("written, value, ok", [("0.095", 0.0953, True), ("0.095", 0.0956, False),
                                                 ("634", 634.4, True), ("634", 635.0, False)])
def test_the_precision_rule_can_fail(written, value, ok):
    assert agrees(written, value) is ok


N = r"(-?[\d.]+)"


@pytest.mark.parametrize("xcg, label", [(0.30, "xcg 0.30: alpha, throttle, elevator"),
                                        (0.35, "xcg 0.35"), (0.38, "xcg 0.38")])
def test_f16_book_trims(xcg, label):
    """docs/f16_model.md: our trims of Table 3.6-3 (VT 502 ft/s, sea level)."""
    import math

    from lpv_design.models.f16 import F16Model
    from lpv_design.models.f16_trim import trim_level
    from lpv_design.units import FT

    tp = trim_level(F16Model(xcg), vt_mps=502 * FT, altitude_m=0.0)
    check("f16_model.md", re.escape(f"| Table 3.6-3, {label} | ") + rf"{N} rad, {N}, {N}° \(book",
          [tp.alpha_rad, tp.throttle, math.degrees(tp.elevator_rad)])


def test_f16_trim_command_line_and_short_period():
    """docs/f16_model.md: the `trim f16` example output and the short-period row."""
    from lpv_design.models.f16 import F16Model
    from lpv_design.models.f16_trim import short_period_at, trim_level
    from lpv_design.units import FT

    tp = trim_level(F16Model(0.30), mach=0.6, altitude_m=4572.0)
    check("f16_model.md", rf'\{{"alpha_rad": {N}, "throttle": {N}, "elevator_rad": {N},',
          [tp.alpha_rad, tp.throttle, tp.elevator_rad])
    _, sp = short_period_at(0.6, 15000 * FT, xcg=0.30)
    ev = np.linalg.eigvals([[sp.Z_alpha, sp.Z_q], [sp.M_alpha, sp.M_q]])
    ev = ev[np.argsort(-ev.imag)]
    check("f16_model.md", rf"M 0\.6 / 15000 ft, xcg 0\.30 \| Z_alpha {N}, M_alpha {N}, M_q {N}, "
          rf"Z_de {N}, M_de {N}, Z_q {N}; poles {N} ± {N}j",
          [sp.Z_alpha, sp.M_alpha, sp.M_q, sp.Z_de, sp.M_de, sp.Z_q, ev[0].real, ev[0].imag])
    _, sp35 = short_period_at(0.6, 15000 * FT, xcg=0.35)
    ev = np.sort(np.linalg.eigvals([[sp35.Z_alpha, sp35.Z_q], [sp35.M_alpha, sp35.M_q]]).real)
    check("f16_model.md", rf"same, xcg 0\.35 \| poles \+{N}, {N} \(statically", [ev[1], ev[0]])
