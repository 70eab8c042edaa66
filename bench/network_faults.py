"""Benchmark: the closed loop across hosts under network faults (Linux network namespaces).

Plant + pilot on one host, scheduler_node on another (``sim_nodes.distributed``:
namespaces joined by a userspace impaired link, DDS over UDPv4 only, best-effort
data with DDS deadline and liveliness). In one run, the link goes through every
delay (0, 5 ± 1, 20 ± 4 ms per direction) x loss (0, 1, 5, 20 % per direction)
condition; per condition, for the plant samples written in the window:

* loop latency: plant writes pitch-rate sample k -> the command computed from
  it reaches the plant's host (the scheduler's input stamp, same path and QoS
  as the command), median and p99, ms;
* missed samples: plant samples that never produced a command, %.

Baseline: the undisturbed link (0 ms, 0 %) in the same run. Then a 0.5 s link
cut (``link_cut_stats``: fail-safe ERROR, held trim, resume step). Plant,
pilot and scheduler run ``SCHED_FIFO`` 10 and the link 11, as on a control
computer (on the shared test machine a normal-priority loop waited tens of ms
for a CPU: 25-35 % missed samples on an undisturbed link).

``--soak``: 10 min at 200 Hz with 1 % loss, plus validator_node on a third host:
node memory at start/end, missed samples, scheduler fail-safe samples.

Needs root and network namespaces; without them ``rows()`` returns one row
saying why. Controller: ``--controller FILE`` (default bench/ros_loop.py's).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))

from sim_nodes import hosts  # noqa: E402
from sim_nodes.distributed import (DistributedLoop, LoopConfig, link_cut_stats,  # noqa: E402
                                   loop_stats)

#: (delay s, jitter s) per direction
DELAYS = ((0.0, 0.0), (0.005, 0.001), (0.020, 0.004))
LOSSES = (0.0, 0.01, 0.05, 0.20)
S = 1_000_000_000


def _controller(path=None):
    """The controller file with a trim schedule (bench/ros_loop.py's default when ``None``)."""
    from sim_nodes.offline import ensure_trim_schedule

    spec = importlib.util.spec_from_file_location("bench_ros_loop", HERE / "ros_loop.py")
    ros_loop = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(ros_loop)
    out, _ = ensure_trim_schedule(ros_loop.controller_file(path), ROOT / "build")
    return str(out)


def _diag(events, prefix):
    d = [x for x in events["d"] if x[2].startswith(prefix)]
    return d[-1][4] if d else {}


def grid(controller=None, seconds=8.0, rate_hz=100.0, workdir=None, seed=0):
    """Every delay x loss condition in one run; returns (table rows, link-cut stats)."""
    cfg = LoopConfig(controller_file=_controller(controller), rate_hz=rate_hz, rt_priority=10)
    workdir = Path(workdir or tempfile.mkdtemp(prefix="lpv_distributed_"))
    table = []
    with DistributedLoop(cfg, workdir, seed=seed) as loop:
        loop.wait_loop(timeout=120.0, n=200)
        time.sleep(2.0)
        for delay, jitter in DELAYS:
            for loss in LOSSES:
                loop.impair(delay_s=delay, jitter_s=jitter, loss=loss, cut=False)
                time.sleep(1.0)                      # let the queues reach the new regime
                t0 = time.time_ns()
                time.sleep(seconds)
                t1 = time.time_ns()
                time.sleep(1.0)                      # late stamps of the window's samples
                r = loop_stats(loop.events("plant"), t0, t1)
                table.append({"delay_ms": 1e3 * delay, "jitter_ms": 1e3 * jitter,
                              "loss_pct": 100 * loss, **r})
                print(f"[distributed] {table[-1]}", file=sys.stderr, flush=True)
        loop.impair(delay_s=0.0, jitter_s=0.0, loss=0.0)
        time.sleep(2.0)
        cut = loop.impair(cut=True)
        time.sleep(0.5)
        restore = loop.impair(cut=False)
        time.sleep(3.0)
        cut_stats = link_cut_stats(loop.events("control"), loop.events("plant"), cut, restore)
        cut_stats["loop_after_restore"] = loop_stats(loop.events("plant"), restore + S,
                                                     restore + 2 * S)
        cut_stats["scheduler"] = {k: v for k, v in _diag(loop.events("control"),
                                                          "scheduler_node").items()
                                  if k.startswith(("deadline_", "liveliness_", "failsafe",
                                                   "stale"))}
    cut_stats.pop("error_values", None)
    return table, cut_stats


def soak(controller=None, seconds=600.0, rate_hz=200.0, loss=0.01, workdir=None):
    """``seconds`` at ``rate_hz`` with ``loss`` on the link; validator on a third host."""
    from lpv_design.io import write_lft
    from lpv_design.problems.validation_cases import linearised_f16_model

    workdir = Path(workdir or tempfile.mkdtemp(prefix="lpv_soak_"))
    model = workdir / "validation_model.yaml"
    write_lft(model, linearised_f16_model(sensor_corner=100.0), kind="plant", name="f16_lin",
              bounds={"elevator_eff": 0.1})    # validator_node needs the bound in the file
    cfg = LoopConfig(controller_file=_controller(controller), rate_hz=rate_hz,
                     validator_model=str(model), profile="multisine", amplitude=0.02,
                     width_s=1e6, frequencies_hz=tuple(0.2 * k for k in range(1, 11)),
                     rt_priority=10)
    with DistributedLoop(cfg, workdir / "run") as loop:
        loop.wait_loop(timeout=120.0, n=200)
        loop.impair(loss=loss)
        time.sleep(10.0)
        rss0 = loop.rss_mb()
        t0 = time.time_ns()
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            time.sleep(min(30.0, max(0.0, end - time.monotonic())))
            if loop.alive():
                raise RuntimeError(f"nodes exited during the soak: {loop.alive()}")
            print(f"[soak] {seconds - (end - time.monotonic()):.0f}/{seconds:.0f} s, RSS "
                  f"{ {k: round(v, 1) for k, v in loop.rss_mb().items()} }", file=sys.stderr,
                  flush=True)
        t1 = time.time_ns()
        time.sleep(1.0)
        rss1 = loop.rss_mb()
        plant, control = loop.events("plant"), loop.events("control")
        link = loop.hosts.stats()
    stats = loop_stats(plant, t0, t1)
    sched = _diag(control, "scheduler_node")
    validator = _diag(control, "validator_node")
    return {"seconds": seconds, "rate_hz": rate_hz, "loss_pct": 100 * loss, **stats,
            "expected_samples": int(seconds * rate_hz),
            "scheduler_samples": sched.get("samples"),
            "scheduler_failsafe_samples": sched.get("failsafe_samples"),
            "scheduler_stale_events": sched.get("stale_events"),
            "validator_evaluations": validator.get("evaluations"),
            "validator_verdict": validator.get("verdict"),
            "rss_start_mb": {k: round(v, 1) for k, v in rss0.items()},
            "rss_end_mb": {k: round(v, 1) for k, v in rss1.items()},
            "rss_growth_mb": {k: round(rss1[k] - rss0[k], 1) for k in rss0},
            "link": link, "returncodes": loop.returncodes}


def rows(controller=None, seconds=8.0):
    """Rows for bench/run_all.py: latency and missed samples against the undisturbed link."""
    reason = hosts.unavailable()
    if reason:
        return [{"what": f"skipped: {reason}", "ours": "", "baseline": "", "ratio": ""}]
    table, cut = grid(controller, seconds)
    base = table[0]
    out = []
    for r in table[1:]:
        cond = f"delay {r['delay_ms']:g}±{r['jitter_ms']:g} ms, loss {r['loss_pct']:g} %"
        for key, label in (("latency_ms_median", "loop latency median ms"),
                           ("latency_ms_p99", "loop latency p99 ms"),
                           ("missed_pct", "missed samples %")):
            b = base[key]
            out.append({"what": f"{label}, {cond}", "ours": round(r[key], 2),
                        "baseline": round(b, 2), "ratio": round(r[key] / b, 2) if b else ""})
    out.append({"what": "0.5 s link cut: ERROR after ms", "ours": round(cut["error_after_ms"]),
                "baseline": "", "ratio": ""})
    out.append({"what": "0.5 s link cut: resume step rad (rate limit/sample 0.0105)",
                "ours": cut["resume_step_rad"], "baseline": "", "ratio": ""})
    return out


def _print_table(table, cut):
    print("delay ms | jitter ms | loss % | samples | latency median ms | latency p99 ms | "
          "missed %")
    for r in table:
        print(f"{r['delay_ms']:g} | ±{r['jitter_ms']:g} | {r['loss_pct']:g} | {r['samples']} | "
              f"{r['latency_ms_median']:.2f} | {r['latency_ms_p99']:.2f} | "
              f"{r['missed_pct']:.2f}")
    print("link cut 0.5 s:", json.dumps(cut, indent=1, default=str))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--controller", help="controller file (default: bench/ros_loop.py's)")
    ap.add_argument("--seconds", type=float, default=8.0, help="measurement per condition")
    ap.add_argument("--rate", type=float, default=100.0, help="loop rate, Hz")
    ap.add_argument("--soak", action="store_true", help="10 min at 200 Hz, 1 %% loss")
    ap.add_argument("--soak-seconds", type=float, default=600.0)
    ap.add_argument("--workdir", help="keep the event files and node logs here")
    args = ap.parse_args(argv)
    reason = hosts.unavailable()
    if reason:
        print(f"bench/network_faults.py: {reason}", file=sys.stderr)
        return 2
    if args.soak:
        print(json.dumps(soak(args.controller, args.soak_seconds, workdir=args.workdir),
                         indent=1, default=str))
        return 0
    _print_table(*grid(args.controller, args.seconds, args.rate, args.workdir))
    return 0


if __name__ == "__main__":
    sys.exit(main())
