"""F-16 trim (book Table 3.6-3), trim failure, linearisation and short period."""

import math

import control
import numpy as np
import pytest

from lpv_design.errors import LPVError, TrimError
from lpv_design.models.f16 import F16Model, load_data
from lpv_design.models.f16_sim import simulate
from lpv_design.models.f16_trim import (jacobians, linearize, short_period, short_period_at,
                                       trim_level)

FT = 0.3048
REF = load_data().raw["reference_results"]["table_3_6_3_trim_V502_h0"]


@pytest.mark.parametrize("key,xcg", [("xcg030", 0.30), ("nominal_xcg035", 0.35), ("xcg038", 0.38)])
def test_table_3_6_3_trims_to_printed_precision(key, xcg):
    ref = REF[key]
    tp = trim_level(F16Model(xcg), vt_mps=502 * FT, altitude_m=0.0)
    # half a unit of the last printed digit
    def half_unit(printed):
        s = f"{printed:.10g}"
        decimals = len(s.split(".")[1]) if "." in s else 0
        return 0.5 * 10.0 ** (-decimals)
    assert abs(tp.alpha_rad - ref["alpha_rad"]) <= half_unit(ref["alpha_rad"])
    assert abs(tp.theta_rad - ref["theta_rad"]) <= half_unit(ref["theta_rad"])
    assert abs(tp.throttle - ref["thtl"]) <= half_unit(ref["thtl"])
    assert abs(math.degrees(tp.elevator_rad) - ref["el_deg"]) <= half_unit(ref["el_deg"])
    assert tp.residual_norm < 1e-9


def test_trim_is_an_equilibrium_of_the_model():
    m = F16Model(0.30)
    tp = trim_level(m, mach=0.6, altitude_m=4572.0)
    d = m.derivatives(tp.x, tp.u)
    assert np.abs(d[[0, 1, 2, 3, 4, 6]]).max() < 1e-9
    assert d[5] == pytest.approx(tp.vt_mps)              # x_dot = VT in level flight
    assert tp.mach == pytest.approx(0.6, abs=1e-12)


def test_trim_failure_names_condition_and_residual():
    with pytest.raises(TrimError, match=r"no level-flight trim at M=0\.2000 .*h=12000\.0 m.*"
                                        r"residual norm .* > tol.*throttle=1 at bound"):
        trim_level(F16Model(0.30), mach=0.2, altitude_m=12000.0)


def test_trim_argument_errors():
    with pytest.raises(TrimError, match="exactly one of mach"):
        trim_level(F16Model(), mach=0.5, vt_mps=150.0, altitude_m=0.0)
    with pytest.raises(TrimError, match="altitude_m=50000.0 outside"):
        trim_level(F16Model(), mach=0.5, altitude_m=50000.0)
    with pytest.raises(TrimError, match="mach=-0.5"):
        trim_level(F16Model(), mach=-0.5, altitude_m=0.0)


@pytest.fixture(scope="module")
def point():
    m = F16Model(0.30)
    tp = trim_level(m, mach=0.65, altitude_m=3000.0)
    return m, tp, linearize(m, tp)


def test_linearisation_names_and_shape(point):
    _, _, lin = point
    assert lin.nstates == 7 and lin.ninputs == 2 and lin.noutputs == 7
    assert list(lin.state_labels) == ["vt", "alpha", "theta", "q", "h", "x", "pow"]
    assert list(lin.input_labels) == ["throttle", "elevator"]


def test_linearisation_step_size_independent(point):
    m, tp, lin = point
    coarse = jacobians(m, tp.x, tp.u, rel_step=1e-3)
    scale = np.abs(lin.A).max(axis=0) + 1e-6
    assert np.max(np.abs(coarse.A - lin.A) / scale) < 1e-5
    assert np.max(np.abs(coarse.B - lin.B) / (np.abs(lin.B).max(axis=0) + 1e-6)) < 1e-5


def test_linearisation_vs_python_control(point):
    """python-control's forward differences (eps=1e-6): error O(f'' eps) <= ~3e-4 here."""
    m, tp, lin = point
    sys = control.nlsys(lambda t, x, u, p: m.derivatives(x, u), None, states=7, inputs=2, outputs=7)
    ref = control.linearize(sys, tp.x, tp.u, eps=1e-6)
    assert np.abs(ref.A - lin.A).max() < 5e-4
    assert np.abs(ref.B - lin.B).max() < 1e-6


def test_linear_model_predicts_small_nonlinear_response(point):
    """0.05 deg elevator step, 3 s: nonlinear minus trim vs the linear model, same actuator."""
    m, tp, lin = point
    de = math.radians(0.05)
    res = simulate(m, tp.x, tp.throttle, tp.elevator_rad + de, 3.0, elevator0=tp.elevator_rad)
    du = np.zeros((2, res.t.size))
    du[1] = res.elevator - tp.elevator_rad
    # the simulation holds the deflection of the start of each step: same for the linear model
    ld = control.c2d(lin, 0.01, method="zoh")
    out = control.forced_response(ld, T=res.t, U=du).outputs
    dx = res.x - tp.x
    for name in ("alpha", "q"):
        i = lin.state_index[name]
        peak = np.abs(dx[:, i]).max()
        assert np.abs(out[i] - dx[:, i]).max() < 0.02 * peak


def test_short_period_m06_h15000_stable_at_xcg030_unstable_at_035():
    tp, sp = short_period_at(0.6, 15000 * FT, xcg=0.30)
    ev = sp.eigenvalues()
    assert np.all(ev.real < 0) and abs(ev[0].imag) > 0.5
    assert sp.M_de < 0 and sp.Z_de < 0 and sp.M_q < 0 and sp.Z_alpha < 0
    assert 0.9 < sp.Z_q < 1.0
    _, sp35 = short_period_at(0.6, 15000 * FT, xcg=0.35)
    assert np.max(sp35.eigenvalues().real) > 0 and sp35.M_alpha > 0


def test_short_period_extraction_matches_matrix(point):
    _, _, lin = point
    sp = short_period(lin)
    A = np.asarray(lin.A)
    assert sp.Z_alpha == A[1, 1] and sp.M_alpha == A[3, 1] and sp.M_q == A[3, 3]
    assert sp.Z_de == lin.B[1, 1] and sp.M_de == lin.B[3, 1] and sp.Z_q == A[1, 3]


def _state_near_breakpoint(offset_rad):
    """A (non-trim) state whose alpha sits ``offset_rad`` above the 5 deg table breakpoint."""
    a = 5.0 / 57.29578 + offset_rad
    return np.array([180.0, a, a, 0.0, 3000.0, 0.0, 20.0]), np.array([0.3, math.radians(-2.0)])


def test_step_control_moves_off_a_nearby_breakpoint():
    m = F16Model(0.30)
    x, u = _state_near_breakpoint(7e-7)        # inside the first stencil (1e-6 rad)
    jac = jacobians(m, x, u)
    assert jac.steps[1] < 1e-6                 # halved
    # one-sided slope (both points above the breakpoint)
    xp = x.copy()
    xp[1] += 2e-7
    one_sided = (m.derivatives(xp, u) - m.derivatives(x, u)) / 2e-7
    rows = [0, 1, 3]                           # vt_dot, alpha_dot, q_dot: the table-driven rows
    np.testing.assert_allclose(jac.A[rows, 1], one_sided[rows], rtol=1e-4)
    naive = (m.derivatives(x + [0, 1e-6, 0, 0, 0, 0, 0], u)
             - m.derivatives(x - [0, 1e-6, 0, 0, 0, 0, 0], u)) / 2e-6
    assert np.abs(naive[3] - one_sided[3]) > 1e-3 * abs(one_sided[3])   # what we avoided


def test_linearisation_raises_when_no_step_settles():
    m = F16Model(0.30)
    x, u = _state_near_breakpoint(1e-9)        # closer than the smallest step
    with pytest.raises(LPVError, match="with respect to alpha did not settle"):
        jacobians(m, x, u)
