"""Recorded multisine flights and the wrong-model matrix of docs/validation.md.

Each flight is the stack's closed loop -- nonlinear F-16 plant simulation,
controller runtime, pilot multisine -- run offline in lockstep
(:func:`sim_nodes.offline.record_flight`, sample for sample what the DDS run
records) and written as a rosbag2 with the pilot's excitation message, as
``lpv-design demo`` records its flight. Every model of
:data:`lpv_design.problems.validation_cases.MATRIX` is written as an ``lpv-lft/1``
file stating its hypothesis (block bound, operating point) and judged by
``lpv-design validate`` with no other option -- the command a user runs.
Used by ``tests/test_validation_matrix.py`` and ``bench/validation_matrix.py``.
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass
from pathlib import Path
from lpv_design.cli import build_parser
from lpv_design.io import plain_data, write_lft
from lpv_design.problems.validation_cases import MATRIX, matrix_model, with_input_change
from lpv_design.validation.data import load
from lpv_ros.runtime import ControllerRuntime
from sim_nodes.offline import ensure_trim_schedule, record_flight
from sim_nodes.plant_sim import PlantConfig
from sim_nodes.profiles import make_profile

#: multisine lines of the demo's flight: 0.2 .. 5 Hz, period 5 s
FREQS = tuple(round(0.2 * k, 10) for k in range(1, 26))
#: flight-condition tolerance stated by the matrix models (operating_tolerance)
TOLERANCE = {"mach": 0.02, "altitude": 200.0}


@dataclass(frozen=True)
class Flight:
    """One recorded flight: trim condition, excitation and sensor noise (SI)."""

    id: str
    mach: float
    altitude_m: float
    amplitude: float            #: multisine amplitude of the pitch-rate command, rad/s
    duration_s: float
    noise_std: float = 2e-4     #: pitch-rate gyro noise per sample, rad/s
    seed: int = 3

    def label(self):
        return (f"M {self.mach:g} / {self.altitude_m:.0f} m, {self.amplitude:g} rad/s, "
                f"{self.duration_s:g} s, noise {self.noise_std:g}")


#: the three flights of the matrix (different conditions and excitation levels)
FLIGHTS = (
    Flight("A", 0.6, 4572.0, 0.015, 30.0),
    Flight("B", 0.5, 3048.0, 0.01, 30.0),
    Flight("C", 0.7, 6096.0, 0.02, 20.0),
)


def record(flight, controller_file, out_dir, dt=0.01):
    """Fly ``flight`` with ``controller_file`` and record ``out_dir/<id>_bag`` (rebuilt).

    Returns
    -------
    Path
        The rosbag2 directory.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    bag = out / f"{flight.id}_bag"
    if bag.exists():
        shutil.rmtree(bag)
    ctrl, _ = ensure_trim_schedule(controller_file, out)
    cfg = PlantConfig(model="f16", mach=flight.mach, altitude_m=flight.altitude_m, dt=dt,
                      noise_std=flight.noise_std, seed=flight.seed)
    profile = make_profile("multisine", flight.amplitude, 0.0, 1e6, FREQS)
    record_flight(bag, ControllerRuntime(ctrl, dt), cfg, profile,
                  int(round(flight.duration_s / dt)))
    return bag


def flight_condition(bag):
    """Mean (Mach, altitude [m]) of a recorded flight."""
    fl = load(bag)
    return float(fl["mach"].mean()), float(fl["altitude"].mean())


def write_model(row, condition, path, bound=None, effectiveness=1.0):
    """The ``lpv-lft/1`` file of one matrix row frozen at ``condition`` = (Mach, altitude).

    It states the hypothesis: ``bound`` on ``elevator_eff`` (default the
    row's) and the operating point (``condition``, :data:`TOLERANCE`).
    ``effectiveness`` multiplies the row's control power (detection study).
    """
    model = matrix_model(row, *condition)
    if effectiveness != 1.0:
        model = with_input_change(model, effectiveness)
    return write_lft(path, model, kind="plant", name=f"f16_{row[0]}",
                     bounds={"elevator_eff": row[5] if bound is None else bound},
                     validation={"operating_point": {"mach": condition[0],
                                                     "altitude": condition[1]},
                                 "operating_tolerance": dict(TOLERANCE)},
                     meta={"matrix_row": row[1]})


def validate(model_file, bag, *extra):
    """``lpv-design validate --model FILE --bag BAG --json [extra]`` as a dict.

    Raises
    ------
    LPVError
        As the command does (it would exit with status 2).
    """
    args = build_parser().parse_args(["validate", "--model", str(model_file), "--bag", str(bag),
                                      "--json", *map(str, extra)])
    return plain_data(args._run(args))


def run_matrix(bags, out_dir, rows=None):
    """Every row of the matrix on every flight (models frozen at the flight's mean condition).

    Parameters
    ----------
    bags : dict Flight -> Path
    rows : sequence of MATRIX rows, optional

    Returns
    -------
    list of dict
        ``row, label, bound, expect, flight, gamma_max, invalidated,
        gamma_complex, worst_frequency_rad_s, method``.
    """
    out = []
    for flight, bag in bags.items():
        cond = flight_condition(bag)
        for row in (rows or MATRIX):
            path = write_model(row, cond, Path(out_dir) / f"model_{row[0]}_{flight.id}.yaml")
            res = validate(path, bag)
            out.append({"row": row[0], "label": row[1], "bound": row[5], "expect": row[6],
                        "flight": flight.id, "gamma_max": res["gamma_max"],
                        "invalidated": res["invalidated"],
                        "gamma_complex": res.get("gamma_complex_relaxation_max"),
                        "worst_frequency_rad_s": res["worst_frequency_rad_s"], "method": res["method"]})
    return out


#: detection-power study: record lengths [s] and gyro noise levels [rad/s per sample]
POWER_LENGTHS = (15.0, 30.0, 60.0)
POWER_NOISE = (1e-4, 2e-4, 5e-4, 1e-3)
POWER_AMPLITUDE = 0.01


def detection_threshold(bag, condition, out_dir, bound, side, lo=1e-3, hi=3.0, rtol=0.01):
    """Smallest effectiveness error ``e`` whose model ``x (1 + side e)`` is invalidated.

    Bisection on ``e`` (``side`` +1: more control power than the plant, -1:
    less) between ``lo`` and ``hi``; the models state ``bound`` on
    ``elevator_eff``. ``None`` when even ``hi`` passes.
    """
    path = Path(out_dir) / "power_model.yaml"

    def invalid(e):
        write_model(MATRIX[0], condition, path, bound, 1.0 + side * e)
        return validate(path, bag)["invalidated"]

    hi = min(hi, 0.999) if side < 0 else hi
    if not invalid(hi):
        return None
    if invalid(lo):
        return lo
    while hi - lo > rtol * hi:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if invalid(mid) else (mid, hi)
    return hi


def power_table(controller_file, out_dir, bounds=(0.0, 0.1)):
    """Detection thresholds over :data:`POWER_LENGTHS` x :data:`POWER_NOISE` (M 0.6 / 4572 m).

    The true model is the plant's linearisation at each flight's mean condition.

    Returns
    -------
    list of dict
        ``length_s, noise_std, bound, over, under, true_gamma`` (``over`` /
        ``under``: smallest detected relative error of too much / too little
        control power; ``true_gamma``: the true model's level).
    """
    out = []
    for noise in POWER_NOISE:
        for length in POWER_LENGTHS:
            flight = Flight(f"P{length:g}_{noise:g}", 0.6, 4572.0, POWER_AMPLITUDE, length,
                            noise_std=noise)
            bag = record(flight, controller_file, out_dir)
            cond = flight_condition(bag)
            for bound in bounds:
                true = write_model(MATRIX[0], cond, Path(out_dir) / "power_true.yaml", bound)
                g = validate(true, bag)["gamma_max"]
                out.append({"length_s": length, "noise_std": noise, "bound": bound,
                            "true_gamma": g,
                            "over": detection_threshold(bag, cond, out_dir, bound, +1),
                            "under": detection_threshold(bag, cond, out_dir, bound, -1)})
    return out


def _pct(x):
    return "none" if x is None else f"{100 * x:.0f} %"


def markdown(matrix, power):
    """The two tables of docs/validation.md (the matrix only when ``power`` is None)."""
    flights = [f for f in FLIGHTS if any(r["flight"] == f.id for r in matrix)]
    lines = ["| model | bound | expected | " + " | ".join(
        f"flight {f.id}: gamma_max (complex relax.)" for f in flights) + " |",
        "|---|---|---|" + "---|" * len(flights)]

    for row in MATRIX:
        cells = []
        for f in flights:
            r = next(x for x in matrix if x["flight"] == f.id and x["row"] == row[0])
            mark = "**" if r["invalidated"] else ""
            cells.append(f"{mark}{r['gamma_max']:.3f}{mark} ({r['gamma_complex']:.3f})")
        lines.append(f"| {row[1]} | {row[5]:g} | {'invalidated' if row[6] else 'not invalidated'}"
                     f" | " + " | ".join(cells) + " |")
    if power is None:
        return "\n".join(lines)
    lines += ["", "| noise std, rad/s | bound | " + " | ".join(
        f"{L:g} s: over / under (true gamma)" for L in POWER_LENGTHS) + " |",
        "|---|---|" + "---|" * len(POWER_LENGTHS)]
    for noise in POWER_NOISE:
        for bound in sorted({p["bound"] for p in power}):
            cells = []
            for L in POWER_LENGTHS:
                p = next(x for x in power if x["noise_std"] == noise and x["length_s"] == L
                         and x["bound"] == bound)
                cells.append(f"{_pct(p['over'])} / {_pct(p['under'])} ({p['true_gamma']:.2f})")
            lines.append(f"| {noise:g} | {bound:g} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv=None):
    """``python -m sim_nodes.validation_flights --controller K.yaml --out DIR``: both tables."""
    import argparse
    import json
    import time

    ap = argparse.ArgumentParser(description="wrong-model matrix and detection-power table "
                                             "(docs/validation.md)")
    ap.add_argument("--controller", required=True, help="controller flown (lpv-lft/1 or bank)")
    ap.add_argument("--out", default="build/validation_matrix")
    ap.add_argument("--no-power", action="store_true",
                    help="the matrix only (the detection-power table takes ~10x longer)")
    args = ap.parse_args(argv)
    out = Path(args.out)
    t0 = time.perf_counter()
    bags = {f: record(f, args.controller, out) for f in FLIGHTS}
    matrix = run_matrix(bags, out)
    power = None if args.no_power else power_table(args.controller, out)
    (out / "tables.json").write_text(json.dumps({"matrix": matrix, "power": power,
                                                 "flights": [f.label() for f in FLIGHTS]},
                                                indent=1))
    print("\n".join(f"flight {f.id}: {f.label()}" for f in FLIGHTS))
    print(markdown(matrix, power))
    print(f"({time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    import sys

    sys.exit(main())
