"""Benchmark: a controller bank designed serially vs on 2 local worker processes (same run).

`python bench/bank_sweep.py [--patches 2x2] [--iterations 1] [--workers 2]` designs the
same bank (F-16 paper problem, params/f16_weights_dkd.yaml, reduced order 7) twice, with
``lpv_design.synthesis.bank_design.design_bank(workers=None)`` and ``workers=N``, and prints
the wall times, their ratio and the largest difference between the two banks' controller
matrices (they must agree to 1e-9). Set OPENBLAS_NUM_THREADS=1 so that each worker uses one
core.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def design(out, nm, nh, iterations, workers):
    from lpv_design.problems.design_sources import sources_from_problem
    from lpv_design.synthesis.bank_design import design_bank
    from lpv_design.synthesis.dkd import default_omegas

    src = sources_from_problem("f16-paper",
                               weights_file=str(ROOT / "params" / "f16_weights_dkd.yaml"))
    t0 = time.perf_counter()
    designs, _ = design_bank(src.model, src.weights, out, n_mach=nm, n_alt=nh,
                             iterations=iterations, order=7, n_grid=2,
                             omegas=default_omegas(41), workers=workers)
    return time.perf_counter() - t0, designs


def max_difference(a, b):
    """Largest absolute difference of the patch controllers' matrices (inf on a shape change)."""
    worst = 0.0
    for x, y in zip(a, b):
        for m, n in zip((x.controller.A, x.controller.B, x.controller.C, x.controller.D),
                        (y.controller.A, y.controller.B, y.controller.C, y.controller.D)):
            if m.shape != n.shape:
                return float("inf")
            worst = max(worst, float(np.max(np.abs(m - n), initial=0.0)))
    return worst


def rows(patches="2x2", iterations=1, workers=2):
    """The two table rows (``bench/run_all.py``): wall times and the controller difference."""
    nm, nh = (int(v) for v in patches.split("x"))
    with tempfile.TemporaryDirectory() as d:
        t_serial, serial = design(Path(d) / "serial", nm, nh, iterations, None)
        t_par, par = design(Path(d) / "workers", nm, nh, iterations, workers)
    return [{"what": f"bank {patches} ({iterations} D-K-D iteration(s)) on {workers} workers vs "
                     f"serial [s]", "ours": t_par, "baseline": t_serial, "ratio": t_par / t_serial},
            {"what": "max |controller difference|", "ours": max_difference(serial, par),
             "baseline": 0.0, "ratio": "-"}]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--patches", default="2x2")
    ap.add_argument("--iterations", type=int, default=1)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args(argv)
    print("what | ours | baseline | ratio")
    for r in rows(args.patches, args.iterations, args.workers):
        cells = [f"{v:.3g}" if isinstance(v, float) else str(v)
                 for v in (r["ours"], r["baseline"], r["ratio"])]
        print(" | ".join([r["what"], *cells]))


if __name__ == "__main__":
    main()
