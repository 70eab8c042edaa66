"""Bank design and analysis: patch boxes, `lpv-design bank`, `lpv-design analyze --controller BANK`."""

import json

import numpy as np
import pytest

from lpv_design.bank import check_coverage, read_bank, write_bank
from lpv_design.commands.result_schema import check_result
from lpv_design.errors import LPVError
from lpv_design.io import write_lft
from lpv_design.problems.f16_pitch import FT, paper_lpv_model
from lpv_design.synthesis.bank_design import (bank_grid_analysis, design_bank, parse_patches,
                                               patch_boxes)
from lpv_design.synthesis.closed_loop_hq import hq_grid
from lpv_design.synthesis.dkd_io import _reparametrise, box_envelope, match_envelope

from test_analyze import pi_controller


def test_patch_boxes_2x2_and_3x3():
    m = paper_lpv_model()
    b = patch_boxes(m, 2, 2, 0.1)
    assert list(b) == ["m0_h0", "m0_h1", "m1_h0", "m1_h1"]
    # normalised [-1, 0.1] and [-0.1, 1]: M 0.4..0.62 and 0.58..0.8; h 5000..16000 / 14000..25000 ft
    assert b["m0_h0"]["mach"] == pytest.approx((0.4, 0.62))
    assert b["m1_h1"]["mach"] == pytest.approx((0.58, 0.8))
    assert b["m0_h0"]["altitude"] == pytest.approx((5000 * FT, 16000 * FT))
    assert b["m0_h1"]["altitude"] == pytest.approx((14000 * FT, 25000 * FT))
    assert check_coverage(list(b.values())) is None
    b3 = patch_boxes(m, 3, 3, 0.05)
    assert len(b3) == 9 and check_coverage(list(b3.values())) is None
    assert b3["m1_h1"]["mach"] == pytest.approx((0.6 - 0.2 / 3 - 0.01, 0.6 + 0.2 / 3 + 0.01))
    # no overlap: touching boxes still cover (closed)
    assert check_coverage(list(patch_boxes(m, 2, 3, 0.0).values())) is None
    with pytest.raises(LPVError, match="overlap"):
        patch_boxes(m, 2, 2, 0.5)
    with pytest.raises(LPVError, match="overlap"):
        patch_boxes(m, 2, 2, -0.1)
    assert parse_patches("2x3") == (2, 3) and parse_patches("1X2") == (1, 2)
    for bad in ("2", "2x", "ax2", "0x2", "2x2x2", "9x1"):
        with pytest.raises(LPVError, match="--patches"):
            parse_patches(bad)


@pytest.fixture(scope="module")
def pi_bank(tmp_path_factory):
    """2x2 bank of PI controllers (gains differ per patch), each re-normalised to its box."""
    d = tmp_path_factory.mktemp("pibank")
    boxes = patch_boxes(paper_lpv_model(), 2, 2, 0.1)
    gains = {}
    entries = []
    for k, (name, box) in enumerate(boxes.items()):
        kp, ki = 0.3 + 0.1 * k, 2.0
        gains[name] = (kp, ki)
        K = box_envelope(pi_controller(kp, ki), box)
        write_lft(d / f"{name}.yaml", K, kind="controller", name=name)
        entries.append((name, d / f"{name}.yaml"))
    path = write_bank(d / "bank.yaml", entries, "PI test bank")
    return read_bank(path), gains, path


def test_bank_grid_analysis_uses_selected_patch(pi_bank):
    from lpv_design.synthesis.pitch_rate_plant import design_plant, load_weights
    from lpv_design.synthesis.dkd import default_omegas, mu_on_grid

    bank, gains, _ = pi_bank
    w = load_weights("params/f16_weights_dkd.yaml")
    model = paper_lpv_model()
    machs, alts = (0.4, 0.6, 0.8), (5000.0, 15000.0, 25000.0)
    om = default_omegas(16)
    res = bank_grid_analysis(bank, model, w, machs, alts, t_end=3.0, dt=0.01, omegas=om)
    assert len(res["points"]) == 9
    seen = set()
    for (p, i), (h, M) in zip(res["points"], [(h, M) for h in alts for M in machs]):
        assert (p.mach, p.altitude_m) == (M, h * FT)
        assert i == bank.select({"mach": M, "altitude": h * FT})
        seen.add(bank.patches[i].name)
        # independent: the unscheduled PI with that patch's gains on the full-envelope model
        (ref,) = hq_grid(model, w.actuator, pi_controller(*gains[bank.patches[i].name]),
                         machs=(M,), alts_ft=(h,), t_end=3.0, dt=0.01)
        assert p.stable == ref.stable
        np.testing.assert_allclose(p.q, ref.q, rtol=1e-9, atol=1e-12)
    assert seen == {"m0_h0", "m0_h1", "m1_h0", "m1_h1"}   # the centre goes to m0_h0 (tie)
    # μ: the same physical controller normalised over the full envelope with the full plant
    full_plant = design_plant(model, w)
    for name, m in res["mu"].items():
        K = bank.patches[bank.index(name)].lft
        Kfull = _reparametrise(K, {b.name: (mb.center, mb.half_range) for b, mb in
                                   zip(K.scheduling_blocks, model.scheduling_blocks)})
        pts = np.array([[model.block(n).normalize(ph[n]) for n in ("mach", "altitude")]
                        for ph in m["points"]])
        g = mu_on_grid(full_plant, Kfull, om, points=pts)
        np.testing.assert_allclose(m["peaks"], g.peaks_upper, rtol=1e-6)


def test_cli_analyze_bank(pi_bank, capsys):
    from lpv_design.cli import main

    bank, gains, path = pi_bank
    rc = main(["analyze", "--controller", str(path), "--weights", "params/f16_weights_dkd.yaml",
               "--omega-points", "12", "--dt", "0.01", "--t-end", "3", "--json"])
    assert rc in (0, None)
    out = json.loads(capsys.readouterr().out)
    assert len(out["hq"]) == 25
    for row in out["hq"]:
        assert row["patch"] == bank.patches[bank.select(
            {"mach": row["mach"], "altitude": row["altitude_m"]})].name
    assert set(out["mu_per_patch"]) == {"m0_h0", "m0_h1", "m1_h0", "m1_h1"}
    assert sum(v["points"] for v in out["mu_per_patch"].values()) == 25
    assert out["mu_peak"] == max(v["mu_peak"] for v in out["mu_per_patch"].values())
    assert out["mu_peak_at"]["patch"] in out["mu_per_patch"]
    assert sum(out["level_counts"].values()) == 25
    assert out["level1_everywhere"] == (not out["misses"])
    assert not check_result("analyze", out, ["mach", "altitude_m"])
    assert {m["patch"] for m in out["misses"]} <= set(out["mu_per_patch"])
    assert main(["analyze", "--controller", str(path), "--envelope-fraction", "0.5",
                 "--json"]) == 2
    assert "do not apply to a bank file" in capsys.readouterr().err
    assert main(["analyze", "--controller", str(path), "--check-grid", "9", "--json"]) == 2
    assert "--check-grid 9: the off-grid check is for one scheduled controller" in \
        capsys.readouterr().err


@pytest.mark.slow   # 26 s; the bank file, runtime and analyze paths stay in the default suite
def test_cli_bank_tiny(tmp_path, capsys):
    """1x2 bank, 1 D-K-D iteration on a coarse grid: files, JSON, bank file loads."""
    from lpv_design.cli import main

    out_dir = tmp_path / "bank"
    rc = main(["bank", "--problem", "f16-paper", "--weights", "params/f16_weights_dkd.yaml",
               "--patches", "1x2", "--overlap", "0.1", "--iterations", "1", "--order", "5",
               "--grid", "2", "--omega-points", "16", "--out", str(out_dir), "--json"])
    assert rc in (0, None)
    captured = capsys.readouterr()
    out = json.loads(captured.out)
    assert "patch 1/2 m0_h0" in captured.err
    assert [p["name"] for p in out["patches"]] == ["m0_h0", "m0_h1"]
    assert out["mu_peak"] == max(p["mu_reduced"] for p in out["patches"])
    assert not check_result("bank", out, ["mach", "altitude_m"])
    b = read_bank(out["files"]["bank"])
    assert out["files"]["controllers"] == [str(out_dir / f"{n}.yaml") for n in ("m0_h0", "m0_h1")]
    assert [p.name for p in b.patches] == ["m0_h0", "m0_h1"]
    assert b.envelope["mach"] == pytest.approx((0.4, 0.8))
    assert b.envelope["altitude"] == pytest.approx((5000 * FT, 25000 * FT))
    for p, rec in zip(b.patches, out["patches"]):
        assert p.lft.nstates == rec["order"] <= 5
        assert len(rec["mu_history"]) == 1 and np.isfinite(rec["mu_reduced"])
        assert rec["gamma"] >= rec["mu_history"][0] * (1 - 1e-6)   # frozen μ <= LPV γ
        assert p.box["mach"] == pytest.approx(tuple(rec["box"]["mach"]))
        assert p.box["altitude"] == pytest.approx(tuple(rec["box"]["altitude_m"]))
        assert (out_dir / f"{p.name}.full.yaml").exists()
        assert p.meta["patch"] == p.name and p.meta["mu_peak"] == rec["mu_reduced"]
    # the reduced μ recorded is the μ of the written controller (independent re-evaluation)
    from lpv_design.synthesis.pitch_rate_plant import design_plant, load_weights
    from lpv_design.synthesis.dkd import default_omegas, mu_on_grid

    p = b.patches[1]
    plant = design_plant(match_envelope(paper_lpv_model(), p.lft),
                         load_weights("params/f16_weights_dkd.yaml"))
    g = mu_on_grid(plant, p.lft, default_omegas(16), n_grid=2)
    assert g.peak_upper == pytest.approx(out["patches"][1]["mu_reduced"], rel=1e-6)


@pytest.mark.slow
def test_bank_2x2_paper_reaches_mu_below_one(tmp_path):
    """The documented 2x2 design (docs/bank.md): every patch mu < 1 after reduction (~100 s)."""
    from lpv_design.synthesis.pitch_rate_plant import load_weights
    from lpv_design.synthesis.bank_design import design_bank

    designs, path = design_bank(paper_lpv_model(), load_weights("params/f16_weights_dkd.yaml"),
                                tmp_path, 2, 2, overlap=0.1, iterations=3, order=8)
    for d in designs:
        assert d.gamma < 1 and d.mu_full <= d.gamma * (1 + 1e-6)
        assert d.mu_reduced < 0.6, (d.name, d.mu_reduced)
    b = read_bank(path)
    res = bank_grid_analysis(b, paper_lpv_model(), load_weights("params/f16_weights_dkd.yaml"),
                             (0.4, 0.6, 0.8), (5000.0, 15000.0, 25000.0))
    assert all(p.stable for p, _ in res["points"])
    assert max(m["peak"] for m in res["mu"].values()) < 0.6


@pytest.mark.slow
def test_bank_on_two_workers_equals_serial(tmp_path):
    """The patches of a bank designed on a 2-worker Dask LocalCluster are the serial ones."""
    from lpv_design.synthesis.dkd import default_omegas
    from lpv_design.synthesis.pitch_rate_plant import load_weights

    model = paper_lpv_model()
    w = load_weights("params/f16_weights_dkd.yaml")
    kw = dict(n_mach=2, n_alt=1, iterations=1, order=5, n_grid=1, omegas=default_omegas(16))
    serial, _ = design_bank(model, w, tmp_path / "serial", **kw)
    par, path = design_bank(model, w, tmp_path / "par", workers=2, **kw)
    assert [d.name for d in par] == [d.name for d in serial] and path.exists()
    for a, b in zip(serial, par):
        for m, n in zip((a.controller.A, a.controller.B, a.controller.C, a.controller.D),
                        (b.controller.A, b.controller.B, b.controller.C, b.controller.D)):
            np.testing.assert_allclose(n, m, rtol=0, atol=1e-9)
        assert b.mu_reduced == pytest.approx(a.mu_reduced, rel=1e-9)
