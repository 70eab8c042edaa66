"""Design problems as data (lpv-problem/1), sources read from controller records, and the
option checks of the design commands."""

import json
import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from lpv_design.cli import EXIT_GOAL, main
from lpv_design.errors import ModelFileError
from lpv_design.io import write_lft
from lpv_design.lft import LFTSystem, Signal
from lpv_design.problems.design_sources import (SourceConflictError, sources_from_problem,
                                                sources_from_record)
from lpv_design.synthesis.pitch_rate_plant import design_plant, load_weights
from lpv_design.problems.f16_pitch import FT, paper_lpv_model
from lpv_design.problems.problem_file import (analysis_points, file_digest, find_problem,
                                              read_problem)
from lpv_design.synthesis.closed_loop_hq import GRID_ALT_FT, GRID_MACH
from test_analyze import pi_controller

ROOT = Path(__file__).resolve().parents[1]
WEIGHTS = ROOT / "params" / "f16_weights.yaml"


def renamed(sys_, signals=None):
    """``sys_`` with blocks mach -> M, altitude -> h in ft (same normalised parameter)."""
    blocks = []
    for b in sys_.blocks:
        if b.name == "mach":
            blocks.append(replace(b, name="M"))
        elif b.name == "altitude":
            blocks.append(replace(b, name="h", units="ft", center=b.center / FT,
                                  half_range=b.half_range / FT))
        else:
            blocks.append(b)
    ins, outs = sys_.inputs, sys_.outputs
    if signals:
        ins = tuple(Signal(signals.get(s.name, s.name), s.units) for s in ins)
        outs = tuple(Signal(signals.get(s.name, s.name), s.units) for s in outs)
    return LFTSystem(sys_.A, sys_.B, sys_.C, sys_.D, tuple(blocks), ins, outs, sys_.states,
                     sys_.dt)


def _problem_text(model_file, h_units="ft", extra=""):
    return f"""format: lpv-problem/1
name: renamed
model: {{file: {model_file}}}
signals: {{control: de, measured: qb}}
scheduling:
  M: {{units: "1", topic: /ac/M}}
  h: {{units: {h_units}, topic: /ac/h}}
weights: {WEIGHTS}
analysis:
  grid: {{M: [0.4, 0.5, 0.6, 0.7, 0.8], h: [5000, 10000, 15000, 20000, 25000]}}
handling: {{airspeed: {{mach: M, altitude: h}}}}
{extra}"""


@pytest.fixture
def renamed_problem(tmp_path):
    model = renamed(paper_lpv_model(), {"elevator": "de", "q": "qb"})
    write_lft(tmp_path / "model.yaml", model, name="renamed_f16")
    (tmp_path / "problem.yaml").write_text(_problem_text("model.yaml"))
    return tmp_path / "problem.yaml"


def test_shipped_f16_problem_is_the_paper_problem():
    """The f16-paper problem file gives bit for bit the plant and the grid used before files."""
    src = sources_from_problem("f16-paper")
    ref = design_plant(paper_lpv_model(), load_weights(WEIGHTS))
    got = src.plant()
    for a, b in zip((got.lft.A, got.lft.B, got.lft.C, got.lft.D),
                    (ref.lft.A, ref.lft.B, ref.lft.C, ref.lft.D)):
        np.testing.assert_array_equal(a, b)
    pts = analysis_points(src.problem, src.model)
    old = [(M, h * FT) for h in GRID_ALT_FT for M in GRID_MACH]
    assert len(pts) == 25
    np.testing.assert_allclose([(p["mach"], p["altitude"]) for p in pts], old, rtol=0, atol=1e-9)
    env = find_problem("f16-envelope")
    assert env.rate_bounds == {"mach": 0.1, "altitude": 250.0}
    assert Path(env.weights_file).name == "f16_weights_envelope.yaml"


@pytest.mark.parametrize("edit,needle", [
    (lambda t: t.replace("format: lpv-problem/1", "format: lpv-problem/9"), "format"),
    (lambda t: t.replace("measured: qb", "measured: q"), "signals.measured"),
    (lambda t: t.replace("control: de", "control: elevator"), "signals.control"),
    (lambda t: t.replace("units: ft", "units: m"), "scheduling.h.units"),
    (lambda t: t.replace("  M: {", "  Mach: {").replace("mach: M", "mach: Mach")
     .replace("{M: [", "{Mach: ["), "scheduling.Mach"),
    (lambda t: t.replace("weights: ", "weights: /nonexistent/"), "weights"),
    (lambda t: t + "rate_bounds: {M: -1}\n", "rate_bounds.M"),
    (lambda t: t.replace("{airspeed: {mach: M, altitude: h}}", "{airspeed: {mach: M}}"),
     "handling.airspeed"),
    (lambda t: t + "colour: red\n", "colour"),
])
def test_bad_problem_file_names_the_field(renamed_problem, edit, needle):
    from lpv_design.problems.problem_file import load_model

    renamed_problem.write_text(edit(renamed_problem.read_text()))
    with pytest.raises(ModelFileError) as exc:
        load_model(read_problem(renamed_problem))
    assert needle in str(exc.value) and str(renamed_problem.resolve()) in str(exc.value)


def _analyze(args, capsys):
    rc = main(["analyze", *args, "--no-mu", "--check-grid", "0", "--json"])
    cap = capsys.readouterr()
    return rc, (json.loads(cap.out) if rc in (0, EXIT_GOAL) else None), cap.err


def test_renamed_aircraft_analyze_equals_f16(renamed_problem, tmp_path, capsys):
    """Another aircraft's names and units (M, h in ft, de -> qb): analyze rates the problem's
    grid and gives the F-16 numbers at the same physical points (airspeed from h converted)."""
    write_lft(tmp_path / "k.yaml", pi_controller(), kind="controller", name="pi")
    write_lft(tmp_path / "k_renamed.yaml", renamed(pi_controller()), kind="controller",
              name="pi_renamed")
    rc, ref, err = _analyze(["--controller", str(tmp_path / "k.yaml"), "--t-end", "4"], capsys)
    assert rc == 0 and "records no design problem; using f16-paper" in err
    rc, got, _ = _analyze(["--controller", str(tmp_path / "k_renamed.yaml"), "--problem",
                           str(renamed_problem), "--figures", str(tmp_path / "figs"),
                           "--t-end", "4"], capsys)
    assert rc == 0, got
    assert (tmp_path / "figs" / "step_grid.png").stat().st_size > 10000
    assert len(got["hq"]) == 25 and got["sources"]["problem"] == "renamed"
    # the result vocabulary follows the problem's blocks: M (dimensionless), h in ft
    from lpv_design.commands.result_schema import check_result

    assert not check_result("analyze", got, ["M", "h_ft"])
    assert check_result("analyze", got, ["mach", "altitude_m"])      # the F-16 keys do not fit
    for a, b in zip(ref["hq"], got["hq"]):
        assert b["M"] == a["mach"] and b["h_ft"] == pytest.approx(a["altitude_m"] / FT, abs=1e-9)
        assert b["steady_error"] == pytest.approx(1.0 - b["q_ss"], abs=1e-15)
        for key in ("t1_s", "dq2_dq1", "delta_t_s", "q_ss", "vt_m_s"):
            assert b[key] == pytest.approx(a[key], rel=1e-9), key
        assert b["level"] == a["level"]


def test_analyze_grid_outside_the_model_is_refused(tmp_path, capsys):
    """A model of M 0.2-0.4 is not graded on the F-16 grid (was: theta up to 5, 'Level 1')."""
    m = paper_lpv_model()
    low = LFTSystem(m.A, m.B, m.C, m.D, (replace(m.blocks[0], center=0.3, half_range=0.1),
                                         m.blocks[1]), m.inputs, m.outputs, m.states)
    write_lft(tmp_path / "low.yaml", low, name="low_mach")
    write_lft(tmp_path / "k.yaml", pi_controller(), kind="controller", name="pi")
    rc, _, err = _analyze(["--controller", str(tmp_path / "k.yaml"), "--model",
                           str(tmp_path / "low.yaml")], capsys)
    assert rc == 2 and "analysis.grid.mach: 0.5" in err and "outside the envelope" in err


def test_controller_record_is_used_and_contradictions_refused(renamed_problem, tmp_path, capsys):
    model = Path(read_problem(renamed_problem).model_file)
    meta = {"problem": "renamed", "problem_file": str(renamed_problem), "model": str(model),
            "model_sha256": file_digest(model), "weights": str(WEIGHTS),
            "weights_sha256": file_digest(WEIGHTS), "envelope_fraction": 1.0}
    k = tmp_path / "k.yaml"
    write_lft(k, renamed(pi_controller()), kind="controller", name="pi", meta=meta)
    rc, res, err = _analyze(["--controller", str(k), "--t-end", "3"], capsys)
    assert rc == 0 and res["sources"]["model"] == str(model) and "note" not in err
    # a copy of the same file is the same model (compared by content)
    (tmp_path / "copy.yaml").write_bytes(model.read_bytes())
    assert _analyze(["--controller", str(k), "--t-end", "3", "--model",
                     str(tmp_path / "copy.yaml")], capsys)[0] == 0
    # a different model, weights or envelope contradicts the record
    other = renamed(paper_lpv_model(), {"elevator": "de", "q": "qb"})
    other = LFTSystem(other.A * 1.01, other.B, other.C, other.D, other.blocks, other.inputs,
                      other.outputs, other.states)
    write_lft(tmp_path / "other.yaml", other, name="other")
    for opts, needle in ((["--model", str(tmp_path / "other.yaml")], "--model"),
                         (["--weights", str(ROOT / "params" / "f16_weights_dkd.yaml")],
                          "--weights"),
                         (["--envelope-fraction", "0.5"], "--envelope-fraction")):
        rc, _, err = _analyze(["--controller", str(k), "--t-end", "3", *opts], capsys)
        assert rc == 2 and needle in err and "--override" in err, err
    rc, res, err = _analyze(["--controller", str(k), "--t-end", "3", "--override", "--model",
                             str(tmp_path / "other.yaml")], capsys)
    assert rc == 0 and res["sources"]["replaced"] == {"model": str(tmp_path / "other.yaml")}
    assert "replaces" in err
    # the recorded model moved away and not beside the controller: a clear error
    sub = tmp_path / "design"
    sub.mkdir()
    (sub / "m.yaml").write_bytes(model.read_bytes())
    write_lft(k, renamed(pi_controller()), kind="controller", name="pi",
              meta=dict(meta, model=str(sub / "m.yaml")))
    assert _analyze(["--controller", str(k), "--t-end", "3"], capsys)[0] == 0
    (sub / "m.yaml").rename(sub / "moved.yaml")
    rc, _, err = _analyze(["--controller", str(k)], capsys)
    assert rc == 2 and "meta.model" in err and "not found" in err


def test_sources_from_record_override_lists_replacements(tmp_path):
    meta = {"problem": "f16-paper", "model": "paper polynomials (lpv_design.problems.f16_pitch)",
            "weights": str(WEIGHTS), "envelope_fraction": 0.5}
    with pytest.raises(SourceConflictError, match="--envelope-fraction 1.0"):
        sources_from_record(meta, str(tmp_path / "k.yaml"), fraction=1.0)
    src = sources_from_record(meta, str(tmp_path / "k.yaml"))
    assert src.envelope_fraction == 0.5 and src.model.blocks[0].half_range == pytest.approx(0.1)
    src = sources_from_record(meta, str(tmp_path / "k.yaml"), fraction=1.0, override=True)
    assert src.replaced == {"envelope-fraction": 1.0}


@pytest.mark.parametrize("opts,needle", [(["--dt", "0.5"], "0 < --dt <= 0.01"),
                                         (["--dt", "-1"], "--dt"),
                                         (["--t-end", "1"], "2 <= --t-end <= 600"),
                                         (["--omega-points", "3"], "must be >= 8")])
def test_analyze_refuses_bad_numbers(tmp_path, capsys, opts, needle):
    write_lft(tmp_path / "k.yaml", pi_controller(), kind="controller", name="pi")
    rc, _, err = _analyze(["--controller", str(tmp_path / "k.yaml"), *opts], capsys)
    assert rc == 2 and needle in err, err


def test_reduce_reports_robust_performance_and_goal(tmp_path, capsys):
    """A design whose μ is >= 1 says so (stderr warning, robust_performance false) and
    --require-mu-below makes it exit 3 with the result still printed and the file written."""
    k = tmp_path / "k.yaml"
    write_lft(k, pi_controller(), kind="controller", name="pi")
    out = tmp_path / "kr.yaml"
    base = ["reduce", "--controller", str(k), "--order", "1", "--out", str(out), "--grid", "1",
            "--omega-points", "16", "--json"]
    assert main(base) == 0
    cap = capsys.readouterr()
    res = json.loads(cap.out)
    assert res["mu_peak_after"] >= 1 and res["robust_performance"] is False
    assert "robust performance NOT achieved" in cap.err and f"{res['mu_peak_after']:.4g}" in cap.err
    out.unlink()
    assert main(base + ["--require-mu-below", "1"]) == EXIT_GOAL
    cap = capsys.readouterr()
    assert json.loads(cap.out)["robust_performance"] is False and out.exists()
    assert "goal not met" in cap.err and "--require-mu-below 1" in cap.err
    assert main(base + ["--require-mu-below", str(res["mu_peak_after"] * 1.01)]) == 0


def test_weights_vocabulary(tmp_path, capsys):
    """Design weights are lpv-design-weights/1 (the old f16-weights/1 tag still reads); a
    validation lpv-weights/1 file is refused by the design commands with what it is."""
    legacy = tmp_path / "legacy.yaml"
    legacy.write_text(WEIGHTS.read_text().replace("lpv-design-weights/1", "f16-weights/1"))
    assert load_weights(legacy).reference_model == load_weights(WEIGHTS).reference_model
    val = tmp_path / "val.yaml"
    val.write_text("format: lpv-weights/1\nuncertainty: {gain: 0.2, zeros: [], poles: []}\n")
    rc = main(["synth", "--problem", "f16-paper", "--weights", str(val), "--out",
               str(tmp_path / "k.yaml")])
    err = capsys.readouterr().err
    assert rc == 2 and "validation weights file" in err and "lpv-design-weights/1" in err


def test_renamed_problem_gives_the_f16_design_plant(renamed_problem):
    """Design plant of another aircraft's names and units: the same weighted plant matrices
    (so synth/dkd designs are the F-16's), its blocks named M and h [ft]."""
    got = sources_from_problem(str(renamed_problem)).plant()
    ref = sources_from_problem("f16-paper").plant()
    for a, b in zip((got.lft.A, got.lft.B, got.lft.C, got.lft.D),
                    (ref.lft.A, ref.lft.B, ref.lft.C, ref.lft.D)):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)
    assert [(b.name, b.units) for b in got.scheduling_blocks] == [("M", "1"), ("h", "ft")]


def test_recorded_weights_changed_needs_override(tmp_path, capsys):
    """Weights edited after the design (digest differs): an error naming the file; with
    --weights FILE --override the analysis runs and says what replaced the record."""
    w = tmp_path / "w.yaml"
    w.write_text(WEIGHTS.read_text())
    meta = {"problem": "f16-paper", "model": "generator f16-paper", "weights": str(w),
            "weights_sha256": file_digest(w), "envelope_fraction": 1.0}
    k = tmp_path / "k.yaml"
    write_lft(k, pi_controller(), kind="controller", name="pi", meta=meta)
    w.write_text(WEIGHTS.read_text() + "# edited\n")
    rc, _, err = _analyze(["--controller", str(k), "--t-end", "3"], capsys)
    assert rc == 2 and "meta.weights" in err and "not found" in err
    rc, _, err = _analyze(["--controller", str(k), "--t-end", "3", "--weights", str(w)], capsys)
    assert rc == 2 and "contradicts" in err
    rc, res, err = _analyze(["--controller", str(k), "--t-end", "3", "--weights", str(w),
                             "--override"], capsys)
    assert rc == 0 and res["sources"]["replaced"] == {"weights": str(w)}


def test_human_output_is_a_table(tmp_path, capsys):
    write_lft(tmp_path / "k.yaml", pi_controller(), kind="controller", name="pi")
    assert main(["analyze", "--controller", str(tmp_path / "k.yaml"), "--no-mu", "--t-end",
                 "3", "--check-grid", "0"]) == 0
    out = capsys.readouterr().out.splitlines()
    head = next(i for i, line in enumerate(out) if line.strip().startswith("mach"))
    assert out[head].split()[:4] == ["mach", "altitude_m", "stable", "q_ss"]
    row = out[head + 1].split()
    assert row[:2] == ["0.4", "1524"] and len(row[3]) <= 6      # 4 significant digits
    # a missed point says which criterion, its value and the limit (not a dict dump)
    miss = out.index("misses:") + 2
    assert re.search(r"  \[dq2_dq1 0\.\d{1,4} > 0\.3\]  ", out[miss]), out[miss]


def test_hl20_problem_one_parameter_and_altitude_table():
    """The shipped HL-20 problem: a Mach-only schedule, the nominal short-period design model,
    and the true airspeed from Mach and the glide's altitude table."""
    from lpv_design.handling import true_airspeed_m_s
    from lpv_design.problems.problem_file import airspeed_function

    src = sources_from_problem("hl20-nominal")
    assert src.model.states == ("q", "alpha") and not src.model.uncertainty_blocks
    assert [b.name for b in src.plant().scheduling_blocks] == ["mach"]
    pts = analysis_points(src.problem, src.model)
    assert [p["mach"] for p in pts] == [0.3, 0.35, 0.4, 0.45, 0.5, 0.55, 0.6]
    vt = airspeed_function(src.problem)
    assert vt({"mach": 0.45}) == pytest.approx(true_airspeed_m_s(0.45, 2000.0 + 25000.0 * 0.15))


def test_hl20_robust_problem_keeps_real_delta_and_reduces():
    """hl20-robust: the physical blocks stay real Δ; keeping only q removes the Mach
    repetitions and Δ channels q does not see, with the frozen response unchanged."""
    from lpv_design.problems.problem_file import GENERATORS
    from lpv_design.synthesis.mu import frequency_response

    src = sources_from_problem("hl20-robust")
    m = src.model
    assert {b.name: (b.kind, b.size) for b in m.blocks} == {
        "mach": ("scheduling", 9), "xcg": ("real_scalar", 1), "zcg": ("real_scalar", 1),
        "iyy": ("real_scalar", 1), "mass": ("real_scalar", 1), "cl": ("real_scalar", 3),
        "cd": ("real_scalar", 2), "cm": ("real_scalar", 1)}
    full = GENERATORS["hl20"](fit_order=3, uncertainty=True, states=["q", "alpha"])
    vals = {"mach": 0.45, "xcg": 0.7, "zcg": -0.4, "iyy": 0.3, "mass": -0.9, "cl": 0.5,
            "cd": -0.2, "cm": 1.0}
    w = np.logspace(-2, 2, 9)
    a = full.select(outputs=["q"]).close(vals)
    b = m.close(vals)
    Fa = frequency_response((a.A, a.B, a.C, a.D), w)
    Fb = frequency_response((b.A, b.B, b.C, b.D), w)
    assert np.abs(Fa - Fb).max() <= 1e-9 * np.abs(Fa).max()


@pytest.mark.parametrize("options,needle", [("{fit_order: 9}", "fit_order"),
                                            ("{outputs: [q, beta]}", "outputs"),
                                            ("{states: [q, beta]}", "states"),
                                            ("{uncertainty: 1}", "uncertainty"),
                                            ("{colour: red}", "model.options")])
def test_hl20_generator_options_are_checked(tmp_path, options, needle):
    from lpv_design.problems.problem_file import load_model

    text = (ROOT / "params" / "problems" / "hl20-nominal.yaml").read_text()
    text = text.replace("options: {fit_order: 3, uncertainty: false, states: [q, alpha]}",
                        f"options: {options}")
    text = text.replace("weights: ../hl20_weights.yaml",
                        f"weights: {ROOT / 'params' / 'hl20_weights.yaml'}")
    (tmp_path / "p.yaml").write_text(text)
    with pytest.raises(ModelFileError, match=needle):
        load_model(read_problem(tmp_path / "p.yaml"))
