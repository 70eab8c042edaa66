"""Unit constants shared by the whole project, and SI conversion of declared units.

SI is the rule (docs/file_format.md, "Units and signs"). Feet appear only where a source
states its formulas in feet (the paper's F-16 polynomials, the handling-quality limits in
ft/s, the Stevens & Lewis tables); convert at that boundary with these constants, never
with a local copy.

ROS topics carry SI values (m, m/s, Pa, rad, dimensionless Mach). A scheduling block of an
``lpv-lft/1`` file declares the units of its parameter (``Block.units``); its ``center``
and ``half_range`` are in those units. The runtime converts each SI value into the block's
units with :func:`si_to_units_factor`: ``value_in_units = value_si * factor``. Known units
(:data:`SI_PER_UNIT`: SI value of one unit): the SI units themselves (factor 1) and
``ft``, ``kft``, ``ft/s``, ``psf`` (lbf/ft^2). Any other string is refused
(:class:`UnitsError`, naming it and the known units): a value is never silently taken as
SI.
"""

import math

from lpv_design.errors import LPVError, ModelFileError

#: metres per international foot (exact)
FT = 0.3048
#: radians per degree
DEG = math.pi / 180.0
#: standard gravity, m/s^2 (exact)
G0 = 9.80665
#: pascals per lbf/ft^2 (lbf = 4.4482216152605 N, exact)
PSF = 4.4482216152605 / FT ** 2

#: unit string -> (SI value of one unit, the SI unit)
SI_PER_UNIT = {
    "1": (1.0, "1"), "": (1.0, "1"), "-": (1.0, "1"),
    "m": (1.0, "m"), "m/s": (1.0, "m/s"), "Pa": (1.0, "Pa"), "rad": (1.0, "rad"),
    "rad/s": (1.0, "rad/s"),
    "ft": (FT, "m"), "kft": (1000.0 * FT, "m"), "km": (1000.0, "m"), "ft/s": (FT, "m/s"),
    "psf": (PSF, "Pa"),
}

__all__ = ["FT", "DEG", "G0", "PSF", "SI_PER_UNIT", "UnitsError", "si_unit",
           "si_to_units_factor", "rate_units", "block_si_factors"]


class UnitsError(LPVError, ValueError):
    """A unit without a known conversion from SI."""


def si_unit(units):
    """The SI unit of the quantity measured in ``units`` (``"1"`` for dimensionless).

    Raises
    ------
    UnitsError
        Unknown ``units``.
    """
    return _lookup(units)[1]


def si_to_units_factor(units):
    """Factor ``f`` with ``value_in_units = f * value_si``.

    Parameters
    ----------
    units : str
        Declared units (e.g. ``"ft"``, ``"m"``, ``"1"``).

    Returns
    -------
    float

    Raises
    ------
    UnitsError
        Unknown ``units`` (the message lists the known ones).
    """
    return 1.0 / _lookup(units)[0]


def rate_units(units):
    """Units of the time derivative of a quantity in ``units`` (``"1/s"``, ``"ft/s"``...)."""
    return "1/s" if si_unit(units) == "1" else f"{units}/s"


def block_si_factors(blocks, where):
    """Per scheduling block, the factor from an SI value to the block's units.

    Parameters
    ----------
    blocks : sequence of lpv_design.lft.Block
        The blocks of a file, in file order (uncertainty blocks are skipped).
    where : str
        The file, named in the error.

    Returns
    -------
    tuple of float
        ``value in the block's units = factor * SI value``, scheduling blocks in order.

    Raises
    ------
    ModelFileError
        A block whose units have no known conversion (names the file, the field
        ``blocks[i].units``, the block and its units).
    """
    factors = []
    for i, b in enumerate(blocks):
        if not b.is_scheduling:
            continue
        try:
            factors.append(si_to_units_factor(b.units))
        except UnitsError as exc:
            raise ModelFileError(f"{where}: field 'blocks[{i}].units': scheduling block "
                                 f"{b.name!r} has {exc}") from None
    return tuple(factors)


def _lookup(units):
    try:
        return SI_PER_UNIT[units]
    except (KeyError, TypeError):
        raise UnitsError(f"unknown units {units!r}: no conversion from SI; known units are "
                         f"{sorted(u for u in SI_PER_UNIT if u)}") from None
