"""The paper's F-16 VISTA short-period LPV model (paper 1, §3; docs/method.md §4).

``alpha_dot = Z_alpha alpha + q + Z_de de`` and
``q_dot = M_alpha alpha + M_q q + M_de de`` with the five coefficients
polynomial in Mach ``M`` and altitude ``h`` (ft, inside this module only).
The LFT uses ``delta_M = (M - 0.6) / 0.2`` and ``delta_h = (h - 15000 ft) /
10000 ft``; the altitude block is stated in metres (center 4572 m, half
range 3048 m), so files and ROS interfaces stay SI.

States ``(alpha [rad], q [rad/s])``, input ``elevator [rad]`` (positive
trailing edge down), outputs ``(q [rad/s], alpha [rad])``.
"""

from __future__ import annotations

import numpy as np

from lpv_design.lft import Block, LFTSystem, Signal
from lpv_design.modeling.polynomial import (lft_from_polynomial, naive_order as _naive,
                                            normalise_polynomial)
from lpv_design.units import FT
MACH_CENTER, MACH_HALF_RANGE = 0.6, 0.2
ALT_CENTER_FT, ALT_HALF_RANGE_FT = 15000.0, 10000.0
#: Design envelope (docs/method.md §4)
ENVELOPE = {"mach": (0.4, 0.8), "altitude_m": (5000.0 * FT, 25000.0 * FT)}
COEFFICIENT_NAMES = ("Z_alpha", "M_alpha", "M_q", "Z_de", "M_de")

# Physical polynomials: {(power of M, power of h[ft]): value}, docs/method.md §4.
PAPER_POLYNOMIALS = {
    "Z_alpha": {(0, 0): 2.20e-1, (0, 1): -4.10e-7, (1, 0): -2.60e+0, (1, 1): 5.15e-5},
    "M_alpha": {(0, 0): 1.71e+1, (0, 1): -8.07e-4, (1, 0): -6.84e+1, (1, 1): 3.31e-3,
                (2, 0): 5.62e+1, (2, 1): -2.92e-3},
    "M_q": {(0, 0): -2.28e-1, (0, 1): 7.06e-6, (1, 0): -2.12e+0, (1, 1): 4.86e-5},
    "Z_de": {(0, 0): -1.38e-3, (0, 1): 8.75e-8, (1, 0): -3.40e-1, (1, 1): 7.98e-6},
    "M_de": {(0, 0): -8.16e+0, (0, 1): 1.73e-4, (1, 0): 4.06e+1, (1, 1): -8.96e-4,
             (2, 0): -9.93e+1, (2, 1): 2.42e-3},
}

STATES = ("alpha", "q")
INPUTS = (Signal("elevator", "rad"),)
OUTPUTS = (Signal("q", "rad/s"), Signal("alpha", "rad"))


def scheduling_blocks():
    """The two scheduling blocks (Mach dimensionless, altitude in m)."""
    return (Block.scheduling("mach", MACH_CENTER, MACH_HALF_RANGE, "1"),
            Block.scheduling("altitude", ALT_CENTER_FT * FT, ALT_HALF_RANGE_FT * FT, "m"))


def paper_coefficients(mach, altitude_ft):
    """Direct evaluation of the five paper polynomials (the reference).

    Parameters
    ----------
    mach : float
    altitude_ft : float
        Altitude in ft (the paper's unit).

    Returns
    -------
    dict name -> float
        ``Z_alpha [1/s], M_alpha [1/s^2], M_q [1/s], Z_de [1/s], M_de [1/s^2]``.
    """
    return {name: sum(c * mach ** i * altitude_ft ** j for (i, j), c in poly.items())
            for name, poly in PAPER_POLYNOMIALS.items()}


def short_period_matrices(coeffs):
    """``(A, B, C, D)`` of the short-period model from the five coefficients."""
    A = np.array([[coeffs["Z_alpha"], 1.0], [coeffs["M_alpha"], coeffs["M_q"]]])
    B = np.array([[coeffs["Z_de"]], [coeffs["M_de"]]])
    C = np.array([[0.0, 1.0], [1.0, 0.0]])
    D = np.zeros((2, 1))
    return A, B, C, D


def short_period_template():
    """Block-free short-period system (names and shapes for the LFT construction)."""
    A, B, C, D = short_period_matrices(dict.fromkeys(COEFFICIENT_NAMES, 0.0))
    return LFTSystem(A, B, C, D, (), INPUTS, OUTPUTS, STATES)


def normalised_coefficients(polynomials, centers=(MACH_CENTER, ALT_CENTER_FT),
                            half_ranges=(MACH_HALF_RANGE, ALT_HALF_RANGE_FT)):
    """System-matrix polynomial in ``(delta_M, delta_h)`` from the five coefficient polynomials.

    Parameters
    ----------
    polynomials : dict name -> {(power of M, power of h): coefficient}
        Physical polynomials in Mach and altitude (in the unit that
        ``centers``/``half_ranges`` use for altitude; ft by default).

    Returns
    -------
    dict exponent tuple -> (4, 3) array
        Coefficients of ``[[A, B], [C, D]]`` (constant entries included).
    """
    template = short_period_template()
    position = {"Z_alpha": (0, 0), "M_alpha": (1, 0), "M_q": (1, 1), "Z_de": (0, 2),
                "M_de": (1, 2)}
    shape = template.system_matrix().shape
    physical = {}
    for name, poly in polynomials.items():
        for exps, value in poly.items():
            physical.setdefault(tuple(exps), np.zeros(shape))[position[name]] += value
    normalised = normalise_polynomial(physical, centers, half_ranges)
    constant = template.system_matrix()
    normalised[(0, 0)] = normalised.get((0, 0), np.zeros(shape)) + constant
    return normalised


def coefficient_lft(polynomials, **normalisation):
    """Reduced short-period LFT from physical coefficient polynomials (see above)."""
    return lft_from_polynomial(normalised_coefficients(polynomials, **normalisation),
                               scheduling_blocks(), short_period_template())


def paper_lpv_model():
    """The paper's short-period LPV model as a reduced LFT (``kind: model``)."""
    return coefficient_lft(PAPER_POLYNOMIALS)


def envelope_grid(n=32, margin=0.0):
    """``n x n`` grid of (Mach, altitude_ft) over the design envelope widened by ``margin``."""
    m_lo, m_hi = 0.4 - margin * 0.2, 0.8 + margin * 0.2
    h_lo, h_hi = 5000.0 - margin * 10000.0, 25000.0 + margin * 10000.0
    return [(m, h) for m in np.linspace(m_lo, m_hi, n) for h in np.linspace(h_lo, h_hi, n)]


def max_eval_error(lft, n=32, margin=1.0):
    """Largest |LFT - direct polynomial| over ``A, B`` on envelope grids.

    Uses an ``n x n`` grid of the design envelope and one widened by
    ``margin`` half-ranges on each side (outside the envelope; the LFT of a
    polynomial is well posed everywhere).
    """
    worst = 0.0
    for m, h in envelope_grid(n) + envelope_grid(n, margin):
        ss = lft.evaluate({"mach": m, "altitude": h * FT})
        A, B, _, _ = short_period_matrices(paper_coefficients(m, h))
        worst = max(worst, float(np.abs(ss.A - A).max()), float(np.abs(ss.B - B).max()))
    return worst


def naive_order():
    """Order of the monomial-by-monomial realisation of the paper model.

    Each normalised monomial ``C_e theta^e`` costs ``|e| rank(C_e)``.
    """
    return _naive(normalised_coefficients(PAPER_POLYNOMIALS))
