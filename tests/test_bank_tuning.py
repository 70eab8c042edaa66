"""HQ-driven Wp tuning of bank patches (`lpv-design bank --hq-tune`): selection rules, Wp
scaling, grid assignment, rating, the ladder loop (fast), and a tuned 2x2 design (slow)."""

import json
import math

import numpy as np
import pytest

from lpv_design.errors import LPVError, SynthesisError
from lpv_design.problems.f16_pitch import FT, paper_lpv_model
from lpv_design.synthesis import bank_design
from lpv_design.synthesis.bank_design import PatchDesign, patch_boxes, tune_patch
from lpv_design.synthesis.bank_tuning import (UNRATED_MISS, assigned_points, candidate_key,
                                              hq_score, parse_gains, rate_hq, scaled_weights,
                                              select_try)
from lpv_design.synthesis.closed_loop_hq import GRID_ALT_FT, GRID_MACH, hq_grid

WEIGHTS = "params/f16_weights_dkd.yaml"


# ------------------------------------------------------------------ selection rules
def _t(gain, mu, n1, n, miss):
    return {"gain": gain, "mu_reduced": mu, "n_level1": n1, "n_points": n, "miss": miss}


def test_select_try_first_all_level1_with_mu_below_1():
    tries = [_t(1, 0.4, 5, 7, 0.3), _t(1.5, 1.02, 7, 7, 0.0), _t(2, 0.8, 7, 7, 0.0),
             _t(3, 0.6, 7, 7, 0.0)]
    # g 1.5 is all Level 1 but μ >= 1 -> skipped; g 2 is the first valid one (not g 3's lower μ)
    assert select_try(tries) == (2, "all Level 1")


def test_select_try_most_level1_then_miss_then_mu():
    tries = [_t(1, 0.4, 5, 7, 0.3), _t(1.5, 0.6, 6, 7, 0.5), _t(2, 0.7, 6, 7, 0.2),
             _t(3, 1.3, 7, 7, 0.0)]
    assert select_try(tries) == (2, "most Level 1")          # 6 L1, smaller miss than g 1.5
    tries[1]["miss"] = 0.2                                     # equal miss -> smaller μ (g 1.5)
    assert select_try(tries) == (1, "most Level 1")
    tries[2]["mu_reduced"] = 0.6                               # all equal -> ladder order
    assert select_try(tries) == (1, "most Level 1")


def test_select_try_skips_errors_and_unstable():
    tries = [{"gain": 1.0, "error": "D-K-D failed"}, _t(1.5, math.inf, 7, 7, 0.0),
             _t(2, 0.9, 2, 7, 3.0)]
    assert select_try(tries) == (2, "most Level 1")


def test_select_try_no_mu_below_1_raises_with_numbers():
    tries = [_t(1, 1.2, 7, 7, 0.0), {"gain": 2.0, "error": "infeasible"}, _t(3, 1.7, 1, 7, 2)]
    with pytest.raises(SynthesisError) as exc:
        select_try(tries)
    msg = str(exc.value)
    assert "g 1: μ 1.2" in msg and "g 2: error infeasible" in msg and "g 3: μ 1.7" in msg


def test_candidate_key_hq_before_mu():
    # a truncated candidate with low μ but an oscillating response loses to a higher-μ one
    trunc = candidate_key(0.47, 4, 6.3)
    resid = candidate_key(0.98, 6, 0.1)
    assert resid < trunc
    assert candidate_key(0.5, 6, 0.1) < candidate_key(0.98, 6, 0.1)     # same HQ -> μ
    assert candidate_key(0.99, 0, 9.0) < candidate_key(1.0, 6, 0.0)     # μ < 1 first
    assert candidate_key(1.5, 6, 0.0) < candidate_key(math.inf, 6, 0.0)


def test_hq_score_and_unrated_points():
    recs = [{"level": 1, "failed": []},
            {"level": 2, "failed": [{"normalised": 0.25}, {"normalised": 0.1}]},
            {"level": None, "failed": [], "error": "unstable"}]
    n1, n, miss = hq_score(recs)
    assert (n1, n) == (1, 3) and miss == pytest.approx(0.35 + UNRATED_MISS)


def test_parse_gains():
    assert parse_gains("1,1.5,2,3") == (1.0, 1.5, 2.0, 3.0)
    assert parse_gains(" 2, 1") == (2.0, 1.0)            # ladder order kept
    for bad in ("", "1,x", "0,1", "-1", "1,nan", "1,1", "inf"):
        with pytest.raises(LPVError, match="--wp-gains"):
            parse_gains(bad)


# ------------------------------------------------------------------ Wp scaling
def test_scaled_weights_is_g_times_wp_in_the_design_plant():
    from lpv_design.synthesis.pitch_rate_plant import design_plant, load_weights

    w = load_weights(WEIGHTS)
    g = 2.5
    wg = scaled_weights(w, g)
    assert scaled_weights(w, 1.0) is w
    assert wg.performance_weight[1] == w.performance_weight[1]
    assert (wg.actuator, wg.uncertainty_weight, wg.reference_model) == \
        (w.actuator, w.uncertainty_weight, w.reference_model)
    om = np.array([0.01, 0.3, 2.0, 17.0, 400.0])
    s = 1j * om
    wp = np.polyval(w.performance_weight[0], s) / np.polyval(w.performance_weight[1], s)
    wpg = np.polyval(wg.performance_weight[0], s) / np.polyval(wg.performance_weight[1], s)
    np.testing.assert_allclose(wpg, g * wp, rtol=1e-14)
    # through the whole weighted plant: only the tracking_error row is multiplied by g
    model = paper_lpv_model()
    pt = {"mach": 0.55, "altitude": 12000 * FT}
    P1 = design_plant(model, w).lft.evaluate(pt)
    Pg = design_plant(model, wg).lft.evaluate(pt)
    r = P1.output_labels.index("tracking_error")
    assert Pg.output_labels == P1.output_labels and Pg.input_labels == P1.input_labels
    for x in s:
        H1 = np.asarray(P1(x)).reshape(P1.noutputs, P1.ninputs)
        Hg = np.asarray(Pg(x)).reshape(Pg.noutputs, Pg.ninputs)
        np.testing.assert_allclose(Hg[r], g * H1[r], rtol=1e-9, atol=1e-12)
        others = [k for k in range(P1.noutputs) if k != r]
        np.testing.assert_allclose(Hg[others], H1[others], rtol=1e-9, atol=1e-12)
    with pytest.raises(LPVError, match="gain"):
        scaled_weights(w, 0.0)


# ------------------------------------------------------------------ grid assignment, rating
def test_assigned_points_match_the_written_bank(tmp_path):
    """Tuning points == what read_bank(...).select gives (analyze's rule), and by hand."""
    from lpv_design.bank import read_bank, write_bank
    from lpv_design.io import write_lft
    from lpv_design.synthesis.dkd_io import box_envelope

    from test_analyze import pi_controller

    boxes = patch_boxes(paper_lpv_model(), 2, 2, 0.1)
    got = assigned_points(boxes, GRID_MACH, GRID_ALT_FT)
    # by hand: M 0.4..0.6 -> m0 (0.6 is the tie -> lower index), h 5000..15000 ft -> h0
    for name, pts in got.items():
        i, j = int(name[1]), int(name[4])
        for M, h in pts:
            assert (M <= 0.6) == (i == 0) and (h <= 15000) == (j == 0)
    assert sorted(len(v) for v in got.values()) == [4, 6, 6, 9]
    assert sum(len(v) for v in got.values()) == 25
    entries = []
    for name, box in boxes.items():
        write_lft(tmp_path / f"{name}.yaml", box_envelope(pi_controller(0.4, 2.0), box),
                  kind="controller", name=name)
        entries.append((name, tmp_path / f"{name}.yaml"))
    bank = read_bank(write_bank(tmp_path / "bank.yaml", entries, "PI"))
    for name, pts in got.items():
        for M, h in pts:
            assert bank.patches[bank.select({"mach": M, "altitude": h * FT})].name == name


def test_rating_grid_contains_the_analyze_grid():
    from lpv_design.synthesis.bank_tuning import rating_grid

    assert rating_grid(5) == (GRID_MACH, GRID_ALT_FT)
    m9, h9 = rating_grid(9)
    assert m9[::2] == GRID_MACH and h9[::2] == GRID_ALT_FT          # exact, not approx
    np.testing.assert_allclose(m9, np.linspace(0.4, 0.8, 9), atol=1e-12)
    np.testing.assert_allclose(h9, np.linspace(5000, 25000, 9))
    m13, _ = rating_grid(13)
    assert m13[::3] == GRID_MACH and len(m13) == 13
    for bad in (3, 6, 7, 8, 2.5, True):
        with pytest.raises(LPVError, match="--hq-grid"):
            rating_grid(bad)


def test_rate_hq_matches_hq_grid():
    from lpv_design.synthesis.pitch_rate_plant import load_weights

    from test_analyze import pi_controller

    w = load_weights(WEIGHTS)
    model = paper_lpv_model()
    K = pi_controller(0.4, 2.0)
    pts = [(0.4, 25000.0), (0.8, 5000.0)]
    recs = rate_hq(model, w.actuator, K, pts, t_end=4.0, dt=0.005)
    ref = hq_grid(model, w.actuator, K, machs=(0.4,), alts_ft=(25000.0,), t_end=4.0, dt=0.005) + \
        hq_grid(model, w.actuator, K, machs=(0.8,), alts_ft=(5000.0,), t_end=4.0, dt=0.005)
    for rec, p in zip(recs, ref):
        d = p.as_dict()
        assert rec["level"] == d["level"] and rec["delta_t_s"] == d["delta_t_s"]
        assert rec["t1_s"] == d["t1_s"] and rec["altitude_m"] == d["altitude_m"]
        miss = p.miss()
        assert rec["failed"] == ([] if miss is None else miss["failed"])
        assert (d["level"] == 1) == (not rec["failed"])
        for m in rec["failed"]:
            assert m["normalised"] == pytest.approx(m["amount"] / m["limit"])
            assert m["amount"] > 0


# ------------------------------------------------------------------ the ladder loop
def _fake_design(gain, mu, levels):
    hq = [{"mach": 0.4, "altitude_m": 1524.0 * (k + 1), "level": lv,
           "failed": [] if lv == 1 else [{"criterion": "delta_t_s", "bound": "max", "value": 1.0,
                                          "limit": 0.8, "amount": 0.2, "normalised": 0.25}]}
          for k, lv in enumerate(levels)]
    return PatchDesign(name="p", box={}, controller=None, full_controller=None,
                       mu_history=[mu], mu_full=mu, mu_reduced=mu, gamma=mu, order=7,
                       order_full=9, reduction={"method": "truncate"},
                       dkd_summary={"stop_reason": "x"}, times_s={"total": 1.0}, hq=hq)


def test_tune_patch_ladder(monkeypatch):
    calls = []
    plan = {1.0: (0.4, [1, 2, 2]), 1.5: (0.6, [1, 1, 2]), 2.0: (0.8, [1, 1, 1]),
            3.0: (0.9, [1, 1, 1])}

    def fake(name, model, weights, box, **kw):
        g = weights.performance_weight[0][0] / 1.5          # Wp num [1.5, 3] scaled by g
        calls.append(round(g, 12))
        assert kw["rate"] is not None
        if round(g, 12) == 1.5 and "fail" in plan:
            raise SynthesisError("D-K-D failed at g 1.5")
        return _fake_design(g, *plan[round(g, 12)])

    from lpv_design.synthesis.pitch_rate_plant import load_weights

    monkeypatch.setattr(bank_design, "design_patch", fake)
    w = load_weights(WEIGHTS)
    d = tune_patch("p", None, w, {}, [], gains=(1.0, 1.5, 2.0, 3.0))
    assert calls == [1.0, 1.5, 2.0]                         # stops at the first all-Level 1
    assert d.wp_gain == 2.0 and d.tune_reason == "all Level 1" and d.mu_reduced == 0.8
    assert [t["gain"] for t in d.tries] == [1.0, 1.5, 2.0]
    assert [t["n_level1"] for t in d.tries] == [1, 2, 3]
    assert d.tries[0]["misses"][0]["failed"][0]["criterion"] == "delta_t_s"
    # no all-Level 1 with μ < 1: most Level 1 kept; a failed try is recorded, not fatal
    calls.clear()
    plan.update({2.0: (1.1, [1, 1, 1]), 3.0: (1.4, [1, 1, 1]), "fail": True})
    d = tune_patch("p", None, w, {}, [], gains=(1.0, 1.5, 2.0, 3.0))
    assert calls == [1.0, 1.5, 2.0, 3.0]
    assert d.wp_gain == 1.0 and d.tune_reason == "most Level 1"
    assert d.tries[1] == {"gain": 1.5, "error": "D-K-D failed at g 1.5"}
    plan[1.0] = (1.05, [1, 1, 1])
    with pytest.raises(SynthesisError, match=r"patch 'p': no Wp gain .*g 1: μ 1.05"):
        tune_patch("p", None, w, {}, [], gains=(1.0, 1.5, 2.0, 3.0))


def test_cli_tuning_arguments(capsys, tmp_path):
    from lpv_design.cli import main

    base = ["bank", "--problem", "f16-paper", "--weights", WEIGHTS, "--out", str(tmp_path)]
    assert main(base + ["--wp-gains", "1,2"]) == 2
    assert "need --hq-tune" in capsys.readouterr().err
    assert main(base + ["--hq-tune", "--wp-gains", "1,0"]) == 2
    assert "--wp-gains" in capsys.readouterr().err
    assert main(base + ["--hq-tune", "--tune-orders", "7,x"]) == 2
    assert "--tune-orders" in capsys.readouterr().err
    assert main(base + ["--hq-grid", "9"]) == 2
    assert "need --hq-tune" in capsys.readouterr().err
    assert main(base + ["--hq-tune", "--hq-grid", "7"]) == 2
    assert "--hq-grid" in capsys.readouterr().err


# ------------------------------------------------------------------ measured (slow)
@pytest.mark.slow
def test_tuned_2x2_paper_bank(tmp_path, capsys):
    """Measured (docs/bank.md "HQ tuning"): the tuned 2x2 paper bank keeps μ < 1 per patch and
    has at least the untuned bank's Level 1 count (11/25) on the full grid."""
    from lpv_design.bank import read_bank
    from lpv_design.cli import main

    out_dir = tmp_path / "b"
    assert main(["bank", "--problem", "f16-paper", "--weights", WEIGHTS, "--patches", "2x2",
                 "--overlap", "0.1", "--iterations", "3", "--order", "7", "--hq-tune",
                 "--out", str(out_dir), "--json"]) in (0, None)
    out = json.loads(capsys.readouterr().out)
    for p in out["patches"]:
        assert p["mu_reduced"] < 1.0 and p["wp_gain"] in (1.0, 1.5, 2.0, 3.0)
        assert p["tries"][-1]["gain"] >= p["wp_gain"]
    bank = read_bank(out["files"]["bank"])
    assert all(p.meta["wp_gain"] == q["wp_gain"] for p, q in zip(bank.patches, out["patches"]))
    assert main(["analyze", "--controller", out["files"]["bank"], "--weights", WEIGHTS, "--no-mu",
                 "--json"]) in (0, None)
    an = json.loads(capsys.readouterr().out)
    assert an["stable_everywhere"]
    # the tuning's own count at the assigned points is what analyze reports
    assert an["level_counts"]["1"] == sum(p["tries"][[t["gain"] for t in p["tries"]].index(
        p["wp_gain"])]["n_level1"] for p in out["patches"])
    assert an["level_counts"]["1"] >= 11


@pytest.mark.slow  # 36 s: a full patch design with the HQ-then-mu reduction choice
def test_design_patch_picks_the_reduction_by_hq_then_mu():
    """A rating that favours one reduction wins over μ; the recorded μ are the candidates' μ."""
    from lpv_design.synthesis.pitch_rate_plant import design_plant, load_weights
    from lpv_design.synthesis.bank_design import design_patch
    from lpv_design.synthesis.dkd import default_omegas, mu_on_grid
    from lpv_design.synthesis.dkd_io import box_envelope

    w = load_weights(WEIGHTS)
    model = paper_lpv_model()
    box = patch_boxes(model, 2, 2, 0.1)["m1_h0"]
    om = default_omegas(16)
    seen = []

    def rate_favouring(k_good):
        def rate(K):
            seen.append(K)
            lv = 1 if len(seen) % 2 == k_good else 2
            return [{"mach": 0.7, "altitude_ft": 5000.0, "level": lv,
                     "misses": [] if lv == 1 else [{"normalised": 0.1}]}]
        return rate

    kw = dict(iterations=1, order=5, n_grid=2, omegas=om)
    d_res = design_patch("m1_h0", model, w, box, rate=rate_favouring(1), **kw)  # 1st = resid.
    seen.clear()
    d_tr = design_patch("m1_h0", model, w, box, rate=rate_favouring(0), **kw)   # 2nd = trunc.
    assert d_res.reduction["method"] == "residualize" and d_tr.reduction["method"] == "truncate"
    assert d_res.reduction["selected_by"] == "HQ then μ"
    cands = {c["method"]: c for c in d_tr.reduction["candidates"]}
    assert cands["truncate"]["n_level1"] == 1 and cands["residualize"]["n_level1"] == 0
    assert d_tr.hq[0]["level"] == 1
    # the μ recorded per candidate is the μ of the kept controller (independent re-evaluation)
    plant = design_plant(box_envelope(model, box), w)
    for d in (d_res, d_tr):
        g = mu_on_grid(plant, d.controller, om, n_grid=2)
        assert d.mu_reduced == pytest.approx(g.peak_upper, rel=1e-9)
        assert {c["method"]: c["mu"] for c in d.reduction["candidates"]}[
            d.reduction["method"]] == pytest.approx(g.peak_upper, rel=1e-9)
    # without a rating: lowest μ (the untuned rule)
    d_mu = design_patch("m1_h0", model, w, box, **kw)
    mus = d_mu.reduction["mu_by_method"]
    assert d_mu.reduction["method"] == min(mus, key=mus.get)
    assert "candidates" not in d_mu.reduction
