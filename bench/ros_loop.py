"""Benchmark: controller runtime step cost and plant->scheduler->plant round trip over DDS.

Rows ("what | ours | baseline | ratio"), all measured in this run, each measurement and
its baseline in three alternating rounds (pooled; the shared machine's load drifts):

* runtime step (``ControllerRuntime.step``, theta changing every sample), median
  and p99 in µs: the fast path (precomputed discrete LFT, the default) against
  the exact zero-order hold per theta (``discretisation="exact"``, the old
  step), same controller, same points; without output limits, and with a limit
  active on every sample (anti-windup conditioning);
* round trip "plant" -> scheduler_node -> "plant": a pinger node publishes
  the four scheduler inputs and times the elevator command coming back
  (scheduler in ``trigger: inputs`` mode, default discretisation; the pitch rate
  follows the command with a small error so the output stays unlimited), against
  the median/p99 of a bare rclpy echo round trip (Float64 ping -> echo node
  -> pong, same process, same executor), and against an echo of four topics
  (the same input pattern without a controller: the executor's share);
* the same with the combined measurement topic: the pinger publishes one
  std_msgs/Float64MultiArray (Mach, altitude, pitch rate by name, as plant_node's
  ``/flight/measurement``) per sample, the scheduler (``measurement_topic``,
  ``trigger: feedback``) computes on it with the latest pilot command
  (published once beforehand), against the same bare echo: one message in, one
  out, as in the echo.

``--soak``: 10 minutes of sim time at 200 Hz in lockstep (plant f16 +
pilot + scheduler, in-process): RSS growth and dropped steps. Not part of the
default benchmark (takes ~10-20 min wall time).

Controller: ``--controller FILE`` (default ``build/f16_controller.yaml``,
synthesised with ``lpv-design synth --problem f16-paper`` when missing).
"""

from __future__ import annotations

import argparse
import math
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_CONTROLLER = ROOT / "build" / "f16_controller.yaml"


def controller_file(path=None):
    """The controller to benchmark (synthesised into build/ when absent)."""
    p = Path(path) if path else DEFAULT_CONTROLLER
    if not p.exists():
        if path:
            raise FileNotFoundError(f"controller file {p} does not exist")
        print(f"[bench] synthesising {p} with lpv-design synth --problem f16-paper ...",
              file=sys.stderr, flush=True)
        proc = subprocess.run([sys.executable, "-m", "lpv_design.cli", "synth", "--problem",
                               "f16-paper", "--out", str(p)])
        if not p.exists():
            raise RuntimeError(f"lpv-design synth failed (exit {proc.returncode}) and wrote no "
                               f"{p}")
        if proc.returncode != 0:
            print(f"[bench] synth exited {proc.returncode} (verification) but wrote {p}; the "
                  f"step-cost benchmark uses it as is", file=sys.stderr, flush=True)
    return p


def _stats_us(ns):
    a = np.asarray(ns, dtype=float) / 1e3
    return float(np.median(a)), float(np.percentile(a, 99))


def runtime_step_cost(path, n=3000, discretisation="auto", limited=False):
    """Per-call wall time of ``ControllerRuntime.step`` [ns] along a slow Mach/altitude drift
    (theta changes every sample), and the runtime. No output limits (the linear
    controller), or ``limited``: a 1 mrad magnitude limit active on every sample (the
    anti-windup conditioning runs each sample)."""
    from lpv_ros.runtime import ControllerRuntime, Limits

    rt = ControllerRuntime(path, 0.01, discretisation=discretisation,
                           limits=Limits(1e-3 if limited else math.inf, math.inf))
    rt.prime({"mach": 0.5, "altitude": 3000.0})
    # Python floats in a ready mapping, as scheduler_node passes them (a numpy scalar
    # costs more to convert; the node builds the mapping outside the step)
    sched = [{"mach": m, "altitude": h} for m, h in zip(np.linspace(0.5, 0.7, n).tolist(),
                                                        np.linspace(3000.0, 6000.0, n).tolist())]
    q = (0.01 * np.sin(np.arange(n) * 0.05)).tolist()
    out = np.empty(n)
    pc = time.perf_counter_ns
    step = rt.step
    for k in range(n):
        s, qk = sched[k], q[k]
        t0 = pc()
        step(s, 0.05, qk)
        out[k] = pc() - t0
    return out[100:], rt


class _Ctx:
    """Private rclpy context + a SingleThreadedExecutor spinning in a thread.

    Same executor as :class:`sim_nodes.demo_flight.LoopHarness` (rclpy's
    MultiThreadedExecutor wakes up ~100 ms late on an idle machine here).
    """

    def __init__(self, domain_id):
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=domain_id)
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.nodes = []

    def add(self, node):
        self.nodes.append(node)
        self.ex.add_node(node)
        return node

    def start(self):
        self.th = threading.Thread(target=self.ex.spin, daemon=True)
        self.th.start()

    def close(self):
        import rclpy
        self.ex.shutdown(timeout_sec=2.0)
        th = getattr(self, "th", None)
        if th is not None:
            th.join(timeout=5.0)
        for n in self.nodes:
            n.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


def _pinger(ctx, reply_topic, send):
    """Node whose ``ping()`` calls ``send(node)`` and waits for one message on ``reply_topic``."""
    from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
    from rclpy.node import Node
    from std_msgs.msg import Float64

    from lpv_ros.ros_common import DATA_QOS

    node = Node("bench_pinger", context=ctx.ctx)
    ev = threading.Event()
    node.create_subscription(Float64, reply_topic, lambda m: ev.set(), DATA_QOS,
                             callback_group=MutuallyExclusiveCallbackGroup())

    def ping(timeout=5.0):
        ev.clear()
        t0 = time.perf_counter_ns()
        send(node)
        if not ev.wait(timeout):
            raise TimeoutError(f"no reply on {reply_topic} within {timeout} s")
        return time.perf_counter_ns() - t0

    node.ping = ping
    return node


def _wait_matched(pub, n=1, timeout=10.0):
    end = time.monotonic() + timeout
    while pub.get_subscription_count() < n:
        if time.monotonic() > end:
            raise TimeoutError(f"publisher on {pub.topic_name} not matched")
        time.sleep(0.05)
    time.sleep(0.3)


def echo_round_trip(n=500, domain_id=None, topics=1):
    """Bare rclpy baseline: ping -> echo node -> pong [ns].

    ``topics > 1``: the pinger publishes one message on each of that many topics and the
    echo node answers once every topic has a new message (the scheduler's input pattern,
    without a controller).
    """
    from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
    from rclpy.node import Node
    from std_msgs.msg import Float64

    from sim_nodes.demo_flight import default_domain_id
    from lpv_ros.ros_common import DATA_QOS

    c = _Ctx(default_domain_id(70 + topics) if domain_id is None else domain_id)
    try:
        echo = c.add(Node("bench_echo", context=c.ctx))
        pong = echo.create_publisher(Float64, "/bench/pong", DATA_QOS)
        fresh = [False] * topics

        def on_ping(msg, i):
            fresh[i] = True
            if all(fresh):
                fresh[:] = [False] * topics
                pong.publish(msg)

        names = [f"/bench/ping{i}" for i in range(topics)]
        for i, name in enumerate(names):
            # one callback group per topic, as scheduler_node (else one input per wake-up)
            echo.create_subscription(Float64, name, lambda m, i=i: on_ping(m, i), DATA_QOS,
                                     callback_group=MutuallyExclusiveCallbackGroup())
        pubs = []

        def send(node):
            for pub in pubs:
                pub.publish(Float64(data=1.0))

        pinger = c.add(_pinger(c, "/bench/pong", send))
        pubs.extend(pinger.create_publisher(Float64, name, DATA_QOS) for name in names)
        c.start()
        for pub in pubs:
            _wait_matched(pub)
        _wait_matched(pong)
        for _ in range(100):       # warm-up (allocation, discovery settling)
            pinger.ping()
        return np.array([pinger.ping() for _ in range(n)])
    finally:
        c.close()


def scheduler_round_trip(path, n=500, domain_id=None, combined=False):
    """Inputs (as plant_node + pilot publish them) -> scheduler_node -> elevator command [ns].

    ``combined``: the measurement in one message per sample (``measurement_topic``,
    ``trigger: feedback``; the pilot command is published once before the pings).
    """
    from rclpy.parameter import Parameter
    from std_msgs.msg import Float64, Float64MultiArray, MultiArrayDimension

    from sim_nodes.demo_flight import default_domain_id
    from lpv_ros.ros_common import DATA_QOS
    from lpv_ros.scheduler_node import SchedulerNode

    c = _Ctx(default_domain_id(73 if combined else 72) if domain_id is None else domain_id)
    try:
        extra = [Parameter("measurement_topic", value="/flight/measurement"),
                 Parameter("trigger", value="feedback")] if combined else \
            [Parameter("trigger", value="inputs")]
        sched = c.add(SchedulerNode(context=c.ctx, parameter_overrides=[
            Parameter("controller_file", value=str(path)), Parameter("autostart", value=True),
            Parameter("stale_timeout_s", value=30.0), *extra]))
        pubs = {}
        state = {"k": 0}
        layout = [MultiArrayDimension(label="mach,altitude,pitch_rate", size=3, stride=3)]

        def send(node):
            k = state["k"]
            state["k"] += 1
            mach = 0.6 + 1e-4 * math.sin(k * 0.01)
            # the pitch rate follows the command with a small zero-mean error (a tracking
            # loop): the controller stays linear (a constant error winds it up to the
            # elevator limit, and every sample would take the anti-windup path)
            q = 0.05 + 0.01 * math.sin(k * 0.05)
            if combined:
                msg = Float64MultiArray(data=[mach, 4572.0, q])
                msg.layout.dim = layout
                pubs["/flight/measurement"].publish(msg)
                return
            pubs["/pilot/pitch_rate_cmd"].publish(Float64(data=0.05))
            pubs["/flight/mach"].publish(Float64(data=mach))
            pubs["/flight/altitude"].publish(Float64(data=4572.0))
            pubs["/flight/pitch_rate"].publish(Float64(data=q))

        pinger = c.add(_pinger(c, "/control/elevator_cmd", send))
        topics = ("/flight/measurement",) if combined else (
            "/flight/mach", "/flight/altitude", "/flight/pitch_rate")
        pubs["/pilot/pitch_rate_cmd"] = pinger.create_publisher(
            Float64, "/pilot/pitch_rate_cmd", DATA_QOS)
        for t in topics:
            pubs[t] = pinger.create_publisher(Float64MultiArray if combined else Float64, t,
                                              DATA_QOS)
        c.start()
        for p in pubs.values():
            _wait_matched(p)
        if combined:
            pubs["/pilot/pitch_rate_cmd"].publish(Float64(data=0.05))
            end = time.monotonic() + 10.0
            while sched._values.get("pitch_rate_cmd") is None:
                if time.monotonic() > end:
                    raise TimeoutError("scheduler did not receive the pilot command")
                time.sleep(0.01)
        for _ in range(100):       # warm-up (allocation, discovery settling)
            pinger.ping()
        out = np.array([pinger.ping() for _ in range(n)])
        if sched.counters["limited_samples"] > n // 10:
            raise RuntimeError(f"output limited in {sched.counters['limited_samples']} samples: "
                               f"the round trip would time the anti-windup path")
        if sched.counters["failsafe_samples"] > 1:
            raise RuntimeError(f"scheduler went fail-safe during the benchmark: "
                               f"{sched.counters}")
        return out
    finally:
        c.close()


def interleaved(measures, rounds):
    """``{key: samples}``: every measurement run ``rounds`` times, in turn, pooled per key.

    The machine is shared and its load drifts over the minutes a benchmark takes; taking
    turns gives every measurement and its baseline the same mix of it.
    """
    out = {k: [] for k in measures}
    for _ in range(rounds):
        for k, f in measures.items():
            out[k].append(f())
    return {k: np.concatenate(v) for k, v in out.items()}


def rows(controller=None, n_steps=3000, n_trips=500, rounds=3):
    from lpv_ros.ros_common import blas_threads

    blas_threads(1)        # as the nodes run (docs/nodes.md)
    path = controller_file(controller)
    _, rt = runtime_step_cost(path, 200, "auto")
    k, m = n_steps // rounds + 100, n_trips // rounds       # + the 100 samples dropped
    r = interleaved({
        "exact": lambda: runtime_step_cost(path, k, "exact")[0],
        "fast": lambda: runtime_step_cost(path, k, "auto")[0],
        "exact_lim": lambda: runtime_step_cost(path, k // 3 + 100, "exact", limited=True)[0],
        "fast_lim": lambda: runtime_step_cost(path, k, "auto", limited=True)[0]}, rounds)
    exact, fast, exact_lim, fast_lim = r["exact"], r["fast"], r["exact_lim"], r["fast_lim"]
    r = interleaved({"echo": lambda: echo_round_trip(m),
                     "trip": lambda: scheduler_round_trip(path, m),
                     "echo4": lambda: echo_round_trip(m, topics=4),
                     "trip1": lambda: scheduler_round_trip(path, m, combined=True)}, rounds)
    echo, trip, echo4, trip1 = r["echo"], r["trip"], r["echo4"], r["trip1"]
    out = []
    step = f"runtime step, theta changing every sample, {rt.discretisation} path"
    trip_what = "round trip inputs->scheduler_node->elevator (DDS)"
    trip1_what = ("round trip combined measurement (1 message)->scheduler_node (trigger "
                  "feedback)->elevator (DDS)")
    for label, ours, base, base_what in (
            (step, fast, exact, "exact zero-order hold per theta (old step), same points"),
            (step + ", output limited every sample", fast_lim, exact_lim,
             "exact zero-order hold per theta (old step), same points, limited"),
            (trip_what, trip, echo, "bare rclpy echo round trip (same process, same "
                                    "executor)"),
            (trip_what, trip, echo4, "bare rclpy echo of the same 4 input topics, reply "
                                     "after the 4th (same process, same executor)"),
            (trip1_what, trip1, echo, "bare rclpy echo round trip (same process, same "
                                      "executor)")):
        for stat, i in (("median", 0), ("p99", 1)):
            o, b = _stats_us(ours)[i], _stats_us(base)[i]
            out.append({"what": f"{label}: {stat} us vs {base_what.split(' (')[0]}",
                        "ours": round(o, 2),
                        "baseline": round(b, 2), "ratio": round(o / b, 3),
                        "baseline_what": base_what})
    out.append({"what": f"discretisation used: {rt.discretisation_note}", "ours": "",
                "baseline": "", "ratio": ""})
    return out


def _rss_mb():
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def soak(controller=None, sim_seconds=600.0, rate_hz=200.0):
    """Lockstep soak: returns dict with steps, dropped steps and RSS growth (MB)."""
    from sim_nodes.demo_flight import LoopHarness, lockstep_params
    from sim_nodes.offline import ensure_trim_schedule

    path, _ = ensure_trim_schedule(controller_file(controller), ROOT / "build")
    n = int(round(sim_seconds * rate_hz))
    plant, pilot, sched = lockstep_params(path, model="f16", rate_hz=rate_hz, max_steps=n,
                                          profile="doublet", amplitude=0.05, start_s=1.0,
                                          width_s=2.0)
    t0 = time.perf_counter()
    with LoopHarness(plant=plant, pilot=pilot, scheduler=sched) as h:
        h.wait_samples(min(n, 2000) + 1, timeout=600.0)
        rss0 = _rss_mb()
        # drop the recorder history as we go so the soak measures the nodes, not the test
        samples = []
        last_report = time.perf_counter()
        while True:
            with h._cond:
                count = len(h.rec.data["q"]) + sum(samples)
            if count >= n + 1:
                break
            if time.perf_counter() - last_report > 5.0:
                with h._cond:
                    samples.append(len(h.rec.data["q"]))
                    for v in h.rec.data.values():
                        v.clear()
                    h.rec.state.clear()
                    h.rec.diagnostics.clear()
                last_report = time.perf_counter()
                print(f"[soak] {count}/{n + 1} samples, RSS {_rss_mb():.1f} MB",
                      file=sys.stderr, flush=True)
            if time.perf_counter() - t0 > 3 * 3600:
                break
            time.sleep(0.2)
        rss1 = _rss_mb()
        plant_node = h.nodes["plant"]
        sched_node = h.nodes["scheduler"]
        steps = plant_node.counters["steps"]
    return {"sim_seconds": sim_seconds, "rate_hz": rate_hz, "steps": steps,
            "expected_steps": n, "dropped_steps": n - steps,
            "scheduler_samples": sched_node.counters["samples"],
            "failsafe_samples": sched_node.counters["failsafe_samples"],
            "rss_start_mb": round(rss0, 1), "rss_end_mb": round(rss1, 1),
            "rss_growth_mb": round(rss1 - rss0, 1), "wall_s": round(time.perf_counter() - t0, 1)}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--controller", help="controller file (default build/f16_controller.yaml)")
    ap.add_argument("--soak", action="store_true", help="10 min sim at 200 Hz lockstep")
    ap.add_argument("--soak-seconds", type=float, default=600.0)
    args = ap.parse_args(argv)
    if args.soak:
        import json
        print(json.dumps(soak(args.controller, args.soak_seconds), indent=1))
        return 0
    print("what | ours | baseline | ratio")
    for r in rows(args.controller):
        print(f"{r['what']} | {r['ours']} | {r['baseline']} | {r['ratio']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
