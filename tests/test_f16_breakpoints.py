"""Breakpoint crossings of the F-16 trim and the continuity lower bound (f16_breakpoints)."""

import json

import numpy as np
import pytest

from lpv_design.cli import main
from lpv_design.problems import f16_breakpoints as B
from lpv_design.problems import f16_nonlinear as N

FT = 0.3048


def _model():
    from lpv_design.models.f16_trim import F16Model

    return F16Model(0.30)


@pytest.fixture(scope="module")
def crossings():
    return B.breakpoint_crossings(machs=(0.4, 0.45, 0.8))


def test_matching_distance_analytic():
    a = np.array([-1 + 2j, -1 - 2j])
    assert B.matching_distance(a, a[::-1]) == 0.0
    assert B.matching_distance(a, a + 0.5) == pytest.approx(0.5)
    # best pairing, not the sorted one: swap plus small shift
    assert B.matching_distance([0.0, 10.0], [10.1, 0.2]) == pytest.approx(0.2)
    with pytest.raises(ValueError, match="two eigenvalue pairs"):
        B.matching_distance([1.0], [1.0, 2.0])


def test_continuity_bound_analytic():
    # pair moving from -1 +/- 1j to -1 +/- 2j: distance 1, radii sqrt2 + sqrt5
    lo, hi = np.array([-1 + 1j, -1 - 1j]), np.array([-1 + 2j, -1 - 2j])
    assert B.continuity_bound(lo, hi) == pytest.approx(1 / (np.sqrt(2) + np.sqrt(5)))
    assert B.continuity_bound(lo, lo) == 0.0


def test_crossings_are_where_the_trim_meets_a_breakpoint(crossings):
    got = {(c.mach, c.variable, c.breakpoint_deg) for c in crossings}
    assert {(0.4, "alpha", 5.0), (0.4, "alpha", 10.0), (0.45, "alpha", 5.0),
            (0.8, "alpha", 0.0)} <= got
    from lpv_design.models.f16_trim import trim_level

    for c in crossings:
        tp = trim_level(mach=c.mach, altitude_m=c.altitude_ft * FT)
        val = np.degrees(tp.alpha_rad if c.variable == "alpha" else tp.elevator_rad)
        assert val == pytest.approx(c.breakpoint_deg, abs=1e-4)


def test_eigenvalues_really_jump_there(crossings):
    """Away from a crossing the eigenvalues move ~1e-5 1/s per ft; across it by >= 0.1 1/s."""
    for c in crossings:
        jump = B.matching_distance(c.eig_below, c.eig_above)
        lo2 = B._eigs(_model(), c.mach,
                      c.altitude_ft - 3 * B.STRADDLE_FT)
        smooth = B.matching_distance(lo2, c.eig_below)
        assert jump > 0.1 and smooth < 1e-3 * jump


@pytest.mark.parametrize("degrees", [None, (3, 2), (5, 3)])
def test_bound_holds_for_fitted_lfts_of_any_order(crossings, degrees):
    """The bound is a real lower bound: no fitted LFT beats it at the straddling points."""
    grid = N.linearise_grid()
    forms = None if degrees is None else N.tensor_forms(*degrees)
    lft = N.fitted_lft(N.fit_coefficients(grid, forms))
    for c in crossings:
        errs = []
        for eig, h in ((c.eig_below, c.altitude_ft - B.STRADDLE_FT),
                       (c.eig_above, c.altitude_ft + B.STRADDLE_FT)):
            ss = lft.evaluate({"mach": c.mach, "altitude": h * FT})
            fit = np.linalg.eigvals(np.asarray(ss.A))
            errs.append(B.matching_distance(fit, eig) / np.max(np.abs(eig)))
        assert max(errs) >= c.bound * (1 - 1e-3)


def test_the_2pct_target_is_out_of_reach_for_continuous_models(crossings):
    """Measured finding (docs/f16_nonlinear.md): every alpha crossing in the envelope costs > 2 %."""
    alpha = [c for c in crossings if c.variable == "alpha"]
    assert alpha and min(c.bound for c in alpha) > 0.02
    assert max(c.bound for c in alpha) > 0.5       # alpha = 10 deg at M 0.4: pair -> real, unstable


def test_cli_degrees_option_and_bound_in_json(tmp_path, capsys):
    rc = main(["model", "f16-nonlinear", "--degrees", "3,2", "--out", str(tmp_path / "m.yaml"),
               "--json"])
    assert rc == 0
    d = json.loads(capsys.readouterr().out)
    assert d["eig_error_lower_bound_continuous"] > 0.5
    at = d["eig_error_lower_bound_at"]
    assert (at["variable"], at["breakpoint_deg"]) == ("alpha", 10.0) and "altitude_m" in at
    assert main(["model", "f16-nonlinear", "--degrees", "6,1", "--out",
                 str(tmp_path / "x.yaml")]) == 2
    assert "Mach degree <= 5" in capsys.readouterr().err
