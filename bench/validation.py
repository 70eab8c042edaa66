"""Validation benchmarks: frequency-domain test on 60 s of 100 Hz data, growth tables.

Rows (what | ours | baseline | ratio), all measured in this run:

* 60 s at 100 Hz (6000 samples, period 10 s, 5 averaged periods), 120
  frequencies, full block: vectorised eigenvalue path vs (a) the same
  algorithm in a per-frequency Python loop and (b) the CVXPY/CLARABEL SDP
  bisection rebuilt for every solve (naive), (c) the parameterised SDP
  re-solved (reuse).
* structured test (S-procedure SDP): parameterised problem reused vs rebuilt.
* growth of the vectorised full-block path with the number of frequencies.
* time-domain test: horizon T -> LMI size and time (non-causal eigenvalue
  path and causal Kelley cutting plane; CLARABEL on the same LMI at small T).
"""

from __future__ import annotations

import os
import time

# OpenBLAS threading on the shared 2-core box makes one 203x203 eigh 90x slower
# (0.52 s vs 0.006 s measured); effective only if numpy is not imported yet.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from lpv_design.problems import validation_cases as cases  # noqa: E402
from lpv_design.validation import frequency as F  # noqa: E402
from lpv_design.validation import time_domain as TD  # noqa: E402

SCHED = {"mach": cases.MACH0, "altitude": cases.ALT0_M}


def _log(msg):
    import sys
    print(f"[validation bench] {msg}", file=sys.stderr, flush=True)


def _timed(fn, repeat=1):
    best = np.inf
    out = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def _data(nbins, period=1000, n_periods=6, seed=1):
    rec = cases.synthetic_record({"elevator_eff": 0.2}, period=period, n_periods=n_periods,
                                 bins=np.arange(1, nbins + 1), seed=seed)
    return rec


def _subset(fd, idx):
    return F.FrequencyData(fd.omega[idx], fd.U[idx], fd.Y[idx], fd.sigma_Y[idx], fd.dt,
                           fd.period, fd.n_periods, fd.n_discarded, fd.bins[idx])


def rows():
    out = []
    fm = F.frozen_model(cases.f16_uncertain_model(), SCHED)
    rec = _data(120)
    assert rec["u"].size == 6000

    def pipeline():
        fd = F.frequency_data(rec["u"], rec["y"], rec["dt"], rec["period"], n_transient=1)
        wn = 2 * F.noise_coverage(fd.omega.size) * F.smooth_sigma(fd.sigma_Y)
        return F.validate(fm, fd, wdelta=0.2, wnoise=wn), fd, wn

    t_vec, (res, fd, wn) = _timed(pipeline, repeat=3)
    forms = F.build_forms(fm, fd, 0.2, wn)
    t_core, fast = _timed(lambda: F.gamma_full_block(forms), repeat=3)

    def loop_eig():
        g = []
        for i in range(fd.omega.size):
            g.append(F.gamma_full_block(F.build_forms(fm, _subset(fd, [i]), 0.2,
                                                      wn[i:i + 1])).gamma[0])
        return np.array(g)

    t_loop, g_loop = _timed(loop_eig)
    assert np.allclose(g_loop, fast.gamma, rtol=1e-9)
    _log(f"vectorised {t_vec:.3f} s, loop {t_loop:.3f} s")
    out.append({"what": f"60 s @100 Hz, {fd.omega.size} freqs, full block: data->verdict, vectorised "
                        f"(s) vs same eig algorithm in a per-frequency loop",
                "ours": t_vec, "baseline": t_loop, "ratio": t_loop / t_vec})
    # SDP baselines on a subset (the naive SDP is slow), scaled per frequency
    idx = np.arange(0, fd.omega.size, 6)
    sub = _subset(fd, idx)
    fsub = F.build_forms(fm, sub, 0.2, wn[idx])
    up = F.gamma_full_block(fsub).gamma_upper * 1.5
    t_naive, sd_naive = _timed(lambda: F.gamma_sdp(fsub, F.full_block(fsub.structure), reuse=False,
                                                   witness=False, upper=up))
    t_reuse, sd_reuse = _timed(lambda: F.gamma_sdp(fsub, F.full_block(fsub.structure), reuse=True,
                                                   witness=False, upper=up))
    per = t_core / fd.omega.size
    _log(f"sdp naive {t_naive:.2f} s, reuse {t_reuse:.2f} s")
    out.append({"what": f"full block per frequency: eig vectorised vs CVXPY SDP bisection rebuilt "
                        f"per solve (s/freq, {idx.size} freqs; max rel diff "
                        f"{np.max(np.abs(sd_naive.gamma / fast.gamma[idx] - 1)):.1e})",
                "ours": per, "baseline": t_naive / idx.size, "ratio": t_naive / idx.size / per})
    out.append({"what": "full block SDP: parameterised CVXPY problem re-solved vs rebuilt (s/freq)",
                "ours": t_reuse / idx.size, "baseline": t_naive / idx.size,
                "ratio": t_naive / t_reuse})
    # structured
    idx2 = np.arange(0, fd.omega.size, 12)
    f2 = F.build_forms(fm, _subset(fd, idx2), 0.2, wn[idx2])
    lo = F.gamma_full_block(f2).gamma
    t_sr, sr = _timed(lambda: F.gamma_sdp(f2, lower=lo, reuse=True))
    t_sn, sn = _timed(lambda: F.gamma_sdp(f2, lower=lo, reuse=False))
    _log(f"structured reuse {t_sr:.2f} s, rebuilt {t_sn:.2f} s")
    out.append({"what": f"structured S-procedure ({idx2.size} freqs, incl. witness search): "
                        f"SDP reused vs rebuilt (s); max gap {np.max(sr.gap):.2e}",
                "ours": t_sr, "baseline": t_sn, "ratio": t_sn / t_sr})
    # growth with the number of frequencies
    base = None
    for nb in (25, 50, 100, 200, 400):
        r = _data(nb)
        fdn = F.frequency_data(r["u"], r["y"], r["dt"], r["period"], 1)
        wnn = 2 * F.noise_coverage(fdn.omega.size) * F.smooth_sigma(fdn.sigma_Y)
        fo = F.build_forms(fm, fdn, 0.2, wnn)
        t, _ = _timed(lambda: F.gamma_full_block(fo), repeat=3)
        base = t if base is None else base
        out.append({"what": f"full block vectorised, {nb} frequencies (s) vs 25",
                    "ours": t, "baseline": base, "ratio": t / base})
    # time-domain horizon
    dt = 0.02
    model = cases.f16_uncertain_model()
    base_nc = base_c = None
    for T in (25, 50, 100, 200):
        u = F.multisine(T, dt, np.arange(1, min(T // 2 - 1, 12)), np.deg2rad(1.0), seed=2)
        sched = {"mach": np.linspace(0.55, 0.65, T), "altitude": np.full(T, cases.ALT0_M)}
        y = cases.simulate_ltv(model, sched, {"elevator_eff": 0.2}, u, dt)[:, 0]
        y = y + 2e-4 * np.random.default_rng(0).standard_normal(T)
        tb, prob = _timed(lambda: TD.horizon_problem(model, u, y, sched, dt, 0.2,
                                                     2 * 2e-4 * np.sqrt(T)))
        tn, rn = _timed(lambda: TD.validate_time_domain(prob, causal=False))
        tc, rc = _timed(lambda: TD.validate_time_domain(prob, n_points=8))
        _log(f"T={T}: build {tb:.2f} s, noncausal {tn:.2f} s, causal {tc:.2f} s")
        base_nc = tn if base_nc is None else base_nc
        base_c = tc if base_c is None else base_c
        out.append({"what": f"time domain T={T} (LMI {prob.N}x{prob.N}): non-causal eig (s), "
                            f"gamma {rn.gamma:.3f}; build {tb:.2f} s",
                    "ours": tn, "baseline": base_nc, "ratio": tn / base_nc})
        out.append({"what": f"time domain T={T}: causal, 9 multipliers, Kelley bisection (s), "
                            f"gamma {rc.gamma:.3f}",
                    "ours": tc, "baseline": base_c, "ratio": tc / base_c})
        if T == 25:
            pts = np.unique(np.linspace(0, T - 1, 9)[1:].round().astype(int))
            g = rc.gamma ** 2 * 0.9
            tk, _ = _timed(lambda: TD.certificate_at(prob, g, pts))
            ts, _ = _timed(lambda: TD.certificate_at_sdp(prob, g, pts))
            out.append({"what": f"time domain T={T}: one LMI feasibility, Kelley vs CLARABEL (s)",
                        "ours": tk, "baseline": ts, "ratio": ts / tk})
    return out


if __name__ == "__main__":
    import warnings

    warnings.simplefilter("ignore")
    for r in rows():
        print(f"{r['what']} | {r['ours']:.4g} | {r['baseline']:.4g} | {r['ratio']:.3g}")
