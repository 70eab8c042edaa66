"""Controller runtime (lpv_ros/runtime.py): no ROS, checked against independent computations."""

import math
import sys

import control
import numpy as np
import pytest
import scipy.interpolate
import scipy.signal
from hypothesis import given, settings, strategies as st

from _ros_fixtures import fc, pi_gain, pi_lft, random_lft, trim_table, write_pi_controller
from lpv_design.discretize import fitted_step
from lpv_design.errors import ModelFileError
from lpv_design.io import read_lft, write_lft
from lpv_design.lft import Block, LFTSystem
from lpv_ros.runtime import (ControllerRuntime, Limits, RuntimeControllerError, TrimSchedule,
                             antiwindup_riccati, frozen_matrices, load_controller,
                             riccati_step, zoh)

NOLIM = Limits(math.inf, math.inf)


def test_runtime_does_not_import_rclpy():
    import subprocess
    code = ("import lpv_ros.runtime, sim_nodes.offline, sim_nodes.plant_sim, sim_nodes.profiles, "
            "sys; print('rclpy' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "False"


@pytest.fixture
def rand_file(tmp_path):
    return write_lft(tmp_path / "rand.yaml", random_lft(3), kind="controller", name="rand")


@settings(max_examples=25, deadline=None)
@given(tm=st.floats(-1, 1), th=st.floats(-1, 1), seed=st.integers(0, 5))
def test_frozen_matrices_match_lft_close(tmp_path_factory, tm, th, seed):
    lft = random_lft(seed)
    path = write_lft(tmp_path_factory.mktemp("c") / "r.yaml", lft, kind="controller", name="r")
    ctrl = load_controller(path)
    A, B, C, D = frozen_matrices(ctrl, (tm, th))
    ref = lft.close(fc(tm, th), normalised=True)
    assert ref.blocks == ()
    # runtime orders inputs as (pitch_rate_cmd, pitch_rate), the same as the file here
    for ours, theirs in ((A, ref.A), (B, ref.B), (C, ref.C), (D, ref.D)):
        np.testing.assert_allclose(ours, theirs, rtol=1e-10, atol=1e-10)


def test_input_order_is_by_name(tmp_path):
    lft = random_lft(1)
    swapped = LFTSystem(lft.A, lft.B[:, [0, 1, 2, 4, 3]], lft.C, lft.D[:, [0, 1, 2, 4, 3]],
                        lft.blocks, lft.inputs[::-1], lft.outputs)
    a = load_controller(write_lft(tmp_path / "a.yaml", lft, kind="controller", name="a"))
    b = load_controller(write_lft(tmp_path / "b.yaml", swapped, kind="controller", name="b"))
    for x, y in zip(frozen_matrices(a, (0.3, -0.2)), frozen_matrices(b, (0.3, -0.2))):
        np.testing.assert_allclose(x, y, atol=1e-14)


def test_zoh_matches_python_control():
    lft = random_lft(2)
    ss = lft.evaluate(fc(0.7, 3000.0))
    Phi, Gam = zoh(ss.A, ss.B, 0.01)
    d = control.c2d(ss, 0.01, method="zoh")
    np.testing.assert_allclose(Phi, d.A, atol=1e-12)
    np.testing.assert_allclose(Gam, d.B, atol=1e-12)


@pytest.mark.parametrize("discretisation", ["exact", "auto"])
def test_step_equals_discrete_lti_simulation_at_frozen_theta(rand_file, discretisation):
    """Exact path = python-control's ZOH; fast path = the fitted scheme (the runtime's
    weights) applied directly to the frozen system (fitted_step on LFTSystem.evaluate)."""
    rt = ControllerRuntime(rand_file, 0.01, limits=NOLIM, discretisation=discretisation)
    assert rt.discretisation == ("exact" if discretisation == "exact" else "fast")
    mach, alt = 0.55, 6000.0
    rng = np.random.default_rng(4)
    u = rng.standard_normal((200, 2)) * 0.1
    ours = np.array([rt.step(fc(mach, alt), r, q).delta for r, q in u])
    ss = read_lft(rand_file).lft.evaluate(fc(mach, alt))
    if discretisation == "exact":
        d = control.c2d(ss, 0.01, method="zoh")
        Ad, Bd = d.A, d.B
    else:
        Ad, Bd = fitted_step(ss.A, ss.B, 0.01, rt.fast_lft.E, rt.fast_lft.Lam)
    _, y, _ = scipy.signal.dlsim((Ad, Bd, ss.C, ss.D, 0.01), u)
    np.testing.assert_allclose(ours, y[:, 0], rtol=1e-9, atol=1e-12)
    assert rt.recomputations == 1


def test_pi_controller_analytic(tmp_path):
    path = write_pi_controller(tmp_path / "pi.yaml")
    rt = ControllerRuntime(path, 0.01, limits=NOLIM)
    mach, alt = 0.7, 3000.0
    tm, th = (mach - 0.6) / 0.2, (alt - 4572.0) / 3048.0
    g = pi_gain(tm, th)
    xi = 0.0
    for k in range(50):
        r, q = 0.1, 0.02 * k / 50
        res = rt.step(fc(mach, alt), r, q)
        e = r - q
        assert res.delta == pytest.approx(-g * (0.6 * e + 3.0 * xi), abs=1e-12)
        xi += 0.01 * e       # integrator under ZOH is exact
    assert not res.clamped and not res.limited


def test_schedule_clamps_and_flags(tmp_path):
    rt = ControllerRuntime(write_pi_controller(tmp_path / "pi.yaml"), 0.01)
    theta, clamped, point = rt.schedule(fc(0.9, 100.0))
    assert theta == (1.0, -1.0) and clamped
    assert point == fc(pytest.approx(0.8), pytest.approx(1524.0))
    theta, clamped, _ = rt.schedule(fc(0.6, 4572.0))
    assert theta == (0.0, 0.0) and not clamped
    with pytest.raises(ValueError, match="mach"):
        rt.schedule(fc(float("nan"), 1000.0))


def test_trim_schedule_matches_scipy(tmp_path):
    lf = read_lft(write_pi_controller(tmp_path / "pi.yaml", trim=trim_table()))
    ts = TrimSchedule.from_file(lf)
    ref = scipy.interpolate.RegularGridInterpolator(ts.axes, ts.table)
    rng = np.random.default_rng(0)
    for m, h in zip(rng.uniform(0.4, 0.8, 50), rng.uniform(1524, 7620, 50)):
        assert ts(fc(m, h)) == pytest.approx(float(ref([m, h])[0]), abs=1e-14)
    # beyond the grid: held at the edge
    assert ts(fc(1.5, 1e5)) == pytest.approx(ts.table[-1, -1])
    rt = ControllerRuntime(lf, 0.01, limits=NOLIM)
    res = rt.step(fc(0.7, 3000.0), 0.0, 0.0)
    assert res.trim == pytest.approx(-0.02 - 0.03 * 0.1 + 3e-3, abs=1e-12)
    assert res.elevator == pytest.approx(res.trim + res.delta)


def test_trim_absent_is_zero(tmp_path):
    rt = ControllerRuntime(write_pi_controller(tmp_path / "pi.yaml"), 0.01)
    assert rt.step(fc(0.6, 4572.0), 0.0, 0.0).trim == 0.0


def test_rate_and_magnitude_limits(tmp_path):
    lim = Limits(magnitude=0.1, rate=1.0)
    rt = ControllerRuntime(write_pi_controller(tmp_path / "pi.yaml"), 0.01, limits=lim)
    outs = [rt.step(fc(0.6, 4572.0), -1.0, 0.0).elevator for _ in range(100)]
    d = np.diff(outs)
    assert np.all(np.abs(d) <= 1.0 * 0.01 + 1e-15)
    assert max(np.abs(outs)) <= 0.1 + 1e-15
    assert outs[-1] == pytest.approx(0.1)


def _windup_run(path, antiwindup, n=800, machs=None):
    """Closed loop with a first-order pitch plant q' = -q - 12 de (exact ZOH) and a 0.05 rad limit
    (Mach 0.6, or the profile ``machs``)."""
    rt = ControllerRuntime(path, 0.01, limits=Limits(0.05, math.inf), antiwindup=antiwindup)
    a = math.exp(-0.01)
    q, qs, xs = 0.0, [], []
    for k in range(n):
        res = rt.step(fc(0.6 if machs is None else machs[k], 4572.0), 0.5, q)
        q = a * q + (1 - a) * (-12.0 * res.elevator)
        qs.append(q)
        xs.append(rt.x[0])
    return np.array(xs), np.array(qs)


@pytest.mark.parametrize("machs", [None, np.r_[np.linspace(0.45, 0.75, 400), [0.75] * 400]],
                         ids=["frozen", "mach-ramp"])
def test_antiwindup_reduces_overshoot_and_state(tmp_path, machs):
    """Frozen theta: the steady-state observer gain; Mach ramp 0.45 -> 0.75 in 4 s (the PI
    gain changes by 27 % either way while saturated): the gain follows theta by the Riccati
    recursion."""
    path = write_pi_controller(tmp_path / "pi.yaml")
    x_aw, q_aw = _windup_run(path, True, machs=machs)
    x_no, q_no = _windup_run(path, False, machs=machs)
    # steady state reachable (12 * 0.0417 = 0.5) but the transient saturates
    assert q_aw[-1] == pytest.approx(0.5, abs=2e-3) and q_no[-1] == pytest.approx(0.5, abs=2e-2)
    over_aw, over_no = q_aw.max() - 0.5, q_no.max() - 0.5
    assert over_no > 0.05, over_no
    assert over_aw < 0.3 * over_no, (over_aw, over_no)
    assert np.max(np.abs(x_aw)) < 0.5 * np.max(np.abs(x_no))


def test_antiwindup_gain_is_schur_and_detects_failure():
    Phi = np.array([[1.0, 0.01], [0.0, 1.0]])
    P, L = antiwindup_riccati(Phi, np.array([[1.0, 0.0]]))
    # the stabilising solution is a fixed point of the recursion, with the same gain
    L1, P1 = riccati_step(P, Phi, np.array([1.0, 0.0]), 1.0)
    np.testing.assert_allclose(P1, P, atol=1e-10)
    np.testing.assert_allclose(L1, L[:, 0], atol=1e-12)
    assert np.max(np.abs(np.linalg.eigvals(Phi - L @ np.array([[1.0, 0.0]])))) < 1
    with pytest.raises(RuntimeControllerError, match="Riccati|spectral"):
        antiwindup_riccati(np.diag([1.5, 0.5]), np.array([[0.0, 1.0]]))   # unstable mode unobservable


def test_align_and_bumpless_reload(tmp_path, rand_file):
    pi = write_pi_controller(tmp_path / "pi.yaml", trim=trim_table())
    rt = ControllerRuntime(pi, 0.01)
    for _ in range(30):
        last = rt.step(fc(0.65, 5000.0), 0.05, 0.01)
    new = rt.reloaded(rand_file, fc(0.65, 5000.0), 0.05, 0.01)
    first = new.step(fc(0.65, 5000.0), 0.05, 0.01)
    # the random controller has no trim: its deviation absorbs the old trim; total continuous
    assert first.elevator == pytest.approx(last.elevator, abs=1e-12)
    assert not first.limited
    # old runtime untouched
    assert rt.ctrl.name == "test_pi"


def test_hold_trim_and_resume(tmp_path):
    rt = ControllerRuntime(write_pi_controller(tmp_path / "pi.yaml", trim=trim_table()), 0.01)
    for _ in range(50):
        res = rt.step(fc(0.6, 4572.0), 0.05, 0.0)
    x_frozen = rt.x.copy()
    outs = [rt.hold_trim(fc(0.6, 4572.0)).elevator for _ in range(20)]
    assert outs[-1] == pytest.approx(res.trim, abs=1e-15)
    np.testing.assert_array_equal(rt.x, x_frozen)
    # bumpless resume: align on the applied deviation (0 at trim)
    err = rt.align(fc(0.6, 4572.0), 0.05, 0.0, rt.last_elevator - res.trim)
    assert abs(err) < 1e-15
    nxt = rt.step(fc(0.6, 4572.0), 0.05, 0.0)
    assert nxt.elevator == pytest.approx(outs[-1], abs=1e-12)


@pytest.mark.parametrize("mutate, match", [
    (lambda d: d.update(kind="model"), "kind"),
    (lambda d: d["inputs"][0].update(name="q_ref"), "inputs"),
    (lambda d: d["outputs"][0].update(name="de"), "outputs"),
    (lambda d: d["blocks"][1].update(units="furlong"), r"blocks\[1\]\.units.*'altitude'.*furlong"),
    (lambda d: d.update(trim={"parameters": ["mach"], "grid": [[0.4, 0.8]],
                              "values": {"other": [0.0, 0.0]}}), "trim.values"),
])
def test_bad_controller_files(tmp_path, mutate, match):
    import yaml
    path = write_pi_controller(tmp_path / "pi.yaml")
    data = yaml.safe_load(path.read_text())
    mutate(data)
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ModelFileError, match=match):
        load_controller(path)


def test_uncertainty_block_rejected(tmp_path):
    lft = pi_lft()
    blocks = (lft.blocks[0], Block.uncertainty("altitude", "real_scalar"))
    bad = LFTSystem(lft.A, lft.B, lft.C, lft.D, blocks, lft.inputs, lft.outputs)
    path = write_lft(tmp_path / "u.yaml", bad, kind="controller", name="u")
    with pytest.raises(ModelFileError, match="uncertainty"):
        load_controller(path)


def test_discrete_controller_dt_must_match(tmp_path):
    lft = pi_lft()
    d = LFTSystem(np.eye(1), lft.B * 0.02, lft.C, lft.D, lft.blocks, lft.inputs, lft.outputs,
                  dt=0.02)
    path = write_lft(tmp_path / "d.yaml", d, kind="controller", name="d")
    with pytest.raises(ModelFileError, match="dt"):
        ControllerRuntime(path, 0.01)
    rt = ControllerRuntime(path, 0.02, limits=NOLIM)
    rt.step(fc(0.6, 4572.0), 1.0, 0.0)
    assert rt.x[0] == pytest.approx(0.02)


def test_theta_tolerance_reuses_discretisation(tmp_path, rand_file):
    exact = ControllerRuntime(rand_file, 0.01, limits=NOLIM)
    machs = np.linspace(0.5, 0.7, 200)
    ye = np.array([exact.step(fc(m, 4572.0), 0.1, 0.0).delta for m in machs])
    assert exact.recomputations == 200
    errs = {}
    for tol, max_recomp in ((0.05, 21), (0.02, 51)):
        cached = ControllerRuntime(rand_file, 0.01, limits=NOLIM, theta_tolerance=tol)
        yc = np.array([cached.step(fc(m, 4572.0), 0.1, 0.0).delta for m in machs])
        assert cached.recomputations <= max_recomp
        errs[tol] = np.max(np.abs(ye - yc))
    # the mismatch is not zero and shrinks roughly in proportion to the tolerance
    assert 0 < errs[0.02] < 0.6 * errs[0.05]
