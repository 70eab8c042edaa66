"""Stevens & Lewis F-16 model: book reference results, interpolation, engine, longitudinal subset."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.interpolate import RegularGridInterpolator

from lpv_design.models.f16 import F16Model, Table1D, Table2D, load_data, pdot, tgear, thrust

DATA = load_data()
REF = DATA.raw["reference_results"]
ORDER_X = ["VT", "alpha", "beta", "phi", "theta", "psi", "P", "Q", "R", "pn", "pe", "h", "POW"]
ORDER_U = ["thtl", "el", "ail", "rdr"]


def test_data_is_package_data():
    assert DATA.raw["interpolation"].startswith("piecewise linear")
    assert DATA.cx.nx == 12 and DATA.cx.ny == 5


def test_table_3_5_2_check_case_6dof():
    """All 13 derivatives agree with the book's 7 printed digits to single-precision level.

    The book's Fortran runs in REAL*4 (eps 6e-8); measured max relative error 3.9e-7
    (p_dot), i.e. at most ~2 units of the 7th digit. A wrong constant or table entry
    shows up orders of magnitude above this (see the xcg test below)."""
    case = REF["table_3_5_2_check_case"]
    x = [case["x"][k] for k in ORDER_X]
    u = [case["u"][k] for k in ORDER_U]
    xd = F16Model(xcg=case["xcg"]).derivatives_6dof(x, u)
    ref = np.array(case["xdot"])
    rel = np.abs(xd - ref) / np.abs(ref)
    assert rel.max() < 5e-7, rel


def test_check_case_detects_wrong_xcg():
    case = REF["table_3_5_2_check_case"]
    x = [case["x"][k] for k in ORDER_X]
    u = [case["u"][k] for k in ORDER_U]
    xd = F16Model(xcg=0.35).derivatives_6dof(x, u)
    assert abs(xd[7] - case["xdot"][7]) > 1e-3


@settings(max_examples=40, deadline=None)
@given(vt=st.floats(300, 1000), alpha=st.floats(-0.3, 0.8), theta=st.floats(-0.6, 0.6),
       q=st.floats(-1, 1), h=st.floats(0, 40000), pw=st.floats(0, 100), thtl=st.floats(0, 1),
       el=st.floats(-25, 25), xcg=st.floats(0.2, 0.4))
def test_longitudinal_equals_6dof_subset(vt, alpha, theta, q, h, pw, thtl, el, xcg):
    m = F16Model(xcg)
    x13 = [vt, alpha, 0.0, 0.0, theta, 0.0, 0.0, q, 0.0, 0.0, 0.0, h, pw]
    full = m.derivatives_6dof(x13, [thtl, el, 0.0, 0.0])
    lon = m.derivatives_book(vt, alpha, theta, q, h, pw, thtl, el)
    # vt, alpha, theta, q, h, north, pow
    idx = [0, 1, 4, 7, 11, 9, 12]
    np.testing.assert_allclose(lon, full[idx], rtol=1e-12, atol=1e-12)
    # lateral derivatives stay zero apart from the engine-gyroscopic terms c4*He*q, c9*He*q
    c = DATA.c
    np.testing.assert_allclose(full[[2, 3, 5, 10]], 0.0, atol=1e-12)
    np.testing.assert_allclose(full[6], c[3] * DATA.heng * q, atol=1e-12)
    np.testing.assert_allclose(full[8], c[8] * DATA.heng * q, atol=1e-12)


def test_si_wrapper_converts_units():
    m = F16Model()
    x = np.array([200.0, 0.05, 0.03, 0.1, 3000.0, 10.0, 30.0])
    u = np.array([0.3, math.radians(-2.0)])
    d = m.derivatives(x, u)
    b = m.derivatives_book(200 / 0.3048, 0.05, 0.03, 0.1, 3000 / 0.3048, 30.0, 0.3, -2.0)
    np.testing.assert_allclose(d, [b[0] * 0.3048, b[1], b[2], b[3], b[4] * 0.3048, b[5] * 0.3048, b[6]],
                               rtol=1e-6)


def test_xcg_validated():
    with pytest.raises(ValueError, match="xcg=1.5"):
        F16Model(1.5)


# ---------------------------------------------------------------- interpolation
def _book_cx(alpha, el):
    """Literal transcription of the book's CX interpolation (INT / SIGN(1.1, .))."""
    a = DATA.raw["CX_alpha_el"]   # rows el -24..24, cols alpha -10..45

    def sgn11(v):
        return 1 if v >= 0 else -1
    s = 0.2 * alpha
    k = int(s)            # Fortran INT truncates toward zero
    if k <= -2:
        k = -1
    if k >= 9:
        k = 8
    da = s - k
    ll = k + sgn11(da)
    s = el / 12.0
    m = int(s)
    if m <= -2:
        m = -1
    if m >= 2:
        m = 1
    de = s - m
    n = m + sgn11(de)
    t = lambda kk, mm: a[mm + 2][kk + 2]   # noqa: E731
    v = t(k, m) + abs(da) * (t(ll, m) - t(k, m))
    w = t(k, n) + abs(da) * (t(ll, n) - t(k, n))
    return v + (w - v) * abs(de)


@settings(max_examples=200, deadline=None)
@given(alpha=st.floats(-20, 60), el=st.floats(-35, 35))
def test_cx_matches_book_algorithm_including_extrapolation(alpha, el):
    assert DATA.cx(alpha, el) == pytest.approx(_book_cx(alpha, el), abs=1e-12)


def test_table_at_grid_points_and_edges():
    al = DATA.raw["grids"]["alpha_deg"]
    el = DATA.raw["grids"]["el_deg"]
    tab = DATA.raw["CM_alpha_el"]
    for j, e in enumerate(el):
        for i, a in enumerate(al):
            assert DATA.cm(float(a), float(e)) == pytest.approx(tab[j][i], abs=1e-15)
    cz = DATA.raw["CZ0_alpha"]
    assert DATA.cz0(-10.0) == pytest.approx(cz[0], abs=1e-15)
    assert DATA.cz0(45.0) == pytest.approx(cz[-1], abs=1e-15)
    assert DATA.cz0(2.5) == pytest.approx(0.5 * (cz[2] + cz[3]), abs=1e-15)


def test_linear_extrapolation_not_clamped():
    cz = DATA.raw["CZ0_alpha"]
    # 5 deg below the grid: one more cell of the first slope
    assert DATA.cz0(-15.0) == pytest.approx(2 * cz[0] - cz[1], abs=1e-14)
    assert DATA.cz0(50.0) == pytest.approx(2 * cz[-1] - cz[-2], abs=1e-14)
    t = DATA.raw["CM_alpha_el"]
    # el = 36 deg: one cell beyond the last row, at a grid alpha
    assert DATA.cm(0.0, 36.0) == pytest.approx(2 * t[4][2] - t[3][2], abs=1e-14)


@settings(max_examples=100, deadline=None)
@given(x=st.floats(-30, 80), y=st.floats(-50, 50))
def test_table2d_matches_scipy_with_extrapolation(x, y):
    xg = np.arange(-10, 50, 5.0)
    yg = np.arange(-24, 25, 12.0)
    rng = np.random.default_rng(3)
    v = rng.normal(size=(yg.size, xg.size))
    tab = Table2D(xg, yg, v)
    ref = RegularGridInterpolator((yg, xg), v, method="linear", bounds_error=False, fill_value=None)
    assert tab(x, y) == pytest.approx(float(ref([[y, x]])[0]), abs=1e-12)
    assert float(tab.evaluate(x, y)) == pytest.approx(tab(x, y), abs=1e-13)


def test_table1d_vectorised_matches_scalar_and_numpy_inside():
    xg = np.linspace(0, 1, 6)
    v = np.array([1.0, 3.0, 2.0, -1.0, 0.0, 5.0])
    tab = Table1D(xg, v)
    x = np.linspace(-0.5, 1.5, 41)
    vec = tab.evaluate(x)
    np.testing.assert_allclose(vec, [tab(float(a)) for a in x], atol=1e-14)
    inside = (x >= 0) & (x <= 1)
    np.testing.assert_allclose(vec[inside], np.interp(x[inside], xg, v), atol=1e-14)


def test_non_uniform_grid_rejected():
    with pytest.raises(ValueError, match="uniform"):
        Table1D([0, 1, 3], [0, 0, 0], name="bad")


# ---------------------------------------------------------------- engine
def test_thrust_law_endpoints_and_continuity():
    t = DATA.raw["thrust_lbf"]
    # Mach 0.4 (row 2), 20000 ft (col 2)
    assert thrust(DATA, 0.0, 20000.0, 0.4) == pytest.approx(t["idle_pow0"][2][2])
    assert thrust(DATA, 50.0, 20000.0, 0.4) == pytest.approx(t["mil_pow50"][2][2])
    assert thrust(DATA, 100.0, 20000.0, 0.4) == pytest.approx(t["max_pow100"][2][2])
    assert thrust(DATA, 50.0 - 1e-9, 15000.0, 0.5) == pytest.approx(thrust(DATA, 50.0, 15000.0, 0.5),
                                                                     abs=1e-4)


def test_engine_gearing_and_lag():
    assert tgear(0.77) == pytest.approx(64.94 * 0.77)
    # the book's two gearing lines meet within 0.0012 percent at 0.77
    assert tgear(0.77 + 1e-12) == pytest.approx(tgear(0.77), abs=2e-3)
    assert tgear(1.0) == pytest.approx(100.0)
    assert pdot(20.0, 30.0) == pytest.approx(10.0)        # rtau(10) = 1
    assert pdot(10.0, 60.0) == pytest.approx(0.1 * 50.0)  # goes to 60 with rtau(50) = 0.1
    assert pdot(60.0, 80.0) == pytest.approx(5.0 * 20.0)
    assert pdot(60.0, 10.0) == pytest.approx(5.0 * (40.0 - 60.0))
    assert pdot(30.0, 30.0) == 0.0
