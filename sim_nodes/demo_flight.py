"""In-process closed loop over DDS: plant_node + pilot_node + scheduler_node + a recorder.

:class:`LoopHarness` starts the three real nodes and a recorder in one
process on a private ``rclpy`` context (its own ``ROS_DOMAIN_ID``), spins them
with one executor in a background thread and records every
message of ``/flight/pitch_rate``, ``/pilot/pitch_rate_cmd``,
``/control/elevator_cmd``, ``/flight/state`` and ``/diagnostics``.
:func:`run_closed_loop` is the demo: a pitch-rate step in lockstep, handling
qualities measured from the q that travelled over DDS, a figure and a JSON
summary. Used by the integration tests, ``bench/ros_loop.py`` and
``lpv-design demo`` (which imports this lazily: ``lpv_design`` itself never
imports rclpy).
"""

from __future__ import annotations

import json
import math
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from lpv_design.handling import handling_qualities, level_limits
from lpv_design.units import FT
from lpv_design.validation.data import write_flight_bag
from lpv_ros.ros_common import DATA_QOS, blas_threads, restore_blas_threads
from lpv_ros.validator_node import ValidatorNode
from sim_nodes.domains import default_domain_id
from sim_nodes.offline import ensure_trim_schedule
from sim_nodes.profiles import make_profile

TOPICS = {"q": "/flight/pitch_rate", "q_cmd": "/pilot/pitch_rate_cmd",
          "elevator": "/control/elevator_cmd", "mach": "/flight/mach",
          "altitude": "/flight/altitude"}


@dataclass
class Recording:
    """Messages in arrival order per topic (lockstep: one per sample, index-aligned)."""

    data: dict = field(default_factory=lambda: {k: [] for k in TOPICS})
    state: list = field(default_factory=list)
    diagnostics: list = field(default_factory=list)

    def arrays(self, n=None):
        """``{name: ndarray}`` truncated to the shortest (or ``n``) samples."""
        m = min(len(v) for v in self.data.values())
        m = m if n is None else min(m, n)
        out = {k: np.array(v[:m]) for k, v in self.data.items()}
        out["state"] = np.array(self.state[:m]) if self.state else np.zeros((0, 0))
        return out


class LoopHarness:
    """Spin plant, pilot and scheduler in-process (context manager).

    Parameters
    ----------
    plant, pilot, scheduler : dict
        Parameter overrides per node (see docs/nodes.md). ``None`` = do not
        start that node (a test can publish its inputs itself).
    domain_id : int, optional
        Default :func:`default_domain_id`.
    threads : int
        Executor threads: 1 (default) spins a SingleThreadedExecutor, more a
        MultiThreadedExecutor (slow to wake on an idle machine, see below).
    """

    def __init__(self, plant=None, pilot=None, scheduler=None, domain_id=None, threads=1,
                 extra_nodes=()):
        self.params = {"plant": plant, "pilot": pilot, "scheduler": scheduler}
        self.domain_id = default_domain_id() if domain_id is None else int(domain_id)
        self.threads = threads
        self.extra_factories = extra_nodes
        self.rec = Recording()
        self.nodes = {}
        self._lock = threading.Lock()
        self._cond = threading.Condition(self._lock)

    # ------------------------------------------------------------ lifecycle
    def __enter__(self):
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor
        from rclpy.parameter import Parameter

        self._blas_prev = blas_threads(1)
        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=self.domain_id)
        try:
            def ov(d):
                return [Parameter(k, value=v) for k, v in (d or {}).items()]

            self._make_recorder()
            if self.params["scheduler"] is not None:
                from lpv_ros.scheduler_node import SchedulerNode
                self.nodes["scheduler"] = SchedulerNode(
                    context=self.ctx, parameter_overrides=ov(self.params["scheduler"]))
            if self.params["pilot"] is not None:
                from sim_nodes.pilot_node import PilotNode
                self.nodes["pilot"] = PilotNode(context=self.ctx,
                                                parameter_overrides=ov(self.params["pilot"]))
            if self.params["plant"] is not None:
                from sim_nodes.plant_node import PlantNode
                self.nodes["plant"] = PlantNode(context=self.ctx,
                                                parameter_overrides=ov(self.params["plant"]))
            for name, factory in self.extra_factories:
                self.nodes[name] = factory(self.ctx)
            # threads=1: a SingleThreadedExecutor. On an idle machine (CI) rclpy's
            # MultiThreadedExecutor took ~100 ms per wake-up here (ping-pong median 102 ms vs
            # 0.17 ms single-threaded; 0.4 ms only when other processes kept the CPUs busy).
            self.executor = (SingleThreadedExecutor(context=self.ctx) if self.threads <= 1 else
                             MultiThreadedExecutor(num_threads=self.threads, context=self.ctx))
            for node in [self.recorder, *self.nodes.values()]:
                self.executor.add_node(node)
            self._thread = threading.Thread(target=self._spin, daemon=True)
            self._thread.start()
        except BaseException:
            self._shutdown()
            raise
        return self

    def _spin(self):
        from rclpy.executors import ExternalShutdownException
        try:
            self.executor.spin()
        except (ExternalShutdownException, KeyboardInterrupt):
            pass
        except Exception as exc:    # surfaced by the waiting methods
            self.spin_error = exc

    def __exit__(self, *exc):
        self._shutdown()
        return False

    def _shutdown(self):
        import rclpy
        ex = getattr(self, "executor", None)
        if ex is not None:
            ex.shutdown(timeout_sec=2.0)     # spin() returns
        t = getattr(self, "_thread", None)
        if t is not None:
            t.join(timeout=5.0)
        for node in list(self.nodes.values()) + [getattr(self, "recorder", None)]:
            if node is not None:
                try:
                    node.destroy_node()
                except Exception:   # noqa: BLE001 - best effort teardown
                    pass
        rclpy.try_shutdown(context=self.ctx)
        restore_blas_threads(getattr(self, "_blas_prev", {}))

    # ------------------------------------------------------------ recorder
    def _make_recorder(self):
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.callback_groups import MutuallyExclusiveCallbackGroup as Group
        from rclpy.node import Node
        from std_msgs.msg import Float64, Float64MultiArray

        self.recorder = Node("loop_recorder", context=self.ctx)
        for key, topic in TOPICS.items():
            self.recorder.create_subscription(Float64, topic,
                                              lambda m, k=key: self._record(k, m.data),
                                              DATA_QOS, callback_group=Group())
        self.recorder.create_subscription(Float64MultiArray, "/flight/state",
                                          lambda m: self._record_state(list(m.data)), DATA_QOS,
                                          callback_group=Group())
        self.recorder.create_subscription(DiagnosticArray, "/diagnostics",
                                          self._record_diag, 50)
        self.publishers = {k: self.recorder.create_publisher(Float64, t, DATA_QOS)
                           for k, t in TOPICS.items()}

    def _record(self, key, value):
        with self._cond:
            self.rec.data[key].append(float(value))
            self._cond.notify_all()

    def _record_state(self, values):
        with self._cond:
            self.rec.state.append(values)
            self._cond.notify_all()

    def _record_diag(self, msg):
        with self._cond:
            for st in msg.status:
                self.rec.diagnostics.append((time.monotonic(), st.name, int.from_bytes(
                    st.level, "little") if isinstance(st.level, bytes) else int(st.level),
                    st.message, {v.key: v.value for v in st.values}))
            self._cond.notify_all()

    # ------------------------------------------------------------ helpers
    def publish(self, key, value):
        """Publish a Float64 on one of :data:`TOPICS` from the recorder node."""
        from std_msgs.msg import Float64
        self.publishers[key].publish(Float64(data=float(value)))

    def wait_for(self, predicate, timeout, what="condition"):
        """Block until ``predicate(rec)`` is true; TimeoutError naming ``what``."""
        end = time.monotonic() + timeout
        with self._cond:
            while not predicate(self.rec):
                err = getattr(self, "spin_error", None)
                if err is not None:
                    raise RuntimeError(f"executor failed: {err!r}") from err
                left = end - time.monotonic()
                if left <= 0:
                    counts = {k: len(v) for k, v in self.rec.data.items()}
                    raise TimeoutError(f"timed out after {timeout} s waiting for {what}; "
                                       f"messages so far {counts}")
                self._cond.wait(min(left, 0.1))

    def wait_samples(self, n, timeout=120.0, key="q"):
        self.wait_for(lambda r: len(r.data[key]) >= n, timeout, f"{n} samples of {key}")

    def latest_diag(self, name_prefix):
        with self._cond:
            for item in reversed(self.rec.diagnostics):
                if item[1].startswith(name_prefix):
                    return item
        return None


def lockstep_params(controller_file, *, model="f16", mach=0.6, altitude_m=4572.0,
                    rate_hz=100.0, profile="step", amplitude=0.1, start_s=1.0, width_s=1.0,
                    max_steps=0, plant_extra=None, scheduler_extra=None, pilot_extra=None):
    """Parameter overrides of the three nodes for a deterministic lockstep run."""
    plant = {"model": model, "mach": float(mach), "altitude_m": float(altitude_m),
             "rate_hz": float(rate_hz), "mode": "lockstep", "lockstep_min_subscribers": 2,
             "lockstep_start_delay_s": 0.5, "max_steps": int(max_steps),
             **(plant_extra or {})}
    pilot = {"profile": profile, "amplitude": float(amplitude), "start_s": float(start_s),
             "width_s": float(width_s), "mode": "clock", "use_sim_time": True,
             **(pilot_extra or {})}
    scheduler = {"controller_file": str(controller_file), "rate_hz": float(rate_hz),
                 "trigger": "inputs", "stale_timeout_s": 30.0, "autostart": True,
                 "use_sim_time": True, **(scheduler_extra or {})}
    return plant, pilot, scheduler


def run_lockstep(controller_file, n, timeout=None, **kwargs):
    """Run ``n`` lockstep samples; returns ``(arrays, harness_diagnostics)``."""
    plant, pilot, sched = lockstep_params(controller_file, max_steps=n, **kwargs)
    timeout = timeout if timeout is not None else 30.0 + 0.02 * n
    with LoopHarness(plant=plant, pilot=pilot, scheduler=sched) as h:
        h.wait_samples(n + 1, timeout=timeout)       # k = 0..n
        # let the in-flight elevator command of the last sample arrive
        h.wait_for(lambda r: len(r.data["elevator"]) >= n, 10.0, "last elevator command")
        arrays = h.rec.arrays(n)
        diags = list(h.rec.diagnostics)
    return arrays, diags


def run_closed_loop(controller_file, out_dir, *, model="f16", mach=0.6, altitude_m=4572.0,
                    rate_hz=100.0, amplitude=math.radians(5.0), start_s=1.0, duration_s=6.0,
                    plot=True):
    """Closed-loop pitch-rate step over DDS, measured from the recorded q.

    Parameters
    ----------
    controller_file : str or Path
        ``lpv-lft/1`` controller (``kind: controller``).
    out_dir : str or Path
        Receives ``closed_loop.png`` and ``closed_loop.json``.
    model : {"f16", "f16_paper_lpv"}
    mach, altitude_m : float
        Trim condition (m).
    rate_hz : float
    amplitude : float
        Step size, rad/s.
    start_s, duration_s : float
        Step time and record length, s.

    Returns
    -------
    dict
        ``{"mach", "altitude_m", "t1_s", "dq2_dq1", "delta_t_s", "level", "failed",
        "samples", "controller", "plant", ...}`` (also written to closed_loop.json; the
        vocabulary of ``lpv-design analyze``, docs/cli.md "JSON results": SI units in the keys,
        ``failed`` the missed Level 1 criteria, ``files`` what was written).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    n = int(round(duration_s * rate_hz))
    run_file, trim_source = ensure_trim_schedule(controller_file, out)
    t_wall = time.perf_counter()
    arr, _ = run_lockstep(run_file, n, model=model, mach=mach, altitude_m=altitude_m,
                          rate_hz=rate_hz, profile="step", amplitude=amplitude,
                          start_s=start_s)
    wall = time.perf_counter() - t_wall
    t = np.arange(len(arr["q"])) / rate_hz
    hq = handling_qualities(t, arr["q"], mach, altitude_m, t_step=start_s)
    m = hq.metrics
    result = {"mach": float(mach), "altitude_m": float(altitude_m), "t1_s": float(m.t1),
              "dq2_dq1": float(m.dq2_dq1), "delta_t_s": float(m.dt), "level": int(hq.level),
              "q_ss_rad_s": float(m.q_ss),
              "steady_error": float(1.0 - (m.q_ss - m.q0) / amplitude),
              "samples": int(len(arr["q"])), "controller": str(controller_file),
              "plant": model, "rate_hz": float(rate_hz), "step_rad_s": float(amplitude),
              "vt_m_s": float(hq.vt_fps * FT), "failed": hq.level1_misses(),
              "wall_time_s": round(wall, 3), "source": "q recorded from /flight/pitch_rate",
              "trim_schedule": trim_source, "controller_run": str(run_file),
              "step_time_s": float(start_s), "files": {"figures": []}}
    if plot:
        result["files"]["figures"].append(
            str(plot_closed_loop(arr, t, hq, out / "closed_loop.png", result)))
    (out / "closed_loop.json").write_text(json.dumps(result, indent=2))
    return result


def plot_closed_loop(arr, t, hq, path, info):
    """q, q_cmd, elevator, Mach and altitude with the Level 1 HQ limits marked."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    m = hq.metrics
    lim = level_limits(hq.vt_fps)
    fig, ax = plt.subplots(4, 1, figsize=(8, 9), sharex=True)
    ax[0].plot(t, np.degrees(arr["q_cmd"]), "k--", label="q_cmd")
    ax[0].plot(t, np.degrees(arr["q"]), "b", label="q (over DDS)")
    t0 = info.get("step_time_s", 1.0)
    q0, qss = math.degrees(m.q0), math.degrees(m.q_ss)
    # tangent at max slope and Level 1 t1 limit
    ts = np.array([t0 + m.t1, t0 + m.t2])
    ax[0].plot(ts, [q0, qss], "r:", label=f"tangent: t1={m.t1:.3f} s, Δt={m.dt:.3f} s")
    t1max = lim["t1"][1]          # (kind, Level 1, Level 2)
    ax[0].axvline(t0 + t1max, color="g", lw=0.8, label=f"Level 1 t1 max {t1max} s")
    # Level 1 allows a dip of 0.30 x the first overshoot below q_ss
    if m.dq1 > 0:
        ax[0].axhspan(qss - lim["dq2_dq1"][1] * math.degrees(m.dq1), qss, color="g", alpha=0.1,
                      label="Level 1 Δq2 band")
    ax[0].set_ylabel("pitch rate, deg/s")
    ax[0].legend(fontsize=7, loc="lower right")
    ax[0].set_title(f"{info['plant']} at M {info['mach']} / {info['altitude_m']:.0f} m: "
                    f"Level {hq.level} (Δq2/Δq1={m.dq2_dq1:.3f})", fontsize=9)
    ax[1].plot(t, np.degrees(arr["elevator"]), "m")
    ax[1].set_ylabel("elevator cmd, deg")
    ax[2].plot(t, arr["mach"], "c")
    ax[2].set_ylabel("Mach")
    ax[3].plot(t, arr["altitude"], "y")
    ax[3].set_ylabel("altitude, m")
    ax[3].set_xlabel("sim time, s")
    for a in ax:
        a.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def record_validation_flight(controller_file, out_dir, validation_model, *, model="f16",
                             mach=0.6, altitude_m=4572.0, rate_hz=100.0, amplitude=0.02,
                             frequencies_hz=tuple(0.2 * k for k in range(1, 26)),
                             period_s=5.0, duration_s=40.0, noise_std=2e-4,
                             seed=3, storage="mcap"):
    """Multisine flight over DDS with the live validator, recorded to a rosbag2 directory.

    plant_node, pilot_node (periodic multisine), scheduler_node and
    validator_node (``validation_model``, which states its own uncertainty
    bound) run in lockstep; the recorder's samples of ``/flight/mach``,
    ``/flight/altitude``, ``/flight/pitch_rate`` and ``/control/elevator_cmd``
    (what travelled over DDS) are written to ``out_dir/flight_bag`` stamped
    with the simulation time, with the pilot's excitation message
    (``/pilot/excitation``: period, lines, amplitude).

    Returns
    -------
    dict
        ``{"bag", "samples", "validator": {"verdict", "gamma_max", "message"} or None,
        "wall_time_s"}``
    """
    from rclpy.parameter import Parameter

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    bag = out / "flight_bag"
    if bag.exists():
        import shutil
        shutil.rmtree(bag)
    run_file, _ = ensure_trim_schedule(controller_file, out)
    n = int(round(duration_s * rate_hz))
    plant, pilot, sched = lockstep_params(
        run_file, model=model, mach=mach, altitude_m=altitude_m, rate_hz=rate_hz,
        profile="multisine", amplitude=amplitude, start_s=0.0, width_s=1e6, max_steps=n,
        plant_extra={"noise_std": float(noise_std), "seed": int(seed)},
        pilot_extra={"frequencies_hz": [float(f) for f in frequencies_hz]})
    vparams = {"model_file": str(validation_model), "use_sim_time": True,
               "window_s": duration_s - 2 * period_s, "period_s": float(period_s),
               "evaluate_every_s": float(period_s)}

    def factory(ctx):
        return ValidatorNode("validator", context=ctx, parameter_overrides=[
            Parameter(k, value=v) for k, v in vparams.items()])

    t_wall = time.perf_counter()
    with LoopHarness(plant=plant, pilot=pilot, scheduler=sched,
                     extra_nodes=[("validator", factory)]) as h:
        h.wait_samples(n + 1, timeout=60.0 + 0.05 * n)
        h.wait_for(lambda r: len(r.data["elevator"]) >= n, 10.0, "last elevator command")

        def verdict(rec, final=False):
            for _, name, _, msg, vals in reversed(rec.diagnostics):
                if name.startswith("validator") and (final or vals.get("verdict") not in
                                                     (None, "STALE")):
                    return {"verdict": vals.get("verdict"),
                            "gamma_max": float(vals.get("gamma_max", "nan")), "message": msg}
            return None
        try:   # the solver runs off the executor thread; its last window ends with the run
            h.wait_for(verdict, 20.0, "a validator verdict")
        except TimeoutError:
            pass            # the last diagnostic (e.g. STALE and why) is reported instead
        live = verdict(h.rec) or verdict(h.rec, final=True)
        arr = h.rec.arrays(n)
    t = np.arange(n) / rate_hz
    excitation = make_profile("multisine", amplitude, 0.0, 1e6, frequencies_hz).excitation()
    write_flight_bag(bag, t, arr["mach"], arr["altitude"], arr["q"], arr["elevator"],
                     excitation=excitation, storage=storage)
    return {"files": {"bag": str(bag)}, "samples": int(n), "validator": live,
            "wall_time_s": round(time.perf_counter() - t_wall, 3),
            "excitation": {"amplitude_rad_s": amplitude, "period_s": period_s,
                           "frequencies_hz": list(frequencies_hz)}}


def main(argv=None):
    """``python -m sim_nodes.demo_flight --controller FILE [--out-dir DIR] [--plant f16]``."""
    import argparse

    ap = argparse.ArgumentParser(description="closed-loop pitch-rate step over DDS (lockstep)")
    ap.add_argument("--controller", required=True,
                    help="lpv-lft/1 controller file or lpv-bank/1 bank file")
    ap.add_argument("--out-dir", default="build/demo")
    ap.add_argument("--plant", default="f16", choices=("f16", "f16_paper_lpv"))
    ap.add_argument("--mach", type=float, default=0.6)
    ap.add_argument("--altitude-m", type=float, default=4572.0)
    ap.add_argument("--validation-model", default=None,
                    help="also fly a multisine with the live validator and record "
                         "OUT_DIR/flight_bag (plant model with uncertainty blocks)")
    ap.add_argument("--duration", type=float, default=6.0, help="step record length, s")
    args = ap.parse_args(argv)
    res = run_closed_loop(args.controller, args.out_dir, model=args.plant, mach=args.mach,
                          altitude_m=args.altitude_m, duration_s=args.duration)
    if args.validation_model:
        res["validation_flight"] = record_validation_flight(
            args.controller, args.out_dir, args.validation_model, model=args.plant,
            mach=args.mach, altitude_m=args.altitude_m)
    print(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    import sys
    sys.exit(main())
