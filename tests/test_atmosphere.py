"""ISA 1976 (SI) and the Stevens & Lewis ADC (book units)."""

import numpy as np
import pytest

from lpv_design.models.atmosphere import FT, adc_book, isa, mach_to_tas, tas_to_mach

# ICAO / US 1976 standard atmosphere by geopotential altitude: H [m] -> (T [K], p [Pa], rho [kg/m^3])
TABLE = {0.0: (288.15, 101325.0, 1.2250), 5000.0: (255.65, 54019.9, 0.73612),
         11000.0: (216.65, 22632.0, 0.36392), 20000.0: (216.65, 5474.9, 0.088035)}


@pytest.mark.parametrize("h", sorted(TABLE))
def test_isa_table_values(h):
    t, p, rho = TABLE[h]
    a = isa(h)
    assert float(a.temperature) == pytest.approx(t, abs=0.01)
    assert float(a.pressure) == pytest.approx(p, rel=2e-4)
    assert float(a.density) == pytest.approx(rho, rel=2e-4)
    assert float(a.speed_of_sound) == pytest.approx(np.sqrt(1.4 * 287.05287 * t), rel=1e-12)


def test_isa_vectorised_and_range():
    h = np.array([0.0, 5000.0, 11000.0])
    np.testing.assert_allclose(isa(h).temperature, [288.15, 255.65, 216.65])
    with pytest.raises(ValueError, match="altitude_m=25000"):
        isa(25000.0)
    assert float(tas_to_mach(mach_to_tas(0.6, 4572.0), 4572.0)) == pytest.approx(0.6)


@pytest.mark.parametrize("h_m", [0.0, 1500.0, 4572.0, 7620.0, 10500.0])
def test_book_adc_close_to_isa_in_troposphere(h_m):
    b = adc_book(500.0, h_m / FT)
    a = isa(h_m)
    assert b.density * 515.378818 == pytest.approx(float(a.density), rel=3e-3)
    assert b.temperature * 5.0 / 9.0 == pytest.approx(float(a.temperature), rel=1e-2)
    assert b.speed_of_sound * FT == pytest.approx(float(a.speed_of_sound), rel=5e-3)
    assert b.qbar == pytest.approx(0.5 * b.density * 500.0 ** 2)
    assert b.mach == pytest.approx(500.0 / b.speed_of_sound)


def test_book_adc_formula():
    b = adc_book(600.0, 10000.0)
    tfac = 1 - 0.703e-5 * 10000
    assert b.density == pytest.approx(2.377e-3 * tfac ** 4.14, rel=1e-14)
    assert b.temperature == pytest.approx(519 * tfac, rel=1e-14)
    assert adc_book(600.0, 40000.0).temperature == 390.0
