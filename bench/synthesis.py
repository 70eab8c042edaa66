"""Synthesis benchmarks: F-16 LPV synthesis time vs slycot hinfsyn, γ SDP vs bisection,
LTI reliability (ours vs slycot) on seeded random regular problems, rate-bounded vs
arbitrarily fast synthesis on the F-16 plant.

Prints ``what | ours | baseline | ratio`` rows, all measured in this run.
Run: ``python bench/synthesis.py`` (about a minute).
"""

from __future__ import annotations

import time
import warnings

import control
import numpy as np


def _f16_plant():
    from lpv_design.problems.design_sources import sources_from_problem

    return sources_from_problem("f16-paper").plant()


def _random_lti(seed, n=4, nd=2, nu=1, ne=2, ny=1):
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n))
    B1, B2 = rng.standard_normal((n, nd)), rng.standard_normal((n, nu))
    C1, C2 = rng.standard_normal((ne, n)), rng.standard_normal((ny, n))
    D11 = np.zeros((ne, nd))
    D12, D21 = rng.standard_normal((ne, nu)), rng.standard_normal((ny, nd))
    return A, B1, B2, C1, C2, D11, D12, D21


def _slycot(A, B, C, D, nmeas, ncon):
    P = control.ss(A, B, C, D)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        K, CL, gam, _ = control.hinfsyn(P, nmeas, ncon)
    return K, CL, float(gam)


def f16_rows():
    from lpv_design.synthesis.lpv_hinf import lpv_hinf, minimize_gamma, balance_states
    from lpv_design.synthesis.riccati import hinf_norm

    gp = _f16_plant()
    pd = gp.plant_data()
    t = time.perf_counter()
    res = lpv_hinf(pd)
    t_ours = time.perf_counter() - t
    # slycot on the same plant with the scheduling channels closed at the centre (θ = 0)
    A, B, C, D = pd.frozen(np.zeros(len(pd.theta_sizes)))
    t = time.perf_counter()
    K, CL, gam = _slycot(A, B, C, D, pd.n_y, pd.n_u)
    t_sly = time.perf_counter() - t
    ach = hinf_norm(CL.A, CL.B, CL.C, CL.D)
    pb, _ = balance_states(pd)
    t = time.perf_counter()
    g_sdp = minimize_gamma(pb, method="sdp")
    t_sdp = time.perf_counter() - t
    t = time.perf_counter()
    g_bis = minimize_gamma(pb, method="bisection", rtol=1e-4)
    t_bis = time.perf_counter() - t
    return [
        {"what": "F-16 LPV synthesis time, s (ours: 2 scheduling blocks x3 + Delta; slycot: "
                 "LTI at the centre)", "ours": t_ours, "baseline": t_sly, "ratio": t_ours / t_sly},
        {"what": f"F-16 gamma (ours LPV envelope {res.gamma:.4g} / gamma_opt {res.gamma_opt:.4g}; "
                 f"slycot centre LTI gam {gam:.4g}, achieved {ach:.4g})",
         "ours": res.gamma, "baseline": gam, "ratio": res.gamma / gam},
        {"what": f"F-16 gamma minimisation time, s: direct SDP ({g_sdp.n_solves} solves) vs "
                 f"bisection ({g_bis.n_solves} feasibility SDPs, rtol 1e-4)",
         "ours": t_sdp, "baseline": t_bis, "ratio": t_sdp / t_bis},
        {"what": "F-16 gamma_opt: direct SDP vs bisection", "ours": g_sdp.gamma,
         "baseline": g_bis.gamma, "ratio": g_sdp.gamma / g_bis.gamma},
    ]


def lti_reliability_rows(n_problems=20):
    from lpv_design.synthesis.lpv_hinf import (PlantData, augmented_plant, closed_loop_matrices,
                                               lpv_hinf)
    from lpv_design.synthesis.riccati import hinf_norm, riccati_gamma_opt

    ours_bad = sly_bad = 0
    worst_rel = 0.0
    t_ours = t_sly = 0.0
    sly_ratio = []
    for seed in range(n_problems):
        A, B1, B2, C1, C2, D11, D12, D21 = _random_lti(seed)
        B = np.hstack([B1, B2])
        C = np.vstack([C1, C2])
        D = np.block([[D11, D12], [D21, np.zeros((1, 1))]])
        g_ric = riccati_gamma_opt(A, B1, B2, C1, C2, D11, D12, D21)
        pd = PlantData(A, B, C, D, (), 2, 1, 2, 1)
        t = time.perf_counter()
        res = lpv_hinf(pd)
        t_ours += time.perf_counter() - t
        K = res.controller
        Om = np.block([[K.A, K.B], [K.C, K.D]])
        Acl, Bcl, Ccl, Dcl = closed_loop_matrices(augmented_plant(pd), Om, K.A.shape[0])
        ach = hinf_norm(Acl, Bcl, Ccl, Dcl)
        worst_rel = max(worst_rel, abs(res.gamma_opt / g_ric - 1))
        ours_bad += ach > res.gamma * (1 + 1e-3)
        t = time.perf_counter()
        _, CL, gam = _slycot(A, B, C, D, 1, 1)
        t_sly += time.perf_counter() - t
        ach_s = hinf_norm(CL.A, CL.B, CL.C, CL.D)
        sly_bad += not (ach_s <= gam * (1 + 1e-3))
        sly_ratio.append(ach_s / gam)
    return [
        {"what": f"LTI: returned gamma violated by the achieved norm (> gamma(1+1e-3)), of "
                 f"{n_problems} seeded random 4-state problems (ours vs slycot hinfsyn)",
         "ours": ours_bad, "baseline": sly_bad,
         "ratio": (ours_bad / sly_bad) if sly_bad else float("nan")},
        {"what": "LTI: worst |gamma_opt / Riccati gamma_opt - 1| (ours) vs worst "
                 "achieved/claimed gamma (slycot)", "ours": worst_rel,
         "baseline": max(sly_ratio), "ratio": float("nan")},
        {"what": f"LTI: total synthesis time for {n_problems} problems, s", "ours": t_ours,
         "baseline": t_sly, "ratio": t_ours / t_sly},
    ]


def rate_bounded_rows():
    """Rate-bounded synthesis (5 x 5 grid, degree 2) vs the AG synthesis on the same plant."""
    from lpv_design.synthesis.lpv_hinf import lpv_hinf
    from lpv_design.synthesis.rate_basis import parse_rate_bounds
    from lpv_design.synthesis.rate_bounded import rate_bounded_hinf

    gp = _f16_plant()
    pd = gp.plant_data()
    rates = parse_rate_bounds("mach=0.1,altitude=250", gp.scheduling_blocks)
    t = time.perf_counter()
    ag = lpv_hinf(pd)
    t_ag = time.perf_counter() - t
    t = time.perf_counter()
    rb = rate_bounded_hinf(pd, rates, grid=5, basis_degree=2)
    t_rb = time.perf_counter() - t
    size = rb.size
    return [
        {"what": f"F-16 synthesis time, s: rate-bounded (|dM/dt| <= 0.1/s, |dh/dt| <= 250 m/s; "
                 f"5x5 grid, degree 2; SDP {size['lmis']} LMIs <= {size['lmi_dim']}, "
                 f"{size['variables']} variables) vs arbitrarily fast AG",
         "ours": t_rb, "baseline": t_ag, "ratio": t_rb / t_ag},
        {"what": "F-16 gamma_opt: rate-bounded vs arbitrarily fast AG (same weights)",
         "ours": rb.gamma_opt, "baseline": ag.gamma_opt, "ratio": rb.gamma_opt / ag.gamma_opt},
    ]


def rows():
    return f16_rows() + lti_reliability_rows() + rate_bounded_rows()


if __name__ == "__main__":
    print("what | ours | baseline | ratio")
    for r in rows():
        print(f"{r['what']} | {r['ours']:.4g} | {r['baseline']:.4g} | {r['ratio']:.4g}")
