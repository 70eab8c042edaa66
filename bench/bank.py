"""Benchmark: controller-bank runtime step vs single-controller runtime step (same process).

Rows ("what | ours | baseline | ratio"), all measured in this run, per-call
wall time of ``step`` in µs (median unless noted), the default discretisation
(each patch's fast path when its check passes, ``theta_tolerance=0``), theta
changing every sample:

* bank step with the point inside one patch only (no standby patch) vs a
  ``ControllerRuntime`` of that patch's controller file on the same points;
* bank step in the overlap (one standby patch warmed up:
  ``ControllerRuntime.track``, one more discretisation + one Riccati recursion
  step per sample) vs the single runtime; the same with ``warm_start=False``;
* the switching sample itself (patch selection, continuation of the old
  patch, horizon alignment, step) vs the single runtime's median step.

Bank: ``--bank FILE`` (default ``build/f16_bank/bank.yaml``, designed when
missing with ``lpv-design bank --problem f16-paper --weights
params/f16_weights_dkd.yaml --patches 2x1``: 3 D-K-D iterations per patch, 7
states, ~1 min). OpenBLAS is limited to one thread as in the nodes.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_BANK = ROOT / "build" / "f16_bank" / "bank.yaml"


def bank_file(path=None):
    """The bank to benchmark (designed into build/f16_bank when absent)."""
    p = Path(path) if path else DEFAULT_BANK
    if p.exists():
        return p
    if path:
        raise FileNotFoundError(f"bank file {p} does not exist")
    print(f"[bench] designing {p} with lpv-design bank (2x1 patches) ...", file=sys.stderr,
          flush=True)
    cmd = [sys.executable, "-m", "lpv_design.cli", "bank", "--problem", "f16-paper",
           "--weights", str(ROOT / "params" / "f16_weights_dkd.yaml"), "--patches", "2x1",
           "--out", str(p.parent)]
    proc = subprocess.run(cmd, stdout=subprocess.DEVNULL)
    if proc.returncode != 0 or not p.exists():
        raise RuntimeError(f"lpv-design bank failed (exit {proc.returncode}), no {p}")
    return p


def _time_steps(rt, machs, alts, q):
    pc = time.perf_counter_ns
    out = np.empty(len(machs))
    rt.prime({"mach": machs[0], "altitude": alts[0]})
    for k in range(len(machs)):
        t0 = pc()
        rt.step({"mach": machs[k], "altitude": alts[k]}, 0.05, q[k])
        out[k] = pc() - t0
    return out / 1e3


def measure(path, n=2000):
    """Timings [µs] and switch counts; see the module docstring."""
    from lpv_design.bank import read_bank
    from lpv_ros.bank_runtime import BankRuntime
    from lpv_ros.runtime import ControllerRuntime

    bank = read_bank(path)
    p0, p1 = bank.patches[0], bank.patches[1]
    (m0, m0_hi), (m1_lo, _) = p0.box["mach"], p1.box["mach"]
    alo, ahi = p0.box["altitude"]
    q = 0.01 * np.sin(np.arange(n) * 0.05)
    alts = np.linspace(alo + 0.1 * (ahi - alo), ahi - 0.1 * (ahi - alo), n)
    # inside patch 0 only (below the overlap), and inside the overlap
    only = np.linspace(m0 + 0.05 * (m1_lo - m0), m1_lo - 0.05 * (m1_lo - m0), n)
    over = np.linspace(m1_lo + 0.1 * (m0_hi - m1_lo), m0_hi - 0.1 * (m0_hi - m1_lo), n)
    res = {}
    for label, machs in (("only", only), ("overlap", over)):
        single = _time_steps(ControllerRuntime(p0.path, 0.01), machs, alts, q)
        warm = BankRuntime(bank, 0.01)
        t_warm = _time_steps(warm, machs, alts, q)
        cold = BankRuntime(bank, 0.01, warm_start=False)
        t_cold = _time_steps(cold, machs, alts, q)
        assert warm.switches == 0 and cold.switches == 0
        res[label] = {"single": single[100:], "warm": t_warm[100:], "cold": t_cold[100:]}
    # switching samples: Mach oscillating across the whole overlap (0.5 Hz at 100 Hz)
    t = np.arange(n) * 0.01
    mid, amp = 0.5 * (m1_lo + m0_hi), 0.5 * (m0_hi - m1_lo) + 0.02
    osc = mid + amp * np.sin(2 * np.pi * 0.5 * t)
    rt = BankRuntime(bank, 0.01)
    pc = time.perf_counter_ns
    rt.prime({"mach": osc[0], "altitude": alts[0]})
    sw_times, before = [], rt.switches
    for k in range(n):
        t0 = pc()
        rt.step({"mach": osc[k], "altitude": alts[k]}, 0.05, q[k])
        dt = (pc() - t0) / 1e3
        if rt.switches != before:
            sw_times.append(dt)
            before = rt.switches
    res["switch"] = np.array(sw_times)
    res["switches"] = rt.switches
    res["states"] = [r.ctrl.nstates for r in rt.runtimes]
    return res


def rows(path=None):
    from lpv_ros.ros_common import blas_threads, restore_blas_threads

    prev = blas_threads(1)
    try:
        m = measure(bank_file(path))
    finally:
        restore_blas_threads(prev)
    out = []

    def row(what, ours, base):
        out.append({"what": what, "ours": f"{ours:.0f} µs", "baseline": f"{base:.0f} µs",
                    "ratio": f"{ours / base:.2f}"})

    s_only = float(np.median(m["only"]["single"]))
    s_over = float(np.median(m["overlap"]["single"]))
    states = "/".join(str(s) for s in m["states"])
    row(f"bank step, one patch ({states} states) vs single controller: median",
        float(np.median(m["only"]["warm"])), s_only)
    row("bank step, one patch: p99", float(np.percentile(m["only"]["warm"], 99)),
        float(np.percentile(m["only"]["single"], 99)))
    row("bank step in the overlap, standby warm-up: median",
        float(np.median(m["overlap"]["warm"])), s_over)
    row("bank step in the overlap, warm_start=False: median",
        float(np.median(m["overlap"]["cold"])), s_over)
    row(f"switching sample ({m['switches']} switches): median", float(np.median(m["switch"])),
        s_over)
    row("switching sample: max", float(np.max(m["switch"])), s_over)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bank", default=None, help="lpv-bank/1 file (default build/f16_bank)")
    args = ap.parse_args(argv)
    for r in rows(args.bank):
        print(f"{r['what']} | {r['ours']} | {r['baseline']} | {r['ratio']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
