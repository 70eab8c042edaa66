"""Benchmark: ``lpv-design montecarlo`` serially vs on 2 local worker processes (same run).

`python bench/montecarlo_sweep.py [--workers 2] [--runs 500]` designs one controller
(``lpv-design synth --problem f16-paper``, untimed), then flies ``--runs`` Monte Carlo runs
(each a perturbed frozen closed loop, step response and handling-quality rating; seed 1)
twice: serially and with ``--workers N`` (one task per run on a Dask LocalCluster, started
inside the timed call). It prints the wall times, their ratio and whether the two JSON
results are identical (they must be, bar the wall time). Set OPENBLAS_NUM_THREADS=1 so that
each worker uses one core.
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
from pathlib import Path

# bench/analyze_sweep.py runs the CLI in-process (loaded from its file: bench/ is no package)
_spec = importlib.util.spec_from_file_location(
    "bench_analyze_sweep", Path(__file__).resolve().parent / "analyze_sweep.py")
_sweep = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_sweep)


def measure(workers=2, runs=500):
    """Wall times of the serial and the ``workers`` sweep and whether their JSON agree."""
    serial, t_serial, t_par, same = _sweep.serial_vs_workers(
        lambda k: ["montecarlo", "--controller", k, "--runs", str(runs), "--seed", "1"], workers)
    return {"serial_s": t_serial, "workers_s": t_par, "identical": same,
            "runs": serial["summary"]["n_runs"], "level_counts": serial["summary"]["level_counts"]}


def rows(workers=2, runs=500):
    m = measure(workers, runs)
    return [{"what": f"montecarlo {m['runs']} runs on {workers} workers vs serial [s]",
             "ours": m["workers_s"], "baseline": m["serial_s"],
             "ratio": m["workers_s"] / m["serial_s"]},
            {"what": "identical JSON (serial vs workers)", "ours": str(m["identical"]),
             "baseline": "True", "ratio": "-"}]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--runs", type=int, default=500)
    args = ap.parse_args(argv)
    _sweep.print_rows(rows(args.workers, args.runs))


if __name__ == "__main__":
    sys.exit(main())
