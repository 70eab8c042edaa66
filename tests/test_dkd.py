"""D-K-D iteration (lpv_design/synthesis/dkd.py) and the dkd / reduce commands."""

import json

import numpy as np
import pytest

from lpv_design.errors import LPVError, SynthesisError
from lpv_design.lft import Block, LFTSystem
from lpv_design.synthesis.dfit import fit_scaling
from lpv_design.io import write_lft
from lpv_design.synthesis.dkd import (common_dscales, default_omegas, dkd, fit_dscales,
                                      mu_on_grid, performance_block, scale_plant, theta_grid)
from lpv_design.synthesis.dkd_io import recorded_scalings
from lpv_design.synthesis.mu import frequency_response, mu_sweep
from lpv_design.synthesis.plant import GeneralizedPlant, open_uncertainty


def tiny_plant(wu=0.5):
    """1-state scheduled plant, input multiplicative complex uncertainty, 2 perf outputs.

    x' = (-1 + 0.8 th) x + (u + w_D) + d ;  z_D = wu u ;  e = [x, 0.2 u] ; y = x + 0.1 n
    channels: inputs [w_th, w_D, d, n, u], outputs [z_th, z_D, e1, e2, y]
    """
    A = [[-1.0]]
    B = [[0.8, 1.0, 1.0, 0.0, 1.0]]
    C = [[1.0], [0.0], [1.0], [0.0], [1.0]]
    D = np.zeros((5, 5))
    D[1, 4] = wu
    D[3, 4] = 0.2
    D[4, 3] = 0.1
    blocks = (Block.scheduling("th", 0.0, 1.0), Block.uncertainty("unc", "complex_scalar", 1))
    lft = LFTSystem(A, B, C, D, blocks, ["d", "n", "u"], ["e1", "e2", "y"])
    return GeneralizedPlant(lft, ["d", "n"], ["u"], ["e1", "e2"], ["y"])


W = np.logspace(-2, 3, 40)


def _fit(order=2):
    mag = 2.0 * np.sqrt((1 + (W / 0.5) ** 2) / (1 + (W / 5.0) ** 2))
    return fit_scaling(W, mag, order=order)


def test_theta_grid():
    g = theta_grid(2, 3)
    assert g.shape == (9, 2)
    assert {tuple(p) for p in g} == {(a, b) for a in (-1, 0, 1) for b in (-1, 0, 1)}
    with pytest.raises(LPVError, match="n=0"):
        theta_grid(2, 0)


@pytest.mark.parametrize("order", [0, 2])
def test_scaled_plant_equals_pointwise_scaling(order):
    gp = tiny_plant()
    f = _fit(order)
    sp = scale_plant(gp, {"unc": f})
    assert sp.lft.nstates == gp.lft.nstates + 2 * order
    assert [b.name for b in sp.lft.blocks] == ["th", "unc"]
    for th in (-1.0, 0.3):
        P = open_uncertainty(gp.ordered()).close({"th": th}, normalised=True)
        S = open_uncertainty(sp.ordered()).close({"th": th}, normalised=True)
        FP = frequency_response((P.A, P.B, P.C, P.D), W)
        FS = frequency_response((S.A, S.B, S.C, S.D), W)
        h = np.polyval(f.num, 1j * W) / np.polyval(f.den, 1j * W)
        expect = FP.copy()
        expect[:, 0, :] *= h[:, None]          # Delta output row (z_D) times h
        expect[:, :, 0] /= h[:, None]          # Delta input column (w_D) divided by h
        assert np.abs(FS - expect).max() <= 1e-9 * max(1.0, np.abs(expect).max())


def test_scale_plant_rejects_unknown_block():
    with pytest.raises(SynthesisError, match="uncertainty blocks"):
        scale_plant(tiny_plant(), {"nope": _fit(0)})


def _static_controller(gp, k=-2.0):
    """u = k y, scheduled by th through a zero-gain channel (blocks must match the plant)."""
    D = np.zeros((2, 2))
    D[1, 1] = k
    return LFTSystem(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((2, 0)), D,
                     (gp.scheduling_blocks[0],), ["y"], ["u"])


def test_mu_on_grid_matches_direct_sweep_and_common_d():
    gp = tiny_plant()
    K = _static_controller(gp)
    g = mu_on_grid(gp, K, W, n_grid=3)
    assert g.all_stable and g.centre == 1 and len(g.points) == 3
    # independent: close by hand at th = -1 (x' = (-1.8 + k) x + ...) and sweep
    k = -2.0
    a = -1.0 - 0.8 + k
    # inputs [w_D, d, n] -> outputs [z_D, e1, e2]; u = k (x + 0.1 n)
    A = [[a]]
    B = [[1.0, 1.0, 0.1 * k]]
    C = [[0.5 * k], [1.0], [0.2 * k]]
    D = [[0.0, 0.0, 0.5 * 0.1 * k], [0.0, 0.0, 0.0], [0.0, 0.0, 0.2 * 0.1 * k]]
    F = frequency_response((np.array(A), np.array(B), np.array(C), np.array(D)), W)
    r = mu_sweep(F, W, [("complex_scalar", 1), performance_block(gp)])
    assert np.allclose(g.results[0].upper, r.upper, rtol=1e-6)
    assert np.allclose(g.envelope.upper, np.max([x.upper for x in g.results], axis=0))
    assert g.peak_upper == pytest.approx(max(x.peak_upper for x in g.results))
    assert np.all(g.envelope.lower <= g.envelope.upper * (1 + 1e-9))
    # common D over the grid >= mu; on a single point it equals the mu upper bound
    Dc, beta = common_dscales(g, gp)
    assert np.all(beta >= g.envelope.upper * (1 - 1e-6))
    g1 = mu_on_grid(gp, K, W, points=[[0.5]])
    D1, b1 = common_dscales(g1, gp)
    assert np.allclose(b1, g1.envelope.upper, rtol=1e-4)


def test_mu_on_grid_flags_unstable_points():
    gp = tiny_plant()
    K = _static_controller(gp, k=+1.5)     # x' = (-1 + 0.8 th + 1.5) x: unstable for th > -0.6
    g = mu_on_grid(gp, K, W, n_grid=3)
    assert not g.all_stable and g.envelope is None
    assert list(g.stable) == [True, False, False]
    assert np.isinf(g.peak_upper)


def test_dkd_two_iterations_tiny():
    gp = tiny_plant()
    res = dkd(gp, iterations=2, omegas=W, n_grid=3, max_fit_order=1)
    h = res.history
    assert 1 <= len(h) <= 2
    for it in h:
        assert it.mu_lower <= it.mu_upper * (1 + 1e-9)
        assert it.mu_upper <= it.gamma * (1 + 1e-3)       # mu <= LPV certificate
        assert it.controller_order == gp.lft.nstates + 2 * sum(it.fit_orders.values())
        assert it.times_s["total"] >= it.times_s["synthesis"] > 0
    assert h[0].fit_orders == {}
    assert res.best_iteration.mu_upper == min(it.mu_upper for it in h)
    # monotone where claimed: every iteration before the last decreased mu
    for a, b in zip(h[:-2], h[1:-1]):
        assert b.mu_upper < a.mu_upper
    if len(h) == 2 and "no longer decreases" not in res.stop_reason:
        assert h[1].mu_upper < h[0].mu_upper
    s = res.summary()
    assert set(s) >= {"mu_history", "mu_lower_history", "gamma_history", "order", "times_s"}
    assert len(s["mu_history"]) == len(h)
    assert res.controller.blocks == gp.scheduling_blocks


def test_dkd_needs_uncertainty():
    gp = tiny_plant()
    lft = gp.lft.close({"unc": 0.0})
    with pytest.raises(SynthesisError, match="no uncertainty"):
        dkd(GeneralizedPlant(lft, ["d", "n"], ["u"], ["e1", "e2"], ["y"]), iterations=1)
    with pytest.raises(LPVError, match="iterations"):
        dkd(gp, iterations=0)


def test_cli_dkd_and_reduce_on_plant_file(tmp_path, capsys):
    from lpv_design.cli import main
    from lpv_design.io import read_lft
    from lpv_design.synthesis.plant import write_plant

    pf = tmp_path / "tiny.yaml"
    write_plant(pf, tiny_plant())
    kf = tmp_path / "k.yaml"
    rc = main(["dkd", "--plant", str(pf), "--iterations", "2", "--out", str(kf),
               "--omega-points", "30", "--max-fit-order", "1", "--figures", str(tmp_path / "f"),
               "--json"])
    assert rc in (0, None)
    out = json.loads(capsys.readouterr().out)
    assert set(out) >= {"mu_history", "mu_lower_history", "gamma_history", "order", "times_s"}
    assert (tmp_path / "f" / "mu_iterations.png").stat().st_size > 1000
    k = read_lft(kf)
    assert k.kind == "controller" and k.lft.nstates == out["order"]
    assert k.meta["mu_peak"] == pytest.approx(min(out["mu_history"]))
    # the file records the best controller's D-scalings, which rebuild its scaled plant
    best_fits = out["iterations"][out["best_iteration"] - 1]["fit_orders"]
    rec = recorded_scalings(k.meta, str(kf), ["unc"])
    assert {b: f.order for b, f in rec.items()} == best_fits
    # reduce to the plant order (1 state) and report mu before/after
    rf = tmp_path / "kr.yaml"
    rc = main(["reduce", "--controller", str(kf), "--order", "1", "--out", str(rf),
               "--plant", str(pf), "--omega-points", "30", "--json"])
    assert rc in (0, None)
    r = json.loads(capsys.readouterr().out)
    assert r["order"] == 1 and read_lft(rf).lft.nstates == 1
    assert r["mu_peak_before"] == pytest.approx(k.meta["mu_peak"], rel=1e-6)
    assert np.isfinite(r["mu_peak_after"]) or not r["stable_after"]
    assert not r["d_scalings_refitted"] and read_lft(rf).meta["d_scalings"] == k.meta["d_scalings"]
    # --refit-scalings: the D-step on the reduced controller's own μ, at the recorded order
    rf2 = tmp_path / "kr2.yaml"
    assert main(["reduce", "--controller", str(kf), "--order", "1", "--out", str(rf2),
                 "--plant", str(pf), "--omega-points", "30", "--refit-scalings",
                 "--json"]) in (0, None)
    assert json.loads(capsys.readouterr().out)["d_scalings_refitted"]
    kr2 = read_lft(rf2)
    assert kr2.meta["reduction"]["d_scalings_refitted"]
    gmu = mu_on_grid(tiny_plant(), kr2.lft, default_omegas(30))
    order = max(best_fits.values())
    want, _, _ = fit_dscales(gmu, tiny_plant(), order=order, max_order=order)
    got = recorded_scalings(kr2.meta, str(rf2), ["unc"])
    w = np.logspace(-2, 4, 50)
    for b in want:
        assert np.allclose(got[b](w), want[b](w), rtol=1e-9)
    # a controller without recorded scalings is refused by name
    kf0 = tmp_path / "k0.yaml"
    write_lft(kf0, kr2.lft, kind="controller", name="plain", meta={})
    assert main(["reduce", "--controller", str(kf0), "--order", "1", "--out",
                 str(tmp_path / "x.yaml"), "--plant", str(pf), "--refit-scalings"]) == 2
    assert "--refit-scalings" in capsys.readouterr().err


@pytest.mark.slow
def test_f16_dkd_paper_model():
    """Full F-16 D-K-D (1-3 minutes): mu decreases from iteration 1; 7-state reduction keeps it."""
    from lpv_design.problems.design_sources import sources_from_problem
    from lpv_design.synthesis.controller_reduction import reduce_controller

    gp = sources_from_problem("f16-paper").plant()
    res = dkd(gp, iterations=4)
    h = res.history
    assert len(h) >= 2
    assert res.best_iteration.mu_upper < 0.5 * h[0].mu_upper
    for it in h:
        assert it.mu_upper <= it.gamma * (1 + 1e-3)
    K = res.controller
    if K.nstates > 7:
        red = reduce_controller(K, 7, "residualize")
        g = mu_on_grid(gp, red.controller)
        assert g.all_stable
        assert g.peak_upper <= res.best_iteration.mu_upper * 1.02


def test_shrink_envelope_same_frozen_models():
    from lpv_design.problems.f16_pitch import paper_lpv_model
    from lpv_design.synthesis.dkd_io import shrink_envelope

    m = paper_lpv_model()
    s = shrink_envelope(m, 0.5)
    assert [b.half_range for b in s.blocks] == [0.5 * b.half_range for b in m.blocks]
    for p in ({"mach": 0.55, "altitude": 4000.0}, {"mach": 0.7, "altitude": 6096.0}):
        a, b = m.evaluate(p), s.evaluate(p)
        for x, y in ((a.A, b.A), (a.B, b.B), (a.C, b.C), (a.D, b.D)):
            assert np.allclose(x, y, rtol=1e-12, atol=1e-12)
    # normalised theta' = +-1 is the shrunk edge: M = 0.6 +- 0.1
    assert s.block("mach").physical(1.0) == pytest.approx(0.7)
    with pytest.raises(LPVError, match="envelope-fraction"):
        shrink_envelope(m, 0.0)


def test_recorded_scalings_round_trip_and_refusals():
    from lpv_design.errors import ModelFileError
    from lpv_design.synthesis.dfit import DFit

    f = _fit(2)
    rec = recorded_scalings({"d_scalings": {"unc": f.as_dict()}}, "k.yaml", ["unc"])
    g = rec["unc"]
    assert g.order == 2 and np.allclose(g(W), f(W), rtol=1e-12)
    # the scaled plant rebuilt from the file equals the one from the fit
    gp = tiny_plant()
    a = open_uncertainty(scale_plant(gp, {"unc": f}).ordered()).close({"th": 0.4}, normalised=True)
    b = open_uncertainty(scale_plant(gp, rec).ordered()).close({"th": 0.4}, normalised=True)
    Fa, Fb = frequency_response(a, W), frequency_response(b, W)
    assert np.abs(Fa - Fb).max() <= 1e-9 * np.abs(Fa).max()
    assert recorded_scalings({}, "k.yaml", ["unc"]) == {}
    with pytest.raises(ModelFileError, match=r"d_scalings.other: the design plant has no"):
        recorded_scalings({"d_scalings": {"other": f.as_dict()}}, "k.yaml", ["unc"])
    with pytest.raises(ModelFileError, match=r"d_scalings.unc: expected"):
        recorded_scalings({"d_scalings": {"unc": [1, 2]}}, "k.yaml", ["unc"])
    with pytest.raises(ModelFileError, match=r"minimum phase; zero 0.5"):
        DFit.from_polynomials([1.0, -0.5], [1.0, 2.0], "d_scalings.unc")
    with pytest.raises(ModelFileError, match="biproper"):
        DFit.from_polynomials([1.0], [1.0, 2.0], "d_scalings.unc")
    with pytest.raises(ModelFileError, match="finite"):
        DFit.from_polynomials([1.0, float("nan")], [1.0, 2.0], "d_scalings.unc")


def test_analyze_certificate_uses_the_recorded_scaled_plant():
    """With recorded D-scalings analyze certifies Fl(P_s, K); the certified gamma bounds the
    frozen H-infinity norms of that scaled loop (computed independently, point by point)."""
    from lpv_design.commands.analyze import _rate_certificate
    from lpv_design.synthesis.dkd import closed_loop_open
    from lpv_design.synthesis.riccati import hinf_norm

    gp = tiny_plant()
    fits = {"unc": _fit(1)}
    K = _static_controller(gp)
    short = {"t_end": 1.0, "dt": 0.01, "n_random": 0}       # the simulated gain is not tested here
    scaled = _rate_certificate(gp, {"th": 0.5}, K, 3, fits, **short)
    plain = _rate_certificate(gp, {"th": 0.5}, K, 3, {}, **short)
    assert scaled["scaled_plant"] and not plain["scaled_plant"]
    assert scaled["d_scalings"]["unc"]["den"] == pytest.approx(list(fits["unc"].den))
    cl = closed_loop_open(scale_plant(gp, fits), K)
    frozen = 0.0
    for th in np.linspace(-1, 1, 9):
        f = cl.close({"th": float(th)}, normalised=True)
        frozen = max(frozen, hinf_norm(f.A, f.B, f.C, f.D))
    assert scaled["gamma"] >= frozen * (1 - 1e-3)
    assert scaled["gamma"] != pytest.approx(plain["gamma"], rel=1e-3)
