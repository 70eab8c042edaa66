"""Envelope-crossing flight over DDS: an accelerating climb flown by the outer loop, rated.

``plant_node`` (nonlinear F-16, lockstep), ``scheduler_node`` (the controller
file under test) and ``autopilot_node`` (:mod:`sim_nodes.autopilot`: holds a
Mach/altitude profile by pitch-rate and throttle commands, superimposes
pitch-rate doublets) fly in one process over real DDS
(:class:`sim_nodes.demo_flight.LoopHarness`). The run gives

* a rosbag2 directory ``flight_bag/`` (the ``rosbags`` library, stamped with the
  simulation time): ``/flight/mach``, ``/flight/altitude`` [m],
  ``/flight/pitch_rate`` [rad/s], ``/control/elevator_cmd`` [rad] (the roles
  ``lpv-design validate`` reads), ``/pilot/pitch_rate_cmd`` [rad/s] and
  ``/control/throttle_cmd`` (the applied throttle, 0..1);
* every doublet edge rated with :func:`lpv_design.handling.handling_qualities`
  (Level 1/2/3) on the q that travelled over DDS, with its steady-state error
  ``(q_cmd - q_ss) / Δq_cmd`` (``q_ss``: mean q over the last 10 % of the step's
  record, ``q_cmd`` the command then, ``Δq_cmd`` the command change at the edge;
  positive = short of the command);
* the measured max ``|dM/dt|`` and ``|dh/dt|`` (central differences of the
  recorded Mach and altitude) against the controller's ``meta.rate_bounds``
  (required: a controller without them is refused), beside the peak
  rates the scheduler's own filtered estimate reported on ``/diagnostics``;
* ``envelope_flight.json`` and the figure ``envelope_flight.png`` (q and
  q_cmd, elevator, Mach, altitude, throttle, Level per step).

``python -m sim_nodes.envelope_flight --controller FILE --out DIR [--plan short]``;
the plans are :data:`PLANS` (docs/nodes.md, "Envelope-crossing flight").
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from lpv_design.errors import DataError, LPVError
from lpv_design.handling import handling_qualities
from lpv_design.units import FT
from lpv_design.validation.data import write_bag
from lpv_ros.rate_monitor import file_rate_bounds
from sim_nodes.autopilot_node import AutopilotNode, INT_PARAMETERS, PARAMETERS, build_autopilot
from sim_nodes.demo_flight import LoopHarness, lockstep_params
from sim_nodes.offline import ensure_trim_schedule
from sim_nodes.plant_sim import STATE_LAYOUT

#: flight plans: autopilot_node parameter overrides and the flight duration
PLANS = {
    # M 0.45 / 6000 ft -> M 0.75 / 22000 ft in 125 s (peak 0.0027 /s, 44 m/s; 15 s blends),
    # 8 doublets of 2 deg/s in the steady part of the climb (16 rated steps)
    "full": {"duration_s": 135.0, "autopilot": {}},
    # the first 25 s of a 40 s climb M 0.45 -> 0.55, +1000 m (peak 0.0029 /s, 29 m/s):
    # 2 doublets in the steady climb, 4 rated steps
    "short": {"duration_s": 25.0, "autopilot": {
        "mach1": 0.55, "altitude1_m": 6000 * FT + 1000.0, "start_s": 1.0, "duration_s": 40.0,
        "blend_s": 5.0, "doublet_start_s": 8.0, "doublet_period_s": 9.0, "doublet_count": 2}},
}
BAG_TOPICS = {"mach": "/flight/mach", "altitude": "/flight/altitude",
              "pitch_rate": "/flight/pitch_rate", "elevator_cmd": "/control/elevator_cmd",
              "pitch_rate_cmd": "/pilot/pitch_rate_cmd", "throttle": "/control/throttle_cmd"}


def autopilot_parameters(plan="full", overrides=None):
    """``autopilot_node`` parameters of a plan: node defaults, plan, then ``overrides``."""
    if plan not in PLANS:
        raise ValueError(f"plan must be one of {sorted(PLANS)}, got {plan!r}")
    p = {k: v[0] for k, v in {**PARAMETERS, **INT_PARAMETERS}.items()}
    p["start_from_measurement"] = False
    p.update(PLANS[plan]["autopilot"])
    p.update(overrides or {})
    unknown = sorted(set(p) - set(PARAMETERS) - set(INT_PARAMETERS) - {"start_from_measurement"})
    if unknown:
        raise ValueError(f"unknown autopilot parameters {unknown}")
    return p


def flight_rate_bounds(controller_file):
    """``{name: bound}`` the flight's rates are judged against: the controller file's
    ``meta.rate_bounds`` (:func:`lpv_ros.rate_monitor.file_rate_bounds`, the bounds
    ``scheduler_node`` checks). None recorded: ``ValueError`` naming the field."""
    bounds = file_rate_bounds(controller_file)
    if not bounds:
        raise ValueError(f"{controller_file}: field 'meta.rate_bounds': no finite bound "
                         f"recorded; the envelope flight needs a rate-bounded controller "
                         f"(lpv-design synth/dkd --rate-bounds ...)")
    return bounds


def rate_summary(t, mach, altitude_m, bounds):
    """Max |dM/dt| [1/s] and |dh/dt| [m/s] (central differences) against ``bounds``."""
    mdot = np.gradient(np.asarray(mach, float), t)
    hdot = np.gradient(np.asarray(altitude_m, float), t)
    out = {}
    for name, series, units in (("mach", mdot, "1/s"), ("altitude", hdot, "m/s")):
        peak = float(np.max(np.abs(series)))
        b = bounds.get(name)
        out[name] = {"max_abs_rate": peak, "units": units, "bound": b,
                     "within": None if b is None else bool(peak <= b),
                     "fraction_of_bound": None if b is None else peak / b}
    return out


def rate_steps(t, q, q_cmd, mach, altitude_m, edges, window_s, t_engage=0.0):
    """Handling-quality rating of every doublet edge.

    Parameters
    ----------
    t, q, q_cmd, mach, altitude_m : ndarray
        Recorded samples (s, rad/s, rad/s, 1, m).
    edges : list of (time, change)
        Step times after engagement [s] and nominal command changes [rad/s]
        (:meth:`sim_nodes.autopilot.DoubletTrain.edges`).
    window_s : float
        Record rated after each edge (the doublet half period), s.
    t_engage : float
        Plant time of the autopilot's engagement, s.

    Returns
    -------
    list of dict
        Per edge: ``t_s``, ``mach``, ``altitude_m``, the command change measured on
        ``q_cmd``, ``level`` (None when the record cannot be rated: ``error`` says why), the
        keys of :meth:`lpv_design.handling.Assessment.as_dict` (``t1_s``, ``dq2_dq1``,
        ``delta_t_s``, ``vt_m_s``, ``failed``) and ``steady_error``
        ``(q_cmd - q_ss) / Δq_cmd`` at the end of the record (module docstring).
    """
    out = []
    for te_rel, nominal in edges:
        te = t_engage + te_rel
        k = int(np.searchsorted(t, te - 1e-9))
        if k < 1 or k >= len(t):
            continue
        sel = (t >= te - 0.3) & (t < te + window_s - 1e-9)
        dq_cmd = float(q_cmd[k] - q_cmd[k - 1])
        k_end = int(np.nonzero(sel)[0][-1])
        row = {"t_s": float(t[k]), "mach": float(mach[k]), "altitude_m": float(altitude_m[k]),
               "command_change_rad_s": dq_cmd, "nominal_change_rad_s": float(nominal)}
        try:
            hq = handling_qualities(t[sel], q[sel], mach[k], altitude_m[k], t_step=float(t[k]))
        except DataError as exc:
            row.update(level=None, error=str(exc))
        else:
            row.update(hq.as_dict(),
                       steady_error=(float(q_cmd[k_end]) - hq.metrics.q_ss) / dq_cmd)
        out.append(row)
    return out


def run_envelope_flight(controller_file, out_dir, *, plan="full", duration_s=None,
                        autopilot=None, rate_hz=100.0, storage="mcap", plot=True):
    """Fly the envelope-crossing climb over DDS, record it and rate it.

    Parameters
    ----------
    controller_file : str or Path
        ``lpv-lft/1`` controller or ``lpv-bank/1`` bank (a trim schedule of the
        nonlinear F-16 is added when it has none).
    out_dir : str or Path
        Receives ``flight_bag/``, ``envelope_flight.json`` and ``envelope_flight.png``.
    plan : {"full", "short"}
        :data:`PLANS`.
    duration_s : float, optional
        Flight length, s (default: the plan's).
    autopilot : dict, optional
        ``autopilot_node`` parameter overrides.
    rate_hz : float
    storage : {"mcap", "sqlite3"}
    plot : bool

    Returns
    -------
    dict
        Also written to ``envelope_flight.json`` (see the module docstring).
    """
    from rclpy.parameter import Parameter

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    bag = out / "flight_bag"
    if bag.exists():
        import shutil
        shutil.rmtree(bag)
    ap_params = autopilot_parameters(plan, autopilot)
    plan_ap = build_autopilot(ap_params)        # validates the parameters before any node runs
    duration = float(PLANS[plan]["duration_s"] if duration_s is None else duration_s)
    n = int(round(duration * rate_hz))
    bounds = flight_rate_bounds(controller_file)
    run_file, trim_source = ensure_trim_schedule(controller_file, out)
    plant, _, sched = lockstep_params(run_file, mach=ap_params["mach0"],
                                      altitude_m=ap_params["altitude0_m"], rate_hz=rate_hz,
                                      max_steps=n - 1,      # samples k = 0 .. n - 1
                                      plant_extra={"lockstep_autostart": False})

    def factory(ctx):
        return AutopilotNode("autopilot", context=ctx, parameter_overrides=[
            Parameter(k, value=v) for k, v in ap_params.items()])

    t_wall = time.perf_counter()
    with LoopHarness(plant=plant, pilot=None, scheduler=sched,
                     extra_nodes=[("autopilot", factory)]) as h:
        _start_when_connected(h, 30.0)
        h.wait_samples(n, timeout=60.0 + 0.05 * n)
        h.wait_for(lambda r: len(r.data["elevator"]) >= n, 10.0, "last elevator command")
        arr = h.rec.arrays(n)
        t_engage = h.nodes["autopilot"].autopilot.t_engage
        sched_diag = _final_diagnostics(h, "scheduler", n)
        ap_diag = _final_diagnostics(h, "autopilot", n)
    wall = time.perf_counter() - t_wall

    state = arr["state"]
    t = state[:, STATE_LAYOUT.index("t")]
    throttle = state[:, STATE_LAYOUT.index("throttle")]
    write_bag(bag, {"mach": (t, arr["mach"]), "altitude": (t, arr["altitude"]),
                    "pitch_rate": (t, arr["q"]), "elevator_cmd": (t, arr["elevator"]),
                    "pitch_rate_cmd": (t, arr["q_cmd"]), "throttle": (t, throttle)},
              topics=BAG_TOPICS, storage=storage)
    exc = plan_ap.excitation
    steps = rate_steps(t, arr["q"], arr["q_cmd"], arr["mach"], arr["altitude"], exc.edges(),
                       exc.half_period_s, t_engage)
    ref = np.array([plan_ap.profile.reference(tk - t_engage)[:2] for tk in t])
    rated = [s for s in steps if s["level"] is not None]
    result = {
        "controller": str(controller_file), "controller_run": str(run_file),
        "trim_schedule": trim_source, "plan": plan, "duration_s": duration,
        "samples": int(n), "rate_hz": float(rate_hz), "wall_time_s": round(wall, 3),
        "files": {"bag": str(bag), "figures": []}, "start": {"mach": float(arr["mach"][0]),
                                    "altitude_m": float(arr["altitude"][0])},
        "end": {"mach": float(arr["mach"][-1]), "altitude_m": float(arr["altitude"][-1])},
        "profile": {k: ap_params[k] for k in ("mach0", "altitude0_m", "mach1", "altitude1_m",
                                              "start_s", "duration_s", "blend_s")},
        "profile_peak_rates": {"mach_per_s": plan_ap.profile.peak_mach_rate,
                               "altitude_m_s": plan_ap.profile.peak_climb_rate},
        "tracking": {"max_abs_mach_error": float(np.max(np.abs(ref[:, 0] - arr["mach"]))),
                     "max_abs_altitude_error_m": float(np.max(np.abs(ref[:, 1] -
                                                                     arr["altitude"])))},
        "rate_bounds": bounds,
        "rates": rate_summary(t, arr["mach"], arr["altitude"], bounds),
        "scheduler_rate_estimate": {k: sched_diag.get(k) for k in (
            "mach_rate_per_s_max_abs", "altitude_rate_per_s_max_abs", "mach_rate_per_s_bound",
            "altitude_rate_per_s_bound", "rate_exceeded_samples", "clamped_samples")},
        "autopilot_diagnostics": ap_diag,
        "steps": steps,
        "levels": [s["level"] for s in steps],
        "level1_steps": sum(1 for s in rated if s["level"] == 1),
        "rated_steps": len(rated),
        "max_abs_steady_error": max((abs(s["steady_error"]) for s in rated), default=None),
    }
    if plot:
        result["files"]["figures"].append(str(plot_envelope_flight(
            t, arr, throttle, ref, steps, out / "envelope_flight.png", result)))
    (out / "envelope_flight.json").write_text(json.dumps(result, indent=2))
    return result


#: (topic, subscribers, publishers) the lockstep loop needs before the first sample: a sample
#: whose message finds no subscriber would stall it
CONNECTIONS = (("/flight/state", 2, 1), ("/flight/pitch_rate", 2, 1),
               ("/pilot/pitch_rate_cmd", 2, 1), ("/control/elevator_cmd", 2, 1),
               ("/control/throttle_cmd", 1, 1))


def _start_when_connected(h, timeout):
    """Start the lockstep plant once every topic of :data:`CONNECTIONS` is connected."""
    plant = h.nodes["plant"]
    end = time.monotonic() + timeout
    while True:
        missing = [t for t, n_sub, n_pub in CONNECTIONS
                   if plant.count_subscribers(t) < n_sub or plant.count_publishers(t) < n_pub]
        if not missing:
            break
        if time.monotonic() > end:
            raise TimeoutError(f"lockstep loop not connected after {timeout} s: {missing}")
        time.sleep(0.05)
    time.sleep(0.2)          # discovery seen; let the readers match
    plant.start()


def _final_diagnostics(h, node, n, timeout=10.0):
    """Values of node ``node``'s /diagnostics status after the whole flight.

    Its periodic status runs on the (stopped) simulation clock, so the node publishes one
    more now; waits until a status counting all ``n`` samples has arrived over DDS.
    """
    def final(rec):
        for _, name, _, _, vals in reversed(rec.diagnostics):
            if name.startswith(node):
                vals = dict(vals)
                return vals if int(vals.get("samples", -1)) >= n else None
        return None

    h.nodes[node].publish_diagnostics()
    h.wait_for(lambda r: final(r) is not None, timeout, f"final {node} diagnostics")
    return final(h.rec)


def plot_envelope_flight(t, arr, throttle, ref, steps, path, info):
    """q / q_cmd, elevator, Mach, altitude, throttle and the Level of each rated step."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(6, 1, figsize=(9, 12), sharex=True)
    ax[0].plot(t, np.degrees(arr["q_cmd"]), "k--", lw=0.9, label="q_cmd (autopilot)")
    ax[0].plot(t, np.degrees(arr["q"]), "b", lw=0.9, label="q (over DDS)")
    ax[0].set_ylabel("pitch rate, deg/s")
    ax[0].legend(fontsize=7, loc="upper right")
    ax[1].plot(t, np.degrees(arr["elevator"]), "m", lw=0.9)
    ax[1].set_ylabel("elevator cmd, deg")
    ax[2].plot(t, ref[:, 0], "k--", lw=0.9, label="reference")
    ax[2].plot(t, arr["mach"], "c", label="measured")
    ax[2].set_ylabel("Mach")
    ax[2].legend(fontsize=7, loc="lower right")
    ax[3].plot(t, ref[:, 1], "k--", lw=0.9, label="reference")
    ax[3].plot(t, arr["altitude"], "y", label="measured")
    ax[3].set_ylabel("altitude, m")
    ax[3].legend(fontsize=7, loc="lower right")
    ax[4].plot(t, throttle, "g")
    ax[4].set_ylabel("throttle, 0..1")
    colours = {1: "tab:green", 2: "tab:orange", 3: "tab:red"}
    for s in steps:
        lv = s["level"]
        ax[5].plot(s["t_s"], 4 if lv is None else lv, "o", color=colours.get(lv, "k"))
    ax[5].set_ylim(0.5, 4.5)
    ax[5].set_yticks([1, 2, 3, 4], ["Level 1", "Level 2", "Level 3", "not rated"])
    ax[5].invert_yaxis()
    ax[5].set_ylabel("HQ per step")
    ax[5].set_xlabel("sim time, s")
    r = info["rates"]
    ax[0].set_title(
        f"envelope-crossing flight: {info['level1_steps']}/{len(steps)} steps Level 1; "
        f"max |dM/dt| {r['mach']['max_abs_rate']:.4f} /s, max |dh/dt| "
        f"{r['altitude']['max_abs_rate']:.1f} m/s (bounds {r['mach']['bound']}, "
        f"{r['altitude']['bound']})", fontsize=8)
    for a in ax:
        a.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def main(argv=None):
    """``python -m sim_nodes.envelope_flight --controller FILE --out DIR [--plan short]``."""
    import argparse

    ap = argparse.ArgumentParser(description="envelope-crossing climb over DDS (lockstep), "
                                 "recorded as a rosbag2 and rated per pitch-rate step")
    ap.add_argument("--controller", required=True,
                    help="lpv-lft/1 controller file or lpv-bank/1 bank file")
    ap.add_argument("--out", default="build/demo/envelope_flight", help="output directory")
    ap.add_argument("--plan", default="full", choices=sorted(PLANS))
    ap.add_argument("--duration", type=float, default=None, help="flight length, s")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                    help="autopilot_node parameter override (repeatable)")
    ap.add_argument("--storage", default="mcap", choices=("mcap", "sqlite3"))
    args = ap.parse_args(argv)
    overrides = {}
    for item in args.set:
        if "=" not in item:
            ap.error(f"--set expects NAME=VALUE, got {item!r}")
        k, v = item.split("=", 1)
        overrides[k.strip()] = int(v) if k.strip() == "doublet_count" else float(v)

    try:
        res = run_envelope_flight(args.controller, args.out, plan=args.plan,
                                  duration_s=args.duration, autopilot=overrides,
                                  storage=args.storage)
    except (LPVError, ValueError, OSError) as exc:
        import sys
        sys.stderr.write(f"envelope_flight: {exc}\n")
        return 2
    print(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    import sys
    sys.exit(main())
