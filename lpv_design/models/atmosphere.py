"""Standard atmosphere models (pure numpy).

Two models live here:

* :func:`isa` — the ICAO/ISA 1976 standard atmosphere in SI units
  (troposphere and lower stratosphere, -500 m to 20 km), used by plant
  nodes that publish SI quantities;
* :func:`adc_book` — the Stevens & Lewis "air data computer" (subroutine
  ``ADC`` of the book's F-16 model) in *book units* (ft, ft/s, slug/ft^3,
  lbf/ft^2, deg R). The F-16 model uses this one internally so that it
  reproduces the book's reference results; it agrees with the ISA to about
  1 % in the troposphere (checked in ``tests/test_atmosphere.py``).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

# ISA constants (US Standard Atmosphere 1976 / ICAO)
from lpv_design.units import FT, G0
R_AIR = 287.05287       # J/(kg K)
GAMMA_AIR = 1.4
T0 = 288.15             # K
P0 = 101325.0           # Pa
LAPSE = -0.0065         # K/m, troposphere
H_TROPOPAUSE = 11000.0  # m
T_TROPOPAUSE = T0 + LAPSE * H_TROPOPAUSE          # 216.65 K
P_TROPOPAUSE = P0 * (T_TROPOPAUSE / T0) ** (-G0 / (LAPSE * R_AIR))
H_MIN, H_MAX = -500.0, 20000.0



class Atmosphere(NamedTuple):
    """ISA state at a geopotential altitude (arrays broadcast like the input).

    Attributes
    ----------
    temperature : K
    pressure : Pa
    density : kg/m^3
    speed_of_sound : m/s
    """

    temperature: np.ndarray
    pressure: np.ndarray
    density: np.ndarray
    speed_of_sound: np.ndarray


def isa(altitude_m):
    """ISA 1976 atmosphere at geopotential altitude ``altitude_m``.

    Parameters
    ----------
    altitude_m : float or array_like, m
        Between -500 m and 20000 m (troposphere and the isothermal layer).

    Returns
    -------
    Atmosphere
        Temperature [K], pressure [Pa], density [kg/m^3], speed of sound
        [m/s], each with the shape of ``altitude_m``.

    Raises
    ------
    ValueError
        If an altitude is outside [-500, 20000] m or not finite.
    """
    h = np.asarray(altitude_m, dtype=float)
    if not np.all(np.isfinite(h)) or np.any(h < H_MIN) or np.any(h > H_MAX):
        bad = float(h[~(np.isfinite(h) & (h >= H_MIN) & (h <= H_MAX))].ravel()[0])
        raise ValueError(f"altitude_m={bad!r} outside the ISA model range [{H_MIN}, {H_MAX}] m")
    tropo = h <= H_TROPOPAUSE
    temp = np.where(tropo, T0 + LAPSE * h, T_TROPOPAUSE)
    p_tropo = P0 * (np.maximum(temp, 1.0) / T0) ** (-G0 / (LAPSE * R_AIR))
    p_strat = P_TROPOPAUSE * np.exp(-G0 * (h - H_TROPOPAUSE) / (R_AIR * T_TROPOPAUSE))
    pres = np.where(tropo, p_tropo, p_strat)
    rho = pres / (R_AIR * temp)
    a = np.sqrt(GAMMA_AIR * R_AIR * temp)
    return Atmosphere(temp, pres, rho, a)


def mach_to_tas(mach, altitude_m):
    """True airspeed [m/s] for Mach ``mach`` at ISA altitude ``altitude_m`` [m]."""
    return np.asarray(mach, dtype=float) * isa(altitude_m).speed_of_sound


def tas_to_mach(tas_mps, altitude_m):
    """Mach number for true airspeed ``tas_mps`` [m/s] at ISA altitude [m]."""
    return np.asarray(tas_mps, dtype=float) / isa(altitude_m).speed_of_sound


# --------------------------------------------------------------------------
# Stevens & Lewis ADC (book units)
# --------------------------------------------------------------------------
_R0_BOOK = 2.377e-3        # slug/ft^3
_TFAC_BOOK = 0.703e-5      # 1/ft


class AirDataBook(NamedTuple):
    """Output of :func:`adc_book` (book units).

    Attributes
    ----------
    mach : 1
    qbar : dynamic pressure, lbf/ft^2
    density : slug/ft^3
    temperature : deg Rankine
    speed_of_sound : ft/s
    """

    mach: float
    qbar: float
    density: float
    temperature: float
    speed_of_sound: float


def adc_book(vt_fps, altitude_ft):
    """Stevens & Lewis air-data computer (book subroutine ``ADC``).

    ``rho = 2.377e-3 (1 - 0.703e-5 h)^4.14``, ``T = 519 (1 - 0.703e-5 h)``
    (390 R at and above 35000 ft), ``a = sqrt(1.4 * 1716.3 * T)``.

    Parameters
    ----------
    vt_fps : float
        True airspeed, ft/s.
    altitude_ft : float
        Altitude, ft (the formula is used as is; it is meaningless above
        about 100000 ft where the base goes negative).

    Returns
    -------
    AirDataBook
        (mach, qbar [lbf/ft^2], density [slug/ft^3], temperature [R],
        speed of sound [ft/s]) as Python floats.
    """
    tfac = 1.0 - _TFAC_BOOK * altitude_ft
    temp = 390.0 if altitude_ft >= 35000.0 else 519.0 * tfac
    rho = _R0_BOOK * tfac ** 4.14
    a = math.sqrt(1.4 * 1716.3 * temp)
    return AirDataBook(vt_fps / a, 0.5 * rho * vt_fps * vt_fps, rho, temp, a)


def speed_of_sound_book_fps(altitude_ft):
    """Speed of sound of the book ADC, ft/s, at ``altitude_ft`` [ft]."""
    return adc_book(0.0, altitude_ft).speed_of_sound
