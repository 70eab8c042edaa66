"""Controller banks in scheduler_node over real DDS.

* node handling with hand-made PI patch banks (tests/test_bank_runtime.py
  helpers): a bad bank file leaves the node unconfigured naming the patch and
  field; hot reload controller -> bank -> controller is bumpless; /diagnostics
  reports ``active_patch`` and ``patch_switches`` as Mach moves;
* closed loop with a 2-patch bank designed in this session by
  ``lpv-design bank`` (D-K-D per patch on the paper LPV plant, split in Mach,
  overlap 0.1; no checked-in numbers): plant_node ``f16_paper_lpv``
  accelerating through the patch boundary in lockstep, pitch-rate steps; the
  switch is on /diagnostics, the elevator command has no jump at the switch,
  the loop tracks; ROS and the offline bank runtime agree sample for sample.
  The designed bank (3 D-K-D iterations, 3x3 mu grid, 73 frequencies per
  patch: minutes) runs with ``-m slow``; the default variant flies the same
  manoeuvre with the hand-made PI patch bank (no design run). A 1-iteration
  design (plain LPV synthesis per patch, ~8 s) is no substitute: with the 60
  deg/s rate limit its loop rides the rate limit after a 5 deg/s step.
"""

import json
import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from _ros_fixtures import pi_lft, square_csv, trim_table, write_pi_controller
from lpv_design.bank import read_bank
from lpv_ros.bank_runtime import BankRuntime
from sim_nodes.demo_flight import LoopHarness, default_domain_id, run_lockstep
from sim_nodes.offline import simulate_closed_loop
from sim_nodes.plant_sim import PlantConfig
from sim_nodes.profiles import make_profile
from test_bank_runtime import ALT, HIGH, LOW, write_patch_bank
from test_ros_failsafe import SCHED, Feeder, _wait_diag

pytestmark = [pytest.mark.ros, pytest.mark.realtime]

ROOT = Path(__file__).resolve().parents[1]
STEP = math.radians(5.0)
ERROR, OK = 2, 0


def _pi_bank(d):
    return write_patch_bank(d, [
        ("low", pi_lft(kp=2.0, ki=8.0), {"mach": LOW, "altitude": ALT}),
        ("high", pi_lft(kp=1.4, ki=5.5, a_m=-0.3), {"mach": HIGH, "altitude": ALT})],
        trim=trim_table())


def _harness(ctrl_file, offset):
    return LoopHarness(scheduler={"controller_file": str(ctrl_file), **SCHED},
                       domain_id=default_domain_id(offset))


def _reload_bumplessly(h, node, path):
    """Hot-reload ``controller_file`` and check the elevator command has no jump (< 2e-3 rad)."""
    from rclpy.parameter import Parameter

    n0 = len(h.rec.data["elevator"])
    res = node.set_parameters([Parameter("controller_file", value=str(path))])[0]
    assert res.successful, res.reason
    h.wait_for(lambda r: len(r.data["elevator"]) > n0 + 30, 5.0, "samples after reload")
    seq = h.rec.data["elevator"][n0 - 5:]
    assert max(abs(b - a) for a, b in zip(seq, seq[1:])) < 2e-3


def test_bad_bank_file_leaves_node_unconfigured_naming_patch_and_field(tmp_path):
    bank = _pi_bank(tmp_path)
    # break the second patch's controller file: a wrong output name
    bad = tmp_path / "high.yaml"
    bad.write_text(bad.read_text().replace("name: elevator_cmd", "name: de"))
    with _harness(bank, 21) as h:
        d = _wait_diag(h, lambda d: d[2] == ERROR, what="ERROR diagnostics")
        assert d[4]["state"] == "unconfigured"
        assert str(bank) in d[3] and "patch 'high'" in d[3] and "'outputs'" in d[3], d[3]
        assert h.nodes["scheduler"].runtime is None
        time.sleep(0.3)
        assert len(h.rec.data["elevator"]) == 0


def test_bank_diagnostics_switch_and_hot_reload_both_ways(tmp_path):
    from rclpy.parameter import Parameter

    bank = _pi_bank(tmp_path)
    single = write_pi_controller(tmp_path / "pi.yaml", trim=trim_table())
    broken = tmp_path / "broken_bank.yaml"
    broken.write_text("format: lpv-bank/1\npatches: []\n")
    with _harness(single, 22) as h, Feeder(h, mach=0.5) as f:
        node = h.nodes["scheduler"]
        h.wait_for(lambda r: len(r.data["elevator"]) > 50, 20.0, "controller running")
        d = _wait_diag(h, lambda d: d[2] == OK)
        assert d[4]["controller_kind"] == "controller" and d[4]["active_patch"] == ""
        # controller -> bank (bumpless)
        _reload_bumplessly(h, node, bank)
        d = _wait_diag(h, lambda d: d[4].get("controller_kind") == "bank")
        assert d[4]["active_patch"] == "low" and d[4]["patch_switches"] == "0"
        assert d[4]["patches"] == "['low', 'high']"
        assert d[4]["discretisation"] == "fast"
        assert d[4]["discretisation_note"].count("fast path") == 2, d[4]
        # Mach into the overlap: no switch; beyond the low box: switch to 'high'
        f.values["mach"] = 0.6
        time.sleep(0.3)
        d = _wait_diag(h, lambda d: True)
        assert d[4]["active_patch"] == "low" and d[4]["patch_switches"] == "0"
        n1 = len(h.rec.data["elevator"])
        for m in np.linspace(0.6, 0.7, 101):         # ~1 s ramp (a step would jump the gains)
            f.values["mach"] = float(m)
            time.sleep(0.01)
        d = _wait_diag(h, lambda d: d[4].get("patch_switches") == "1", what="patch switch")
        assert d[4]["active_patch"] == "high" and d[2] == OK
        seq = h.rec.data["elevator"][n1 - 5:]
        assert max(abs(b - a) for a, b in zip(seq, seq[1:])) < 2e-3
        # a bad bank is rejected with the bank error; the bank keeps running
        res = node.set_parameters([Parameter("controller_file", value=str(broken))])[0]
        assert not res.successful and "field 'patches'" in res.reason, res.reason
        assert isinstance(node.runtime, BankRuntime)
        # ~/reload re-reads the bank: active patch and switch count carried over
        from std_srvs.srv import Trigger
        cli = h.recorder.create_client(Trigger, "/scheduler_node/reload")
        assert cli.wait_for_service(timeout_sec=5.0)
        fut = cli.call_async(Trigger.Request())
        h.wait_for(lambda r: fut.done(), 5.0, "reload service")
        assert fut.result().success, fut.result().message
        d = _wait_diag(h, lambda d: d[4]["reloads"] == "2")
        assert d[4]["active_patch"] == "high" and d[4]["patch_switches"] == "1"
        # bank -> controller again
        _reload_bumplessly(h, node, single)
        d = _wait_diag(h, lambda d: d[4].get("controller_kind") == "controller")
        assert int(d[4]["reload_failures"]) == 1


# ---------------------------------------------------------------- designed bank, closed loop
def _design_bank(d, iterations, grid, omegas):
    cmd = ["bank", "--problem", "f16-paper", "--weights",
           str(ROOT / "params/f16_weights_dkd.yaml"), "--patches", "2x1", "--overlap", "0.1",
           "--iterations", str(iterations), "--grid", str(grid), "--omega-points", str(omegas),
           "--out", str(d)]
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "lpv_design.cli", *cmd, "--json"],
                          capture_output=True, text=True, timeout=1800)
    if proc.returncode != 0:
        pytest.fail(f"`lpv-design {' '.join(cmd)}` failed (exit {proc.returncode}):\n"
                    f"{proc.stderr[-3000:]}")
    out = json.loads(proc.stdout)
    out["wall_s"] = time.perf_counter() - t0
    return Path(out["files"]["bank"]), out


@pytest.fixture(scope="session")
def full_bank(tmp_path_factory):
    return _design_bank(tmp_path_factory.mktemp("bank_full"), 3, 3, 73)


def _fly_through_boundary(bank_file, tmp_path, seconds, mach0=0.5, mach_rate=0.02, period=3.0):
    """Lockstep flight over DDS accelerating through the patch boundary; returns arrays,
    diagnostics, the offline reference and the switch sample."""
    rate = 100.0
    n = int(seconds * rate)
    edges = square_csv(tmp_path / "sq.csv", STEP, period, seconds - 0.5)
    plant_extra = {"mach_rate": mach_rate, "lpv_trim": "zero"}
    t0 = time.perf_counter()
    arr, diags = run_lockstep(bank_file, n, model="f16_paper_lpv", mach=mach0,
                              altitude_m=3000.0, rate_hz=rate, profile="csv", start_s=0.0,
                              pilot_extra={"csv_file": str(tmp_path / "sq.csv")},
                              plant_extra=plant_extra,
                              scheduler_extra={"diagnostics_period_s": 0.5})
    wall = time.perf_counter() - t0
    rt = BankRuntime(bank_file, 0.01)
    rec = simulate_closed_loop(rt, PlantConfig(model="f16_paper_lpv", mach=mach0,
                                               altitude_m=3000.0, **plant_extra),
                               make_profile("csv", csv_file=str(tmp_path / "sq.csv"),
                                            start_s=0.0), n)
    return arr, diags, rec, rt, edges, wall


def _check_flight(bank_file, arr, diags, rec, rt, edges, label, ratio_band):
    bank = read_bank(bank_file)
    hi0 = bank.patches[0].box["mach"][1]
    e, q, qc, mach = arr["elevator"], arr["q"], arr["q_cmd"], arr["mach"]
    n = len(q)
    # the switch: offline runtime switched once, where the Mach first left patch 0
    k = int(np.argmax(mach > hi0))
    assert mach[k] > hi0 >= mach[k - 1] and rt.switches == 1
    assert rt.last_switch["from"] == bank.patches[0].name
    # reported on /diagnostics
    sched = [d for d in diags if d[1].startswith("scheduler_node")]
    before = [d[4].get("active_patch") for d in sched if d[4].get("patch_switches") == "0"]
    after = [d for d in sched if d[4].get("patch_switches") == "1"]
    assert bank.patches[0].name in before, before
    assert after and after[-1][4]["active_patch"] == bank.patches[1].name
    # no jump: change into the switch sample and the 3 after vs the non-switching changes
    de = np.abs(np.diff(e))
    at = de[k - 1:k + 3].max()
    local = max(de[k - 21:k - 1].max(), de[k + 3:k + 23].max())
    away = np.ones(len(de), bool)
    away[k - 1:k + 3] = False
    for t_edge in edges:                       # command steps: large changes by design
        j = int(round(t_edge * 100))
        away[max(j - 1, 0):j + 30] = False
    typical = np.percentile(de[away], 99)
    print(f"{label}: switch at k={k} (M {mach[k]:.4f}): |de| {at * 1e3:.3f} mrad; local "
          f"max {local * 1e3:.3f}, 99th pct away from steps {typical * 1e3:.3f}, max at the "
          f"steps {de[~away].max() * 1e3:.3f} mrad; mismatch before alignment "
          f"{rt.last_switch['mismatch'] * 1e3:.3f} mrad (warm {rt.last_switch['warm']})")
    assert at < 2e-3, at
    assert at < 3.0 * max(local, typical), (at, local, typical)
    # stable and tracking: settled q change over each command step (mean of the last 0.5 s
    # of the segment minus that of the previous one) against the commanded change
    bounds = [int(round(t * 100)) for t in edges] + [n]
    settled = [float(np.mean(q[max(b - 50, 0):b])) for b in bounds]
    ratios = []
    for i in range(1, len(bounds)):
        dc = qc[bounds[i - 1]] - qc[bounds[i - 1] - 1]
        ratios.append((settled[i] - settled[i - 1]) / dc)
    print(f"{label}: settled dq / dq_cmd per step {np.round(ratios, 3).tolist()} "
          f"(band {ratio_band})")
    assert all(ratio_band[0] <= r <= ratio_band[1] for r in ratios), ratios
    assert np.all(np.isfinite(q)) and np.max(np.abs(q)) < 2.0 * STEP
    tail = q[-50:]
    assert np.ptp(tail) < 0.05 * STEP, np.ptp(tail)          # settled, not diverging
    # ROS == offline bank runtime, sample for sample
    dq = np.max(np.abs(q - rec.q))
    print(f"{label}: max |dq| ROS vs offline bank runtime {dq:.2e} rad/s over {n} samples")
    assert dq < 1e-9 and np.max(np.abs(e - rec.elevator_cmd)) < 1e-9
    return k, at


def test_pi_bank_flies_through_the_patch_boundary(tmp_path):
    """Default variant (no design run): two different scheduled PI patch controllers."""
    bank_file = write_patch_bank(tmp_path, [
        ("low", pi_lft(kp=2.0, ki=8.0), {"mach": LOW, "altitude": ALT}),
        ("high", pi_lft(kp=1.4, ki=5.5, a_m=-0.3), {"mach": HIGH, "altitude": ALT})],
        name="pi_bank.yaml")
    arr, diags, rec, rt, edges, wall = _fly_through_boundary(bank_file, tmp_path, 9.0)
    print(f"flight 900 samples over DDS: {wall:.1f} s wall")
    # PI: integral action, settles on the command
    _check_flight(bank_file, arr, diags, rec, rt, edges, "PI bank", (0.95, 1.05))


@pytest.mark.slow
def test_full_design_bank_flies_through_the_patch_boundary(full_bank, tmp_path):
    bank_file, design = full_bank
    print(f"bank design: {design['wall_s']:.1f} s, mu per patch "
          f"{[round(p['mu_reduced'], 3) for p in design['patches']]}")
    arr, diags, rec, rt, edges, wall = _fly_through_boundary(bank_file, tmp_path, 12.0,
                                                             mach0=0.47)
    print(f"flight 1200 samples over DDS: {wall:.1f} s wall")
    # measured settled ratios 0.7-1.0 (the Mach-half patches keep the whole altitude range)
    k, at = _check_flight(bank_file, arr, diags, rec, rt, edges, "full bank", (0.6, 1.15))
    # the standby warm-up matters for designed patches: without it (zero state + minimum-norm
    # alignment) the same switch changes the command by ~8x more (measured 3.0 vs 0.39 mrad)
    cold = BankRuntime(bank_file, 0.01, warm_start=False)
    rec_c = simulate_closed_loop(cold, PlantConfig(model="f16_paper_lpv", mach=0.47,
                                                   altitude_m=3000.0, mach_rate=0.02,
                                                   lpv_trim="zero"),
                                 make_profile("csv", csv_file=str(tmp_path / "sq.csv"),
                                              start_s=0.0), len(arr["q"]))
    at_cold = np.abs(np.diff(rec_c.elevator_cmd))[k - 1:k + 3].max()
    print(f"full bank: |de| at the switch warm {at * 1e3:.3f} mrad, cold {at_cold * 1e3:.3f} "
          f"mrad (mismatch before alignment cold {cold.last_switch['mismatch'] * 1e3:.2f} mrad)")
    assert at < 0.5 * at_cold
