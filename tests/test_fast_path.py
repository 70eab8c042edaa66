"""Controller fast path (lpv_ros/fast_path.py, lpv_design/discretize.py): no ROS.

The precomputed discrete LFT closed at theta is checked against the scheme applied to
the frozen controller directly, the scheme against scipy and the exact hold, and the
flown (sampled-data) loop of a designed controller against today's exact zero-order hold.
"""

import math
from pathlib import Path

import numpy as np
import pytest
import scipy.signal
from hypothesis import given, settings, strategies as st

from _ros_fixtures import INPUTS, OUTPUTS, fc, pi_lft, random_lft, write_pi_controller
from lpv_design.discretize import fitted_step, fitted_weights, zoh
from lpv_design.io import write_lft
from lpv_design.lft import LFTSystem
from lpv_design.problems.f16_pitch import scheduling_blocks
from lpv_ros.fast_path import RESPONSE_TOLERANCE, DiscreteLFT, check_fast_path
from lpv_ros.runtime import ControllerRuntime, Limits, frozen_matrices, load_controller

NOLIM = Limits(math.inf, math.inf)


def _rel(a, b):
    return float(np.max(np.abs(a - b)) / max(1.0, np.max(np.abs(b))))


@pytest.mark.parametrize("A", [
    np.array([[-1.0, 2.0], [-3.0, -0.5]]),                 # complex pair
    np.array([[0.0, 1.0], [0.0, 0.0]]),                    # double integrator (singular)
    np.diag([-2500.0, -0.3, 0.0]),                         # far beyond Nyquist + integrator
])
def test_single_sample_weights_give_the_zero_order_hold(A):
    B = np.arange(1.0, 2 * A.shape[0] + 1).reshape(A.shape[0], 2)
    E, Lam = fitted_weights([A], 0.01)
    Phi, Gam = fitted_step(A, B, 0.01, E, Lam)
    Pz, Gz = zoh(A, B, 0.01)
    assert _rel(Phi, Pz) < 1e-12 and _rel(Gam, Gz) < 1e-12


def test_trapezoid_weights_are_scipy_bilinear_state_update():
    """E = I, Lam = I/2 is scipy's bilinear (gbt alpha 0.5) state update (independent code)."""
    lft = random_lft(3)
    ss = lft.evaluate(fc(0.7, 3000.0))
    n = ss.A.shape[0]
    Phi, Gam = fitted_step(ss.A, ss.B, 0.01, np.eye(n), 0.5 * np.eye(n))
    Ad, Bd, _, _, _ = scipy.signal.cont2discrete((ss.A, ss.B, ss.C, ss.D), 0.01, "bilinear")
    assert _rel(Phi, Ad) < 1e-13 and _rel(Gam, Bd) < 1e-13


@settings(max_examples=30, deadline=None)
@given(tm=st.floats(-1, 1), th=st.floats(-1, 1), seed=st.integers(0, 5),
       dt=st.sampled_from([0.0025, 0.01, 0.05]))
def test_discrete_lft_closed_at_theta_is_the_scheme_on_the_frozen_controller(
        tmp_path_factory, tm, th, seed, dt):
    ctrl = load_controller(write_lft(tmp_path_factory.mktemp("c") / "r.yaml", random_lft(seed),
                                     kind="controller", name="r"))
    dl = DiscreteLFT(ctrl, dt)
    n = ctrl.nstates
    A, B, C, D = frozen_matrices(ctrl, (tm, th))
    Phi, Gam = fitted_step(A, B, dt, dl.E, dl.Lam)
    direct, _, _ = dl.direct((tm, th))
    fast = dl.matrices((tm, th))
    ref = np.block([[Phi, Gam], [C, D]])
    assert _rel(direct, ref) < 1e-12, (direct - ref)
    assert _rel(fast, ref) < 1e-12, (fast - ref)
    assert fast.shape == (n + 1, n + 2)


def _fast_pole_lft():
    """A slow PI-like part plus a first-order lag whose pole moves with Mach:
    ``x_f' = -4000 (1 + 0.5 theta_M) x_f + 4000 e`` (pole 2000..6000 rad/s), output
    ``-0.5 x_f - 0.8 e - 2 int e``; altitude scales the integral gain (``1 + 0.3 theta_h``)."""
    mach, alt = scheduling_blocks()
    # states [xi, x_f]; inputs [w_M, w_h, r, q]; outputs [z_M, z_h, y]
    A = np.array([[0.0, 0.0], [0.0, -4000.0]])
    B = np.array([[0.0, 0.0, 1.0, -1.0], [-2000.0, 0.0, 4000.0, -4000.0]])
    C = np.array([[0.0, 1.0], [-2.0 * 0.3, 0.0], [-2.0, -0.5]])
    D = np.array([[0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0], [0.0, 1.0, -0.8, 0.8]])
    return LFTSystem(A, B, C, D, (mach, alt), INPUTS, OUTPUTS, ("xi", "x_f"))


def test_poles_far_beyond_nyquist_map_like_the_hold(tmp_path):
    """A pole at 2000-6000 rad/s (theta-dependent) at 100 Hz: Tustin would put it at
    z = -0.82..-0.94 (Nyquist ringing); the hold at ~0, and so does the fast path."""
    path = write_lft(tmp_path / "fast.yaml", _fast_pole_lft(), kind="controller", name="fast")
    rt = ControllerRuntime(path, 0.01, limits=NOLIM)
    assert rt.discretisation == "fast", rt.discretisation_note
    for tm in np.linspace(-1, 1, 9):
        A, _, _, _ = frozen_matrices(rt.ctrl, (tm, 0.0))
        pole = float(np.min(np.linalg.eigvals(A).real))
        assert -6000.0 - 1e-9 <= pole <= -2000.0 + 1e-9
        (Phi, _, _, _), _ = rt.discretised((tm, 0.0))
        z = np.linalg.eigvals(Phi)
        z_fast = z[np.argmin(z.real)]
        tustin = (1 + 0.005 * pole) / (1 - 0.005 * pole)
        assert tustin < -0.8 and abs(z_fast) < 0.05, (tm, z, tustin)
    assert rt.fast_check.response_error < RESPONSE_TOLERANCE


def test_check_fails_at_a_low_rate_and_the_runtime_says_so(tmp_path):
    """A random controller whose dynamics move strongly with theta, at 10 Hz: the fitted
    scheme differs from the hold by more than the tolerance (15 %), so the runtime runs
    the exact hold and names the check's numbers."""
    path = write_lft(tmp_path / "r.yaml", random_lft(2), kind="controller", name="r")
    rt = ControllerRuntime(path, 0.1)
    assert not rt.fast_check.passed
    assert rt.fast_check.response_error > RESPONSE_TOLERANCE
    assert rt.discretisation == "exact" and rt.fast_lft is None
    assert "check failed" in rt.discretisation_note and "%" in rt.discretisation_note
    exact = ControllerRuntime(path, 0.1, discretisation="exact")
    for _ in range(5):
        assert rt.step(fc(0.65, 5000.0), 0.1, 0.0) == exact.step(fc(0.65, 5000.0), 0.1, 0.0)
    print(rt.discretisation_note)
    # the same controller at 100 Hz passes
    assert ControllerRuntime(path, 0.01).discretisation == "fast"


def test_ill_posed_inside_the_envelope_is_not_run_fast(tmp_path):
    """D_bb = 1/0.9 on the Mach block: I - D_bb theta is singular at theta = 0.9 (inside the
    envelope); the determinant changes sign, the fast path refuses, and says where."""
    lft = pi_lft()
    D = lft.D.copy()
    D[0, 0] = 1.0 / 0.9
    bad = LFTSystem(lft.A, lft.B, lft.C, D, lft.blocks, lft.inputs, lft.outputs)
    ctrl = load_controller(write_lft(tmp_path / "ill.yaml", bad, kind="controller", name="ill"))
    check = check_fast_path(DiscreteLFT(ctrl, 0.01))
    assert not check.passed and "not well posed" in check.reason
    rt = ControllerRuntime(ctrl, 0.01)
    assert rt.discretisation == "exact" and "not well posed" in rt.discretisation_note


def test_pi_controller_fast_path_is_the_exact_hold(tmp_path):
    """No block feeds the PI's integrator: A(theta) = 0 everywhere, the scheme is the
    hold exactly (also the analytic PI test in test_ros_runtime runs on the fast path)."""
    path = write_pi_controller(tmp_path / "pi.yaml")
    fast, exact = ControllerRuntime(path, 0.01), ControllerRuntime(path, 0.01,
                                                                   discretisation="exact")
    assert fast.discretisation == "fast"
    for m, h in ((0.45, 2000.0), (0.6, 4572.0), (0.79, 7000.0)):
        f, e = fast.step(fc(m, h), 0.1, 0.02), exact.step(fc(m, h), 0.1, 0.02)
        assert abs(f.elevator - e.elevator) < 1e-14
    assert fast.fast_check.response_error < 1e-12


def test_designed_controller_fast_path_keeps_the_handling_qualities(synth_controller):
    """The session's D-K-D controller (lpv-design dkd + reduce): sampled-data loops with the
    paper LPV aircraft on the 5 x 5 grid of its envelope, 100 Hz, fast path vs exact hold:
    t1 and Delta t within 1 % everywhere (measured 0.04-0.06 %)."""
    from lpv_design.synthesis.pitch_rate_plant import load_weights
    from lpv_design.problems.f16_pitch import paper_lpv_model
    from lpv_ros.sampled_hq import compare_discretisations, envelope_grid

    ctrl, _ = synth_controller
    fast = ControllerRuntime(ctrl, 0.01)
    exact = ControllerRuntime(ctrl, 0.01, discretisation="exact")
    assert fast.discretisation == "fast", fast.discretisation_note
    print(fast.discretisation_note)
    model = paper_lpv_model()
    act = load_weights(str(Path(__file__).resolve().parents[1] / "params" /
                           "f16_weights_dkd.yaml")).actuator
    rows = compare_discretisations(model, act, fast, exact, envelope_grid(fast.ctrl))
    assert len(rows) == 25 and not [r for r in rows if "error" in r]
    t1 = max(abs(r["t1_rel"]) for r in rows)
    dt = max(abs(r["dt_rel"]) for r in rows)
    print(f"max |t1 fast/exact - 1| = {100 * t1:.4f} %, max |dt fast/exact - 1| = "
          f"{100 * dt:.4f} % over {len(rows)} loops")
    assert t1 < 0.01 and dt < 0.01


def _reference_loop(rt, path, traj, limits):
    """The runtime's step written out plainly (independent of its buffers and fused
    products): theta clamped, ``[[Phi, Gamma], [C, D]]`` by direct closure of the discrete
    LFT (solves; fast path) or the exact hold of the frozen controller, the limiter, and
    on limited samples the textbook Kalman recursion started at scipy's DARE solution."""
    import scipy.linalg

    ctrl, dt = load_controller(path), rt.dt
    dlft = DiscreteLFT(ctrl, dt) if rt.discretisation == "fast" else None
    x, last, P, out = np.zeros(ctrl.nstates), None, None, []
    for mach, alt, r, q in traj:
        theta = [min(1.0, max(-1.0, (v * f - b.center) / b.half_range))
                 for v, f, b in zip((mach, alt), ctrl.si_factors, ctrl.blocks)]
        if dlft is not None:
            M, _, _ = dlft.direct(theta)
            n = ctrl.nstates
            Phi, Gam, C, D = M[:n, :n], M[:n, n:], M[n:, :n], M[n:, n:]
        else:
            A, B, C, D = frozen_matrices(ctrl, theta)
            Phi, Gam = zoh(A, B, dt)
        u = np.array([r, q])
        lin = float((C @ x + D @ u)[0])
        total = min(max(lin, -limits.magnitude), limits.magnitude)
        if last is not None:
            total = min(max(total, last - limits.rate * dt), last + limits.rate * dt)
        x_next = Phi @ x + Gam @ u
        if total != lin:
            if P is None:
                P = scipy.linalg.solve_discrete_are(Phi.T, C.T, np.eye(len(x)), np.eye(1))
            S = float((C @ P @ C.T)[0, 0]) + 1.0
            L = (Phi @ P @ C.T / S)[:, 0]
            P = Phi @ P @ Phi.T + np.eye(len(x)) - S * np.outer(L, L)
            P = 0.5 * (P + P.T)
            x_next = x_next + L * (total - lin)
        x, last = x_next, total
        out.append((total, lin, total != lin))
    return out, x


@pytest.mark.parametrize("discretisation", ["auto", "exact"])
def test_step_is_the_plain_recursion_sample_for_sample(tmp_path, discretisation):
    """ControllerRuntime.step (cached augmented matrix, fused products, state in the
    product's buffer, fewer-product Riccati step) against :func:`_reference_loop`: every
    sample's command, unlimited output and limited flag, and the final state; Mach and
    altitude move every sample, part of the run repeats one point (the cache), and the
    command drives the output into the 0.05 rad magnitude and 0.5 rad/s rate limits for
    stretches (the anti-windup recursion) and out again."""
    path = write_lft(tmp_path / "r.yaml", random_lft(0), kind="controller", name="r")
    limits = Limits(0.05, 0.5)
    rt = ControllerRuntime(path, 0.01, limits=limits, discretisation=discretisation)
    assert rt.discretisation == ("fast" if discretisation == "auto" else "exact"), \
        rt.discretisation_note
    k = np.arange(400)
    hold = (k > 150) & (k < 200)                        # one point: the cache
    mach = np.where(hold, 0.62, 0.45 + 0.4 * k / 400)   # up to 0.85: clamped
    alt = np.where(hold, 4000.0, 3000.0 + 2000.0 * np.sin(0.02 * k))
    r = np.where((k // 60) % 2 == 1, 0.6, -0.05)
    q = 0.02 * np.sin(0.1 * k)
    traj = list(zip(mach, alt, r, q))
    ref, x_ref = _reference_loop(rt, path, traj, limits)
    got = [rt.step(fc(m, h), rr, qq) for m, h, rr, qq in traj]
    flags = [g.limited for g in got]
    assert flags == [f for _, _, f in ref]
    assert 40 < sum(flags) < 360, sum(flags)          # both regimes ran
    assert sum(g.clamped for g in got) > 10 and sum(not g.recomputed for g in got) >= 48
    scale = max(abs(t) for t, _, _ in ref)
    err = max(max(abs(g.elevator - t), abs(g.delta_linear - lin)) for g, (t, lin, _)
              in zip(got, ref))
    assert err < 1e-10 * scale, err
    assert np.max(np.abs(rt.x - x_ref)) < 1e-9 * max(1.0, np.max(np.abs(x_ref)))
