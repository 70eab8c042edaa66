"""Benchmark: perturbed HL-20 plants from ONE LFT-LTI linearisation vs re-linearising the nonlinear model.

For 200 seeded random Delta vectors (|delta_i| <= 0.4) at Mach 0.45, the
"ours" route closes the LFT-LTI plant (one linearisation with Delta channels,
done once, timed separately) and the baseline linearises the perturbed
nonlinear model directly for each Delta. Both yield the same A matrices (the
max relative eigenvalue difference is printed); the ratio is the speed-up.
Also: evaluating the fitted LFT-LPV model (order 3) at a Mach/Delta point vs
trimming + linearising the nonlinear model there. All measured in this run.
"""

from __future__ import annotations

import time

import numpy as np

from lpv_design.problems import hl20_longitudinal as P
from lpv_design.models import hl20 as H

N = 200


def rows():
    rng = np.random.default_rng(0)
    deltas = [dict(zip(H.UNCERTAIN_PARAMETERS, rng.uniform(-0.4, 0.4, 8))) for _ in range(N)]
    tp = P.trim(0.45)
    t0 = time.perf_counter()
    sys = P.lft_lti(tp)
    t_lin = time.perf_counter() - t0
    t0 = time.perf_counter()
    closed = [P.close_delta(sys, d)[0] for d in deltas]
    t_ours = time.perf_counter() - t0 + t_lin
    t0 = time.perf_counter()
    direct = [P.linearize_direct(tp.x, tp.u, d)[0] for d in deltas]
    t_base = time.perf_counter() - t0
    err = max(P.match_eigenvalues(np.linalg.eigvals(b), np.linalg.eigvals(a))[2].max()
              for a, b in zip(closed, direct))

    mdl = P.fit_lpv(3)
    machs = rng.uniform(0.3, 0.6, 50)
    t0 = time.perf_counter()
    for m, d in zip(machs, deltas):
        P.evaluate_lpv(mdl.lft, m, d)
    t_lpv = time.perf_counter() - t0
    t0 = time.perf_counter()
    for m, d in zip(machs, deltas):
        P.direct_model(m, d, retrim=True)
    t_trim = time.perf_counter() - t0
    return [
        {"what": f"{N} perturbed LTI plants @M0.45 [s] (max rel eig diff {err:.1e})",
         "ours": t_ours, "baseline": t_base, "ratio": t_base / t_ours},
        {"what": "50 plants at random Mach/Delta: LFT-LPV eval vs trim+linearise [s]",
         "ours": t_lpv, "baseline": t_trim, "ratio": t_trim / t_lpv},
    ]


if __name__ == "__main__":
    print("what | ours | baseline | ratio")
    for r in rows():
        print(f"{r['what']} | {r['ours']:.4f} | {r['baseline']:.4f} | {r['ratio']:.2f}")
