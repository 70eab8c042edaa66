"""Controller-bank runtime (lpv_ros/bank_runtime.py): no ROS, fast.

Patch controllers here are hand-made test controllers (tests/_ros_fixtures.py),
re-parametrised onto sub-boxes of the envelope by :func:`on_box` (exact: the
frozen controller at every physical point is unchanged, checked below), so a
bank of copies of ONE controller must reproduce that controller -- the
independent reference for the switching logic and the bumpless transfer.
Banks of *different* controllers (different PI gains) check continuity in a
closed loop with the paper LPV plant.
"""

import math

import numpy as np
import pytest

from _ros_fixtures import fc, pi_lft, random_lft, trim_table
from lpv_design.bank import read_bank, write_bank
from lpv_design.errors import ModelFileError
from lpv_design.io import read_lft, write_lft
from lpv_design.lft import Block, LFTSystem, Signal
from lpv_ros.bank_runtime import BankRuntime, continue_from, make_runtime
from sim_nodes.offline import simulate_closed_loop
from lpv_ros.runtime import ControllerRuntime, Limits
from sim_nodes.plant_sim import PlantConfig
from sim_nodes.profiles import make_profile

NOLIM = Limits(math.inf, math.inf)
ALT = (1524.0, 7620.0)
LOW, HIGH = (0.4, 0.65), (0.55, 0.8)          # Mach boxes, overlap [0.55, 0.65]


def on_box(lft, box):
    """The same scheduled controller with its blocks re-normalised to ``box`` {name: (lo, hi)}.

    theta_old = a + b theta_new per block; the constant part ``a`` is closed into M
    (w = a z + b w'), so Fu(M', theta_new) = Fu(M, theta_old) exactly.
    """
    blocks, a, b = [], [], []
    for blk in lft.blocks:
        lo, hi = box[blk.name]
        c, h = 0.5 * (lo + hi), 0.5 * (hi - lo)
        blocks.append(Block.scheduling(blk.name, c, h, blk.units, size=blk.size))
        a += [(c - blk.center) / blk.half_range] * blk.size
        b += [h / blk.half_range] * blk.size
    nb, n = len(a), lft.nstates
    Da, Db = np.diag(a), np.diag(b)
    A, B, C, D = lft.A, lft.B, lft.C, lft.D
    Bb, Bu, Cb, Cy = B[:, :nb], B[:, nb:], C[:nb], C[nb:]
    Dbb, Dbu, Dyb, Dyu = D[:nb, :nb], D[:nb, nb:], D[nb:, :nb], D[nb:, nb:]
    G = np.linalg.inv(np.eye(nb) - Dbb @ Da)
    A2 = A + Bb @ Da @ G @ Cb
    Bb2 = Bb @ (Da @ G @ Dbb @ Db + Db)
    Bu2 = Bu + Bb @ Da @ G @ Dbu
    Cb2, Dbb2, Dbu2 = G @ Cb, G @ Dbb @ Db, G @ Dbu
    Cy2 = Cy + Dyb @ Da @ G @ Cb
    Dyb2 = Dyb @ (Da @ G @ Dbb @ Db + Db)
    Dyu2 = Dyu + Dyb @ Da @ G @ Dbu
    assert A2.shape == (n, n)
    return LFTSystem(A2, np.hstack([Bb2, Bu2]), np.vstack([Cb2, Cy2]),
                     np.block([[Dbb2, Dbu2], [Dyb2, Dyu2]]), tuple(blocks), lft.inputs,
                     lft.outputs, lft.states)


def write_patch_bank(d, lfts_boxes, trim=None, name="bank.yaml"):
    """Write one controller file per (name, lft, box) and a bank file listing them."""
    entries = []
    for pname, lft, box in lfts_boxes:
        path = write_lft(d / f"{pname}.yaml", on_box(lft, box), kind="controller", name=pname,
                         trim=trim)
        entries.append((pname, path))
    return write_bank(d / name, entries, description="test bank")


@pytest.fixture
def rand_bank(tmp_path):
    lft = random_lft(3)
    full = write_lft(tmp_path / "full.yaml", lft, kind="controller", name="full",
                     trim=trim_table())
    bank = write_patch_bank(tmp_path, [("low", lft, fc(LOW, ALT)),
                                       ("high", lft, fc(HIGH, ALT))],
                            trim=trim_table())
    return lft, full, bank


def test_on_box_is_exact_reparametrisation():
    lft = random_lft(3)
    sub = on_box(lft, fc(HIGH, (3000.0, 6000.0)))
    assert sub.blocks[0].center == pytest.approx(0.675) and sub.blocks[1].half_range == 1500.0
    for m, h in ((0.56, 3100.0), (0.7, 4500.0), (0.79, 5999.0)):
        ref = lft.evaluate(fc(m, h))
        new = sub.evaluate(fc(m, h))
        for x, y in ((ref.A, new.A), (ref.B, new.B), (ref.C, new.C), (ref.D, new.D)):
            np.testing.assert_allclose(y, x, rtol=1e-10, atol=1e-10)


def _ramp(n, m0, m1):
    return np.concatenate([np.linspace(m0, m1, n // 2), np.linspace(m1, m0, n - n // 2)])


def _inputs(n, seed=1):
    t = np.arange(n) * 0.01
    r = 0.05 * np.sin(2 * np.pi * 0.4 * t) + 0.02 * np.sin(2 * np.pi * 1.3 * t + 1.0)
    q = 0.04 * np.sin(2 * np.pi * 0.4 * t - 0.6) + 1e-3 * np.random.default_rng(seed).standard_normal(n)
    return r, q


def test_bank_of_one_patch_equals_single_runtime(tmp_path):
    lft = random_lft(2)
    path = write_lft(tmp_path / "c.yaml", lft, kind="controller", name="c", trim=trim_table())
    bank = write_bank(tmp_path / "one.yaml", [("only", path)])
    lim = Limits(0.03, 0.5)                        # limits and anti-windup active at times
    single = ControllerRuntime(path, 0.01, limits=lim)
    one = BankRuntime(bank, 0.01, limits=lim)
    n = 400
    machs = _ramp(n, 0.3, 0.95)                    # leaves the box: clamped samples too
    r, q = _inputs(n)
    single.prime(fc(machs[0], 4000.0))
    one.prime(fc(machs[0], 4000.0))
    clamped = limited = 0
    for k in range(n):
        a = single.step(fc(machs[k], 4000.0 + 2.0 * k), r[k] * 4, q[k] * 4)
        b = one.step(fc(machs[k], 4000.0 + 2.0 * k), r[k] * 4, q[k] * 4)
        assert a == b, k                           # every field identical (not approx)
        np.testing.assert_array_equal(single.x, one.x)
        clamped += a.clamped
        limited += a.limited
    assert clamped > 50 and limited > 10 and one.switches == 0
    h1 = single.hold_trim(fc(0.9, 9000.0))
    h2 = one.hold_trim(fc(0.9, 9000.0))
    assert h1 == h2


def test_switch_exactly_when_leaving_the_active_box(rand_bank):
    _, _, bank = rand_bank
    rt = BankRuntime(bank, 0.01, limits=NOLIM)
    boxes = {p.name: p.lft.blocks[0] for p in read_bank(bank).patches}
    hi_low = boxes["low"].center + boxes["low"].half_range       # 0.65 from the files
    lo_high = boxes["high"].center - boxes["high"].half_range    # 0.55
    n = 600
    machs = _ramp(n, 0.45, 0.75)
    r, q = _inputs(n)
    log = []
    rt.prime(fc(machs[0], 4000.0))
    for k in range(n):
        rt.step(fc(machs[k], 4000.0), r[k], q[k])
        log.append(rt.active_patch)
    up = next(k for k in range(1, n) if log[k] != log[k - 1])
    assert log[0] == "low" and log[up] == "high"
    assert machs[up] > hi_low and machs[up - 1] <= hi_low        # first sample outside
    down = next(k for k in range(up + 1, n) if log[k] != log[k - 1])
    assert log[down] == "low"
    assert machs[down] < lo_high and machs[down - 1] >= lo_high
    assert rt.switches == 2 and len(set(log[up:down])) == 1
    assert rt.last_switch["from"] == "high" and rt.last_switch["to"] == "low"


@pytest.mark.parametrize("start, expect", [(0.5, "low"), (0.7, "high")])
def test_no_chattering_for_a_point_oscillating_in_the_overlap(rand_bank, start, expect):
    _, _, bank = rand_bank
    rt = BankRuntime(bank, 0.01, limits=NOLIM)
    n = 800
    t = np.arange(n) * 0.01
    r, q = _inputs(n)
    machs = np.full(n, start)
    machs[50:] = 0.6 + 0.045 * np.sin(2 * np.pi * 3.0 * t[50:])   # inside [0.55, 0.65]
    # altitude noise across the whole range does not matter (both boxes span it)
    alts = 4572.0 + 2900.0 * np.sin(2 * np.pi * 7.0 * t)
    rt.prime(fc(start, 4572.0))
    names = []
    for k in range(n):
        rt.step(fc(machs[k], alts[k]), r[k], q[k])
        names.append(rt.active_patch)
    # the point crosses the other box's edge 24 times per direction, and stays in the overlap
    crossings = int(np.sum(np.diff(np.sign(machs[50:] - (0.55 if expect == "high" else 0.65)))
                           != 0))
    assert set(names) == {expect} and rt.switches == 0, (crossings, rt.switches)
    # a point oscillating *across* the active box's edge does switch back and forth: the
    # hysteresis band is the overlap, not more
    rt2 = BankRuntime(bank, 0.01, limits=NOLIM)
    rt2.prime(fc(0.5, 4572.0))
    for k in range(400):
        rt2.step(fc(0.6 + 0.1 * math.sin(2 * math.pi * 2.0 * k * 0.01), 4572.0), r[k], q[k])
    assert rt2.switches == 16     # 8 periods of 0.5..0.7: leaves low above 0.65, high below 0.55


def _bank_vs_single(full, bank, warm, n=600):
    # exact zero-order hold: a function of the frozen system only, so the re-normalised
    # copies discretise exactly like the full controller (the fast path is fitted at each
    # patch's own centre and differs from the full controller's by ~1e-7 here)
    single = ControllerRuntime(full, 0.01, limits=NOLIM, discretisation="exact")
    rt = BankRuntime(bank, 0.01, limits=NOLIM, warm_start=warm, discretisation="exact")
    machs = _ramp(n, 0.45, 0.75)
    alts = np.linspace(2000.0, 7000.0, n)
    r, q = _inputs(n)
    a, b, names, xerr = [], [], [], []
    for k in range(n):
        a.append(single.step(fc(machs[k], alts[k]), r[k], q[k]).elevator)
        b.append(rt.step(fc(machs[k], alts[k]), r[k], q[k]).elevator)
        names.append(rt.active_patch)
        other = rt.runtimes[1 - rt.active]
        xerr.append(np.linalg.norm(other.x - single.x) if rt._tracking[1 - rt.active]
                    else np.nan)
    sw = [k for k in range(1, n) if names[k] != names[k - 1]]
    return np.array(a), np.array(b), sw, np.array(xerr)


def test_bank_of_copies_reproduces_the_controller_warm_and_cold(rand_bank):
    """Two patches holding the SAME controller: the bank should reproduce it.

    The switch sample must equal the controller exactly: the handover target is the old
    patch's output at the measured point (theta just beyond 1), and alignment meets it.
    Warm start: the standby copy's state error contracts under Phi - L C over the 100
    overlap samples (measured 0.024 -> 0.003, the observer's slow poles are ~0.96-0.97 per
    sample for this controller: Q = I, R = 1 Kalman gain), so the remaining mismatch after
    the switch is that residual state error; cold start (zero state + minimum-norm
    alignment) has the whole state wrong.
    """
    _, full, bank = rand_bank
    a, warm, sw, xerr = _bank_vs_single(full, bank, True)
    _, cold, sw_c, _ = _bank_vs_single(full, bank, False)
    assert len(sw) == 2 and sw_c == sw
    scale = np.max(np.abs(a - a.mean()))
    assert scale > 0.01
    k0, k1 = sw
    assert abs(warm[k0] - a[k0]) < 1e-12 and abs(cold[k0] - a[k0]) < 1e-12
    # second switch: the old patch carries the residual state error of the first; the
    # switch adds no jump of its own
    assert abs(warm[k1] - a[k1]) <= 1.5 * abs(warm[k1 - 1] - a[k1 - 1]) + 1e-12
    # standby state error while tracking before the first switch: contracts
    tr = xerr[:sw[0]][np.isfinite(xerr[:sw[0]])]
    assert len(tr) >= 90 and tr[-1] < 0.25 * tr[0], (tr[0], tr[-1])
    err_warm, err_cold = np.max(np.abs(warm - a)), np.max(np.abs(cold - a))
    print(f"copies: max |bank - single| warm {err_warm:.2e}, cold {err_cold:.2e} rad "
          f"(signal scale {scale:.3f} rad); standby state error {tr[0]:.3f} -> {tr[-1]:.4f}")
    assert err_warm < 0.25 * err_cold
    assert err_warm < 0.02 * scale


def _pi_bank(d):
    """Two genuinely different scheduled PI patch controllers split in Mach."""
    return write_patch_bank(d, [
        ("low", pi_lft(kp=2.0, ki=8.0), fc(LOW, ALT)),
        ("high", pi_lft(kp=1.4, ki=5.5, a_m=-0.3), fc(HIGH, ALT))])


def test_switch_continuity_in_closed_loop_with_different_patches(tmp_path):
    """Paper LPV plant accelerating through the overlap under a multisine command.

    Reference: the step-to-step change of the same command over the 20 samples before
    and the 20 after the switch (the non-switching changes, including the new patch's
    different dynamics). Tolerance: the change into the switch sample and the 3 after
    must stay below 1.5x the largest reference change (a bump as large as one typical
    sample change would give about 2x) and below 2e-3 rad (the bound used for the
    fail-safe resume, 1/5 of the 60 deg/s rate limit per sample).
    """
    bank = _pi_bank(tmp_path)
    n = 1200
    cfg = PlantConfig(model="f16_paper_lpv", mach=0.5, altitude_m=4000.0, lpv_trim="zero",
                      mach_rate=0.02)
    prof = make_profile("multisine", math.radians(5.0), 0.5, 9.0, frequencies_hz=(0.3, 0.8))
    results = {}
    for warm in (True, False):
        rt = BankRuntime(bank, 0.01, warm_start=warm)
        rec = simulate_closed_loop(rt, cfg, prof, n)
        assert rt.switches == 1
        k = int(np.argmax(rec.mach > 0.65 + 1e-12))
        de = np.abs(np.diff(rec.elevator_cmd))          # de[j] = |e[j+1] - e[j]|
        before = max(de[k - 21:k - 1].max(), de[k + 3:k + 23].max())
        at = de[k - 1:k + 3].max()
        results[warm] = (at, before)
        assert at < 1.5 * before and at < 2e-3, (warm, at, before)
    print({("warm" if w else "cold"): f"|de| switch {a:.2e} vs before {b:.2e} rad"
           for w, (a, b) in results.items()})
    # stable and tracking: q follows the command (error small against the command swing)
    # and returns to 0 after it (t >= 9.5 s)
    live = (rec.t > 1.5) & (rec.t < 9.5)
    err = np.max(np.abs(rec.q - rec.q_cmd)[live])
    print(f"tracking error {err:.4f} rad/s vs command peak {np.max(np.abs(rec.q_cmd)):.4f}")
    assert err < 0.5 * np.max(np.abs(rec.q_cmd))
    assert np.max(np.abs(rec.q[-150:])) < 0.02 * math.radians(5.0)


def test_make_runtime_dispatches_and_hot_reload_is_bumpless(tmp_path, rand_bank):
    _, full, bank = rand_bank
    assert isinstance(make_runtime(bank, 0.01), BankRuntime)
    assert isinstance(make_runtime(full, 0.01, warm_start=True), ControllerRuntime)
    single = ControllerRuntime(full, 0.01)
    for _ in range(30):
        last = single.step(fc(0.62, 5000.0), 0.05, 0.01)
    b = continue_from(make_runtime(bank, 0.01), single, fc(0.62, 5000.0), 0.05, 0.01)
    assert b.active_patch == "high"   # overlap point, nearest centre (theta 0.76 vs -0.44)
    first = b.step(fc(0.62, 5000.0), 0.05, 0.01)
    assert first.elevator == pytest.approx(last.elevator, abs=1e-12)
    # same bank reloaded: active patch and every patch state carried over, then the reload
    # alignment (as ControllerRuntime.reloaded: output = deviation applied last)
    for _ in range(5):
        b.step(fc(0.6, 5000.0), 0.05, 0.02)              # both patches hold a state (overlap)
    b2 = b.reloaded(bank, fc(0.6, 5000.0), 0.05, 0.02)
    assert b2.active_patch == b.active_patch and b2.switches == b.switches
    np.testing.assert_array_equal(b2.runtimes[0].x, b.runtimes[0].x)      # standby 'low'
    assert b2.step(fc(0.6, 5000.0), 0.05, 0.02).elevator == pytest.approx(b.last_elevator,
                                                                        abs=1e-12)
    # bank -> single controller again
    s2 = b2.reloaded(full, fc(0.62, 5000.0), 0.05, 0.02)
    assert isinstance(s2, ControllerRuntime)
    assert s2.step(fc(0.62, 5000.0), 0.05, 0.02).elevator == pytest.approx(
        b2.last_elevator, abs=1e-12)


def test_hold_trim_switches_patch_and_resume_aligns(rand_bank):
    _, _, bank = rand_bank
    rt = BankRuntime(bank, 0.01)
    for _ in range(50):
        rt.step(fc(0.5, 4572.0), 0.05, 0.0)
    outs = [rt.hold_trim(fc(0.7, 4572.0)).elevator for _ in range(30)]   # jumps into 'high'
    assert rt.active_patch == "high" and rt.switches == 1
    trim = rt.trim_at(fc(0.7, 4572.0))
    assert outs[-1] == pytest.approx(trim, abs=1e-12)
    _, _, pt = rt.schedule(fc(0.7, 4572.0))
    assert abs(rt.align(fc(0.7, 4572.0), 0.05, 0.0, rt.last_elevator - rt.trim_at(pt))) < 1e-14
    assert rt.step(fc(0.7, 4572.0), 0.05, 0.0).elevator == pytest.approx(outs[-1], abs=1e-12)


def test_patch_the_runtime_cannot_use_is_named(tmp_path):
    lft = pi_lft()
    bad = LFTSystem(lft.A, lft.B, lft.C, lft.D, lft.blocks,
                    (Signal("q_ref", "rad/s"), Signal("pitch_rate", "rad/s")), lft.outputs)
    bank = write_patch_bank(tmp_path, [("low", bad, fc(LOW, ALT)),
                                       ("high", bad, fc(HIGH, ALT))])
    with pytest.raises(ModelFileError, match=r"bank\.yaml: patch 'low'.*field 'inputs'"):
        BankRuntime(bank, 0.01)
    with pytest.raises(ModelFileError, match="patch"):
        make_runtime(bank, 0.01)


def test_patch_controller_has_the_patch_box(rand_bank):
    _, _, bank = rand_bank
    rt = BankRuntime(bank, 0.01)
    assert rt.runtimes[1].ctrl.envelope["mach"] == pytest.approx(HIGH)
    assert rt.envelope["mach"] == pytest.approx((0.4, 0.8))
    assert read_lft(rt.runtimes[0].ctrl.path).name == "low"


def test_align_with_horizon_keeps_the_correction_in_the_free_response(tmp_path):
    """align(horizon=H): exact at the current sample, and the free response of the state
    change stays near the constant correction over H samples (least squares), better than
    the minimum-norm change; checked against an explicit propagation of Phi."""
    path = write_lft(tmp_path / "c.yaml", random_lft(5, n=6), kind="controller", name="c")
    out = {}
    for H in (1, 15):
        rt = ControllerRuntime(path, 0.01, limits=NOLIM)
        for k in range(40):
            rt.step(fc(0.6, 4572.0), 0.05 * math.sin(0.1 * k), 0.01)
        x0 = rt.x.copy()
        before = rt.output_at(fc(0.6, 4572.0), 0.05, 0.01)
        assert abs(rt.align(fc(0.6, 4572.0), 0.05, 0.01, before + 0.01, horizon=H)) < 1e-14
        (Phi, _, C, _), _ = rt.discretised((0.0, 0.0))
        dx, resp = rt.x - x0, []
        for _ in range(15):
            resp.append(float(C[0] @ dx))
            dx = Phi @ dx
        out[H] = np.array(resp)
    assert out[1][0] == pytest.approx(0.01, abs=1e-14)
    assert out[15][0] == pytest.approx(0.01, abs=1e-14)
    e1, e15 = (np.linalg.norm(out[h] - 0.01) for h in (1, 15))
    assert e15 < 0.5 * e1, (e1, e15)


def test_track_is_the_antiwindup_observer_at_frozen_theta(tmp_path):
    """ControllerRuntime.track at frozen theta == x+ = Phi x + Gamma u + L (d_applied - C x - D u)
    with L = antiwindup_riccati (DARE), computed here explicitly; the Riccati recursion stays
    at the DARE fixed point."""
    from lpv_ros.runtime import antiwindup_riccati

    path = write_lft(tmp_path / "c.yaml", random_lft(4, n=5), kind="controller", name="c",
                     trim=trim_table())
    rt = ControllerRuntime(path, 0.01)
    (Phi, Gam, C, D), _ = rt.discretised(rt.schedule(fc(0.62, 5000.0))[0])
    L = antiwindup_riccati(Phi, C, rt.aw_r)[1][:, 0]
    trim = rt.trim_at(rt.schedule(fc(0.62, 5000.0))[2])
    rng = np.random.default_rng(2)
    x = np.zeros(5)
    for _ in range(30):
        r, q, applied = rng.normal(0, 0.05, 3)
        err = rt.track(fc(0.62, 5000.0), r, q, applied)
        e_ref = applied - trim - (C[0] @ x + D[0] @ np.array([r, q]))
        x = Phi @ x + Gam @ np.array([r, q]) + L * e_ref
        assert err == pytest.approx(e_ref, abs=1e-12)
        np.testing.assert_allclose(rt.x, x, atol=1e-10)
    assert rt.last_elevator is None          # a standby controller commands nothing


def test_ensure_trim_schedule_handles_banks(tmp_path):
    from sim_nodes.offline import ensure_trim_schedule
    from sim_nodes.plant_sim import f16_trim_schedule
    from lpv_ros.runtime import TrimSchedule

    bank = _pi_bank(tmp_path)                            # patches without trim
    out, source = ensure_trim_schedule(bank, tmp_path / "run")
    assert out != bank and "F-16" in source
    rt = BankRuntime(out, 0.01)
    ref = f16_trim_schedule()
    ts = TrimSchedule(tuple(ref["parameters"]), tuple(np.array(a) for a in ref["grid"]),
                      np.array(ref["values"]["elevator_cmd"]))
    for m in (0.45, 0.7):
        res = rt.step(fc(m, 4000.0), 0.0, 0.0)
        assert res.trim == pytest.approx(ts(fc(m, 4000.0)), abs=1e-12)
    assert [p.name for p in read_bank(out).patches] == ["low", "high"]
    again, src = ensure_trim_schedule(out, tmp_path / "run2")
    assert again == out and src == "file"


def test_bank_runtime_does_not_import_rclpy():
    import subprocess
    import sys
    out = subprocess.run([sys.executable, "-c", "import lpv_ros.bank_runtime, sys; "
                          "print('rclpy' in sys.modules)"], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "False"
