"""The closed loop across hosts: plant and controller on separate (namespace) hosts.

:class:`DistributedLoop` starts, with :class:`sim_nodes.hosts.Hosts`:

* host ``plant``: ``plant_node`` (realtime), ``pilot_node`` (``clock`` mode:
  one command per plant sample) and a :mod:`sim_nodes.loop_probe`;
* host ``control``: ``scheduler_node`` (``trigger: feedback``: one output
  sample per pitch-rate sample, the watchdog timer for the fail-safe) and a
  probe (what the controller's host sees: its commands, /diagnostics);
* host ``ground`` (optional): ``validator_node``.

Every data topic crosses the impaired link (UDPv4 only). QoS of the run
(:class:`LoopConfig`): best-effort data subscriptions, DDS deadline and
liveliness lease offered by every publisher and requested by the scheduler's
and plant's subscriptions (docs/nodes.md "QoS across hosts").

The analysis functions are ROS-free: :func:`loop_stats` (loop latency and
missed samples of the plant samples in a time window, from the plant host's
probe) and :func:`link_cut_stats`.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sim_nodes.hosts import Hosts, ros_env


@dataclass
class LoopConfig:
    """Parameters of a distributed run (SI units)."""

    controller_file: str
    rate_hz: float = 200.0
    model: str = "f16"
    mach: float = 0.6
    altitude_m: float = 4572.0
    profile: str = "doublet"
    amplitude: float = 0.05
    start_s: float = 1.0
    width_s: float = 2.0
    frequencies_hz: tuple = ()
    reliability: str = "best_effort"
    depth: int = 1
    deadline_s: float = 0.1
    lease_s: float = 0.3
    stale_timeout_s: float = 0.1
    diagnostics_period_s: float = 0.2
    validator_model: str | None = None
    domain_id: int = 0
    #: > 0: nodes SCHED_FIFO at this priority, the link one above (a control computer's setup)
    rt_priority: int = 0


def _ros_args(params):
    out = ["--ros-args"]
    for k, v in params.items():
        if isinstance(v, bool):
            v = "true" if v else "false"
        elif isinstance(v, list):
            v = "[" + ",".join(str(x) if isinstance(x, str) else repr(float(x))
                               for x in v) + "]"
        out += ["-p", f"{k}:={v}"]
    return out


class DistributedLoop:
    """Run the loop across hosts (context manager); see the module docstring.

    Parameters
    ----------
    cfg : LoopConfig
    workdir : path
        Probe event files and node logs go here.
    seed : int
        Seed of the link's loss/jitter draws.
    """

    def __init__(self, cfg, workdir, seed=0):
        self.cfg = cfg
        self.dir = Path(workdir)
        self.dir.mkdir(parents=True, exist_ok=True)
        names = ["plant", "control"] + (["ground"] if cfg.validator_model else [])
        self.hosts = Hosts(names, seed=seed,
                           rt_priority=cfg.rt_priority + 1 if cfg.rt_priority else 0)
        self.procs = {}
        self.logs = {}

    def _start(self, host, name, module, params):
        log = open(self.dir / f"{name}.log", "w")
        self.logs[name] = log
        argv = [sys.executable, "-m", module, *_ros_args(params)]
        rt = 0 if name == "validator_node" else self.cfg.rt_priority
        self.procs[name] = self.hosts.popen(host, argv, env=ros_env(self.cfg.domain_id),
                                            rt_priority=rt, stdout=log,
                                            stderr=subprocess.STDOUT)

    def __enter__(self):
        c = self.cfg
        qos = {"qos_reliability": c.reliability, "qos_depth": c.depth,
               "qos_deadline_s": c.deadline_s, "qos_liveliness_lease_s": c.lease_s}
        self.hosts.__enter__()
        try:
            self._start("control", "scheduler_node", "lpv_ros.scheduler_node", {
                "controller_file": c.controller_file, "rate_hz": c.rate_hz,
                "trigger": "feedback", "stale_timeout_s": c.stale_timeout_s, "autostart": True,
                "diagnostics_period_s": c.diagnostics_period_s,
                "input_stamp_topic": "/control/input_stamp", **qos})
            self._start("control", "control_probe", "sim_nodes.loop_probe", {
                "out_file": str(self.dir / "control.events"), "qos_reliability": "reliable",
                "record": ["elevator_cmd", "diagnostics"]})
            self._start("plant", "plant_probe", "sim_nodes.loop_probe", {
                "out_file": str(self.dir / "plant.events"), "qos_reliability": c.reliability})
            self._start("plant", "pilot_node", "sim_nodes.pilot_node", {
                "profile": c.profile, "amplitude": c.amplitude, "start_s": c.start_s,
                "width_s": c.width_s, "mode": "clock", **qos,
                **({"frequencies_hz": list(c.frequencies_hz)} if c.frequencies_hz else {})})
            if c.validator_model:
                self._start("ground", "validator_node", "lpv_ros.validator_node", {
                    "model_file": c.validator_model, "dt": 1.0 / c.rate_hz})
            self._start("plant", "plant_node", "sim_nodes.plant_node", {
                "model": c.model, "mach": c.mach, "altitude_m": c.altitude_m,
                "rate_hz": c.rate_hz, "mode": "realtime", **qos})
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def close(self):
        """SIGINT every node, wait, tear the hosts down; returns ``{name: returncode}``."""
        for p in self.procs.values():
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        codes = {}
        for name, p in self.procs.items():
            try:
                codes[name] = p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                codes[name] = p.wait()
        for log in self.logs.values():
            log.close()
        self.hosts.close()
        self.returncodes = codes
        return codes

    # ------------------------------------------------------------ during the run
    def impair(self, **fields):
        """Set the link impairment (:class:`sim_nodes.hosts.Impairment` fields); returns the
        time (ns, CLOCK_REALTIME: the probes' clock) at which the switch applied it."""
        return self.hosts.impair(**fields)["applied_ns"]

    def alive(self):
        """Names of nodes that exited (with their return code); {} while all run."""
        return {n: p.returncode for n, p in self.procs.items() if p.poll() is not None}

    def events(self, host):
        """Parsed probe events of ``host`` (``plant`` or ``control``): see :func:`parse_events`."""
        return parse_events(self.dir / f"{host}.events")

    def wait_loop(self, timeout=60.0, n=50):
        """Block until the plant host has received ``n`` input stamps (the loop runs)."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            dead = self.alive()
            if dead:
                raise RuntimeError(f"nodes exited: {dead}; logs in {self.dir}")
            if len(self.events("plant")["s"]) >= n:
                return
            time.sleep(0.2)
        raise TimeoutError(f"the loop did not start within {timeout} s (logs in {self.dir}): "
                           f"{ {k: len(v) for k, v in self.events('plant').items()} }")

    def rss_mb(self):
        """Resident memory of each node process, MB (``/proc/<pid>/status``)."""
        out = {}
        for name, p in self.procs.items():
            try:
                with open(f"/proc/{p.pid}/status") as f:
                    for line in f:
                        if line.startswith("VmRSS:"):
                            out[name] = int(line.split()[1]) / 1024.0
            except OSError:
                out[name] = float("nan")
        return out


def parse_events(path):
    """Probe events: ``"q"``, ``"e"``: int64 ``(n, 2)`` [source_ns, received_ns] with the values in
    ``"q_value"``, ``"e_value"``; ``"s"``: int64 ``(n, 2)`` [stamp_ns, received_ns]; ``"d"``: list
    of ``(received_ns, level, name, message, values)``. A partial last line is skipped."""
    rows = {"q": [], "e": [], "s": []}
    diags = []
    try:
        text = Path(path).read_text()
    except FileNotFoundError:
        text = ""
    for line in text.splitlines():
        tag, _, rest = line.partition(" ")
        try:
            if tag in ("q", "e"):
                a, b, v = rest.split(" ")
                rows[tag].append((int(a), int(b), float(v)))
            elif tag == "s":
                a, b = rest.split(" ")
                rows[tag].append((int(a), int(b)))
            elif tag == "d":
                t, level, rec = rest.split(" ", 2)
                name, message, values = json.loads(rec)
                diags.append((int(t), int(level), name, message, values))
        except ValueError:
            continue
    out = {"s": np.array(rows["s"], dtype=np.int64).reshape(-1, 2), "d": diags}
    for k in ("q", "e"):
        out[k] = np.array([r[:2] for r in rows[k]], dtype=np.int64).reshape(-1, 2)
        out[k + "_value"] = np.array([r[2] for r in rows[k]], dtype=float)
    return out


def loop_stats(plant_events, t0_ns, t1_ns):
    """Loop latency and missed samples of the plant samples written in ``[t0_ns, t1_ns)``.

    A plant sample is identified by the DDS source time of its pitch-rate message;
    its loop latency is the reception time, on the plant's host, of the first
    input stamp carrying that time (the command computed from it was published
    just before the stamp). A sample with no such stamp is *missed*.

    Returns
    -------
    dict with ``samples``, ``missed``, ``missed_pct``, ``latency_ms_median``,
    ``latency_ms_p99``, ``latency_ms_max``
    """
    src = plant_events["q"][:, 0]
    src = np.unique(src[(src >= t0_ns) & (src < t1_ns)])
    first = {}
    for stamp, recv in plant_events["s"].tolist():
        if stamp not in first or recv < first[stamp]:
            first[stamp] = recv
    lat = np.array([first[k] - k for k in src.tolist() if k in first], dtype=float) / 1e6
    n = int(src.size)
    missed = n - int(lat.size)
    pct = (lambda p: float(np.percentile(lat, p))) if lat.size else (lambda p: float("nan"))
    return {"samples": n, "missed": missed, "missed_pct": 100.0 * missed / n if n else 0.0,
            "latency_ms_median": pct(50), "latency_ms_p99": pct(99),
            "latency_ms_max": float(lat.max()) if lat.size else float("nan")}


def _diag_of(events, prefix):
    return [d for d in events["d"] if d[2].startswith(prefix)]


def link_cut_stats(control_events, plant_events, cut_ns, restore_ns):
    """What the link cut ``[cut_ns, restore_ns)`` did.

    From the controller's host: when the scheduler's /diagnostics went ERROR
    (fail-safe) and back, whether an ERROR report during the cut named a DDS
    deadline / liveliness event and the largest ``deadline_missed_pitch_rate`` it
    reported (the first ERROR may come from the stale-input watchdog before the
    DDS deadline event is dispatched: both fire after the same silence), its
    commands during the cut (they go to the trim and
    hold it), the first change of the command after the restore (the held trim
    -> the first controlled sample: the bumpless resume) and the largest of the
    25 changes from there (the controller's own response), against the largest
    change in the 2 s before the cut. From the plant's host: the gap without
    commands, and the step between the command it held through the cut and the
    first one after (the scheduler moved to the trim while the plant could not
    hear it).
    """
    diags = _diag_of(control_events, "scheduler_node")
    err = [d for d in diags if d[0] >= cut_ns and d[1] == 2]
    first_err = err[0] if err else None
    ok_after = [d for d in diags if d[0] >= restore_ns and d[1] < 2]
    in_cut = [d for d in err if d[0] < restore_ns + 500_000_000]
    t, v = control_events["e"][:, 0], control_events["e_value"]
    before = v[(t >= cut_ns - 2_000_000_000) & (t < cut_ns)]
    during = v[(t >= cut_ns) & (t < restore_ns)]
    after = v[t >= restore_ns]
    # the trim held at the end of the cut: the last ERROR report published during it
    held = [d for d in err if d[0] < restore_ns]
    trim = float(held[-1][4].get("trim_rad", "nan")) if held else float("nan")
    steps = np.abs(np.diff(np.concatenate([during[-1:], after])))
    k = int(np.argmax(steps > 0)) if np.any(steps > 0) else steps.size   # first change
    pr, pv = plant_events["e"][:, 1], plant_events["e_value"]
    window = np.sort(pr[(pr >= cut_ns - 1_000_000_000) & (pr < restore_ns + 2_000_000_000)])
    gap = float(np.max(np.diff(window))) / 1e6 if window.size > 1 else float("nan")
    held, back = pv[pr < cut_ns], pv[pr >= restore_ns]
    plant_step = float(back[0] - held[-1]) if held.size and back.size else float("nan")
    return {
        "error_after_ms": (first_err[0] - cut_ns) / 1e6 if first_err else float("nan"),
        "error_message": first_err[3] if first_err else "",
        "error_values": first_err[4] if first_err else {},
        "dds_event_reported": any("DDS deadline" in d[3] or "liveliness lost" in d[3]
                                  for d in in_cut),
        "deadline_missed_reported": max((int(d[4].get("deadline_missed_pitch_rate", 0))
                                         for d in in_cut), default=0),
        "ok_after_restore_ms": (ok_after[0][0] - restore_ns) / 1e6 if ok_after
        else float("nan"),
        "commands_during_cut": int(during.size),
        "last_command_in_cut_minus_trim_rad": float(during[-1] - trim) if during.size
        else float("nan"),
        "max_step_before_rad": float(np.max(np.abs(np.diff(before)))) if before.size > 1
        else float("nan"),
        "resume_step_rad": float(steps[k]) if k < steps.size else float("nan"),
        "max_step_after_resume_rad": float(np.max(steps[k:k + 25])) if k < steps.size
        else float("nan"),
        "plant_command_gap_ms": gap,
        "plant_step_at_restore_rad": plant_step,
    }
