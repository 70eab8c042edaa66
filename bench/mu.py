"""Benchmark: 200-frequency μ sweep (upper + scalings + lower bound) versus bare ab13md calls.

System: seeded random stable 15-state closed loop of F-16-like size, M(jω) is 4 x 3,
structure = 1x1 complex uncertainty + 2x3 complex full performance block (padded to 3x3 for ab13md).
Prints "what | ours | baseline | ratio" rows, all measured in this run.
"""

from __future__ import annotations

import time

import numpy as np

from lpv_design.synthesis.mu import frequency_response, mu_sweep

NW = 200
BLOCKS = [("complex_scalar", 1), ("complex_full", (2, 3))]


def representative_system(seed: int = 0, nx: int = 15, p: int = 4, m: int = 3):
    """Seeded random stable system (A, B, C, D): eigenvalues in [-20, -0.2] +- j[0, 10]."""
    rng = np.random.default_rng(seed)
    blocks = []
    k = 0
    while k < nx:
        if nx - k >= 2 and rng.random() < 0.6:
            s, w = -rng.uniform(0.2, 5.0), rng.uniform(0.5, 10.0)
            blocks.append(np.array([[s, w], [-w, s]]))
            k += 2
        else:
            blocks.append(np.array([[-rng.uniform(0.2, 20.0)]]))
            k += 1
    import scipy.linalg as sla

    T = rng.standard_normal((nx, nx))
    A = T @ sla.block_diag(*blocks) @ np.linalg.inv(T)
    B = rng.standard_normal((nx, m))
    C = rng.standard_normal((p, nx)) / np.sqrt(nx)
    D = 0.1 * rng.standard_normal((p, m))
    return A, B, C, D


def _bare_ab13md(F, warm: bool, itype0: int = 2):
    import slycot

    # padded layout: block 1 at [0], full block rows 1..3 (reads 3 outputs) / cols 1..2 (+ zero col)
    n = 4
    nblock = np.array([1, 3])
    itype = np.array([itype0, 2])
    x = None
    out = np.empty(F.shape[0])
    t0 = time.perf_counter()
    for k in range(F.shape[0]):
        Z = np.zeros((n, n), complex)
        Z[:, :3] = F[k]
        if warm and x is not None:
            out[k], _, _, x = slycot.ab13md(Z, nblock, itype, x)
        else:
            out[k], _, _, x = slycot.ab13md(Z, nblock, itype)
    dt = time.perf_counter() - t0
    return out, dt


def rows(repeats: int = 9, mixed_repeats: int = 2) -> list[dict]:
    """Measure; best of ``repeats`` interleaved runs for each timing (the machine is shared)."""
    A, B, C, D = representative_system()
    w = np.logspace(-2, 3, NW)
    F = frequency_response((A, B, C, D), w)
    t_ours, t_cold, t_warm, t_up = [], [], [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        res = mu_sweep(F, w, BLOCKS, warm_start=True, lower=True)
        t_ours.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        mu_sweep(F, w, BLOCKS, warm_start=True, lower=False)
        t_up.append(time.perf_counter() - t0)
        ref_c, dt = _bare_ab13md(F, warm=False)
        t_cold.append(dt)
        ref_w, dt = _bare_ab13md(F, warm=True)
        t_warm.append(dt)
    # mixed structure (real 1x1 uncertainty): warm vs cold ab13md, and our sweep
    mixed = [("real_scalar", 1), ("complex_full", (2, 3))]
    tm_c, tm_w, tm_o = [], [], []
    for _ in range(mixed_repeats):
        ref_m, dt = _bare_ab13md(F, warm=False, itype0=1)
        tm_c.append(dt)
        _, dt = _bare_ab13md(F, warm=True, itype0=1)
        tm_w.append(dt)
        t0 = time.perf_counter()
        res_m = mu_sweep(F, w, mixed, warm_start=True, lower=True)
        tm_o.append(time.perf_counter() - t0)
    agree = float(np.max(np.abs(res.upper - ref_c) / ref_c))
    gap = float(np.max(res.relative_gap))
    o, c, wm, u = min(t_ours), min(t_cold), min(t_warm), min(t_up)
    return [
        {"what": f"mu sweep {NW} freq, upper+D+lower (ours, warm) vs bare ab13md cold", "ours": o, "baseline": c,
         "ratio": o / c},
        {"what": f"mu sweep {NW} freq, upper+D+lower (ours, warm) vs bare ab13md warm", "ours": o, "baseline": wm,
         "ratio": o / wm},
        {"what": f"mu sweep {NW} freq, upper+D only (ours, warm) vs bare ab13md cold", "ours": u, "baseline": c,
         "ratio": u / c},
        {"what": "max rel. diff upper vs bare ab13md | max rel. gap (upper-lower)/upper", "ours": agree,
         "baseline": gap, "ratio": float("nan")},
        {"what": "peak mu upper | peak mu lower", "ours": res.peak_upper, "baseline": res.peak_lower,
         "ratio": res.peak_lower / res.peak_upper},
        {"what": f"mixed (real 1x1 + 2x3 full): bare ab13md warm vs cold, {NW} freq", "ours": min(tm_w),
         "baseline": min(tm_c), "ratio": min(tm_w) / min(tm_c)},
        {"what": "mixed: mu sweep upper+D+G+lower (ours, warm) vs bare ab13md cold", "ours": min(tm_o),
         "baseline": min(tm_c), "ratio": min(tm_o) / min(tm_c)},
        {"what": "mixed: peak upper | peak lower; max rel. gap in last col", "ours": res_m.peak_upper,
         "baseline": res_m.peak_lower, "ratio": float(np.max(res_m.relative_gap))},
    ]


if __name__ == "__main__":
    print("what | ours | baseline | ratio")
    for r in rows():
        print(f"{r['what']} | {r['ours']:.4g} | {r['baseline']:.4g} | {r['ratio']:.3f}")
