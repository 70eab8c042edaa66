"""Offline closed loop: plant simulation + controller runtime + pilot profile, no ROS.

The same objects and the same per-sample order as the ROS nodes in lockstep
(plant output at ``t_k`` -> pilot command at ``t_k`` -> controller sample ->
plant step), so a lockstep ROS run reproduces it sample for sample. The pilot
is a command profile of time (``pilot_node``) or an outer loop
(:class:`sim_nodes.autopilot.Autopilot`, ``autopilot_node``: pitch-rate and
throttle commands from the measured state).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lpv_design.bank import is_bank_file, read_bank, write_bank
from lpv_design.io import read_lft, write_lft
from lpv_design.validation.data import write_flight_bag
from lpv_ros.runtime import ControllerRuntime
from sim_nodes.autopilot import state_inputs
from sim_nodes.plant_sim import PlantConfig, PlantSim, f16_trim_schedule


@dataclass(frozen=True)
class ClosedLoopRecord:
    """Per-sample histories (length ``n``), SI units."""

    t: np.ndarray             #: s
    q: np.ndarray             #: measured pitch rate, rad/s
    q_cmd: np.ndarray         #: rad/s
    elevator_cmd: np.ndarray  #: total command, rad
    mach: np.ndarray
    altitude_m: np.ndarray
    clamped: np.ndarray       #: bool
    limited: np.ndarray       #: bool
    theta: np.ndarray         #: (n, nblocks)
    throttle: np.ndarray      #: applied over the sample (NaN: plant without engine)


def simulate_closed_loop(runtime: ControllerRuntime, plant_config: PlantConfig, profile, n,
                         autopilot=None):
    """Run ``n`` samples of the closed loop.

    Parameters
    ----------
    runtime : ControllerRuntime or lpv_ros.bank_runtime.BankRuntime
        Fresh runtime (its ``dt`` must equal the plant's).
    plant_config : PlantConfig
    profile : callable ``t [s] -> pitch-rate command [rad/s]``, or None with ``autopilot``
    n : int
        Number of controller samples.
    autopilot : sim_nodes.autopilot.Autopilot, optional
        Outer loop: pitch-rate and throttle commands from each plant output
        (what ``autopilot_node`` does with ``/flight/state``); replaces ``profile``.

    Returns
    -------
    ClosedLoopRecord
    """
    plant = PlantSim(plant_config)
    if abs(runtime.dt - plant_config.dt_ns / 1e9) > 1e-15:
        raise ValueError(f"runtime dt={runtime.dt} s differs from the plant dt="
                         f"{plant_config.dt_ns / 1e9} s")
    if (profile is None) == (autopilot is None):
        raise ValueError("give exactly one of profile and autopilot")
    out = plant.output()
    runtime.prime(out.scheduling)
    rows = []
    for _ in range(int(n)):
        throttle = None
        if autopilot is None:
            r = float(profile(out.t_ns / 1e9))
        else:
            cmd = autopilot.step(*state_inputs(out.state))
            r, throttle = cmd.pitch_rate_cmd, cmd.throttle
        res = runtime.step(out.scheduling, r, out.pitch_rate)
        out_next = plant.step(res.elevator, throttle)
        rows.append((out.t_ns / 1e9, out.pitch_rate, r, res.elevator, out.mach, out.altitude_m,
                     res.clamped, res.limited, res.theta, out_next.state[-1]))
        out = out_next
    cols = list(zip(*rows))
    return ClosedLoopRecord(*(np.array(c) for c in cols[:6]),
                            clamped=np.array(cols[6], bool), limited=np.array(cols[7], bool),
                            theta=np.array(cols[8], float), throttle=np.array(cols[9], float))



def record_flight(path, runtime: ControllerRuntime, plant_config: PlantConfig, profile, n,
                  storage="mcap"):
    """Fly :func:`simulate_closed_loop` and record it as the demo records its flight.

    The bag holds the flight topics and, for a periodic multisine profile,
    the pilot's excitation message (:func:`lpv_design.validation.data.
    write_flight_bag`, the writer :func:`sim_nodes.demo_flight.record_validation_flight`
    uses for the DDS flight).

    Returns
    -------
    ClosedLoopRecord
    """
    rec = simulate_closed_loop(runtime, plant_config, profile, n)
    exc = profile.excitation() if hasattr(profile, "excitation") else None
    write_flight_bag(path, rec.t, rec.mach, rec.altitude_m, rec.q, rec.elevator_cmd,
                     excitation=exc, storage=storage)
    return rec


def ensure_trim_schedule(controller_file, out_dir, xcg=0.30):
    """The controller file with a trim schedule: itself when it has one, else a copy with the
    nonlinear F-16 trim table (:func:`sim_nodes.plant_sim.f16_trim_schedule`) added.

    An ``lpv-bank/1`` bank file is handled patch by patch: when every patch has a
    schedule the bank itself is returned, else a bank in ``out_dir`` listing the
    patches that have one and trimmed copies of the others.

    Returns
    -------
    path : Path
    source : str
        ``"file"`` or a description of the added schedule.
    """
    from pathlib import Path

    if is_bank_file(controller_file):
        bank = read_bank(controller_file)
        if all(p.trim is not None for p in bank.patches):
            return Path(controller_file), "file"
        out_dir = Path(out_dir)
        entries, source = [], "file"
        for p in bank.patches:
            path, src = ensure_trim_schedule(p.path, out_dir, xcg)
            entries.append((p.name, path))
            source = src if src != "file" else source
        meta = dict(bank.meta)
        meta["trim_added_by"] = "sim_nodes.offline.ensure_trim_schedule"
        out = out_dir / (Path(controller_file).stem + "_with_trim.yaml")
        return write_bank(out, entries, description=bank.description, meta=meta), source
    lf = read_lft(controller_file)
    if lf.trim is not None:
        return Path(controller_file), "file"
    trim = f16_trim_schedule(xcg)
    out = Path(out_dir) / (Path(controller_file).stem + "_with_trim.yaml")
    meta = dict(lf.meta)
    meta["trim_added_by"] = "sim_nodes.offline.ensure_trim_schedule"
    write_lft(out, lf.lft, kind=lf.kind, name=lf.name, trim=trim, meta=meta,
              partition=lf.partition)
    return out, trim["source"]
