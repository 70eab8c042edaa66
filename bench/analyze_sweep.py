"""Benchmark: ``lpv-design analyze`` serially vs on 2 local worker processes (same run).

`python bench/analyze_sweep.py [--workers 2] [--omega-points 73]` designs one controller
(``lpv-design synth --problem f16-paper``, untimed), then analyzes it on the problem's 25
grid points (step responses, handling qualities and μ at each point) twice: serially and with
``--workers N`` (one task per point on a Dask LocalCluster, started inside the timed call).
It prints the wall times, their ratio and whether the two JSON results are identical (they
must be, bar the wall time). Set OPENBLAS_NUM_THREADS=1 so that each worker uses one core.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import tempfile
import time
from pathlib import Path



def cli(argv):
    """``lpv-design ARGV --json`` in this process: (result dict, wall time [s])."""
    from lpv_design.cli import main

    out = io.StringIO()
    t0 = time.perf_counter()
    with contextlib.redirect_stdout(out):
        rc = main([*argv, "--json"])
    wall = time.perf_counter() - t0
    if rc not in (0, None):
        raise RuntimeError(f"lpv-design {' '.join(argv)} exited with {rc}")
    return json.loads(out.getvalue()), wall


def serial_vs_workers(command, workers):
    """Run ``command(controller_file)`` (lpv-design words) on a fresh ``synth --problem
    f16-paper`` controller, serially and with ``--workers``: ``(serial JSON, its wall time,
    the workers' wall time, whether both JSON agree)`` (``total_time_s`` left out)."""
    with tempfile.TemporaryDirectory() as d:
        k = str(Path(d) / "k.yaml")
        cli(["synth", "--problem", "f16-paper", "--out", k])
        base = command(k)
        serial, t_serial = cli(base)
        par, t_par = cli([*base, "--workers", str(workers)])
    serial.pop("total_time_s")
    par.pop("total_time_s")
    return serial, t_serial, t_par, serial == par


def measure(workers=2, omega_points=73):
    """Wall times of the serial and the ``workers`` analyze and whether their JSON agree."""
    serial, t_serial, t_par, same = serial_vs_workers(
        lambda k: ["analyze", "--controller", k, "--omega-points", str(omega_points)], workers)
    return {"serial_s": t_serial, "workers_s": t_par, "identical": same,
            "points": len(serial["hq"]), "mu_peak": serial["mu_peak"]}


def rows(workers=2, omega_points=73):
    m = measure(workers, omega_points)
    return [{"what": f"analyze {m['points']} points, {omega_points} ω, on {workers} workers vs "
                     f"serial [s]", "ours": m["workers_s"], "baseline": m["serial_s"],
             "ratio": m["workers_s"] / m["serial_s"]},
            {"what": "identical JSON (serial vs workers)", "ours": str(m["identical"]),
             "baseline": "True", "ratio": "-"}]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--omega-points", type=int, default=73)
    args = ap.parse_args(argv)
    print_rows(rows(args.workers, args.omega_points))


def print_rows(table):
    """The rows as ``what | ours | baseline | ratio`` lines (times to 0.1 s)."""
    print("what | ours | baseline | ratio")
    for r in table:
        ours = f"{r['ours']:.1f}" if isinstance(r["ours"], float) else r["ours"]
        base = f"{r['baseline']:.1f}" if isinstance(r["baseline"], float) else r["baseline"]
        ratio = f"{r['ratio']:.3f}" if isinstance(r["ratio"], float) else r["ratio"]
        print(f"{r['what']} | {ours} | {base} | {ratio}")


if __name__ == "__main__":
    main()
