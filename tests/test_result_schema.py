"""Every `lpv-design COMMAND --json` object has exactly the keys docs/cli.md documents.

The documented keys come from one source, ``lpv_design/commands/result_schema.py``, which
also generates the "JSON results" section of docs/cli.md (``tests/test_docs.py`` checks that
it is current). Cheap runs of inspect, synth, dkd, reduce, analyze and validate are here;
``model``, ``trim`` and ``simulate`` are checked on the README's lines (test_readme_commands),
``weights``, ``bank``, ``demo`` and the bank form of ``analyze`` where their own tests run
them (test_validation_cli, test_bank_design, test_demo), the renamed-aircraft vocabulary
(``M``, ``h_ft``) in test_problem_files.
"""

import json
from pathlib import Path

import pytest

from lpv_design.cli import main
from lpv_design.commands.parser import build_parser
from lpv_design.commands.result_schema import SCHEMA, UNIT_SUFFIX, check_result, fields
from lpv_design.io import write_lft
from lpv_design.problems import validation_cases as cases
from lpv_design.synthesis.plant import write_plant
from test_analyze import pi_controller
from test_dkd import tiny_plant

F16 = ["mach", "altitude_m"]


def _json(capsys, argv, status=0):
    rc = main([str(a) for a in argv] + ["--json"])
    out = capsys.readouterr().out
    assert rc == status, out
    return json.loads(out)


def test_every_command_has_a_schema_and_the_docs_carry_it():
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    assert set(SCHEMA) == set(sub.choices)
    doc = (Path(__file__).resolve().parents[1] / "docs" / "cli.md").read_text()
    assert "## JSON results" in doc     # current: tests/test_docs.py
    for command in SCHEMA:
        assert f"### `lpv-design {command} --json`" in doc
        for f in fields(command):
            assert f"| `{f.key}` |" in doc


def test_schema_keys_carry_their_units():
    for command in SCHEMA:
        for f in fields(command):
            last = f.path.rsplit(".", 1)[-1]
            if f.unit:
                assert f.unit in UNIT_SUFFIX, (command, f.key)
                assert last.startswith("<") or last.endswith(UNIT_SUFFIX[f.unit]), (command, f.key)
            else:       # no unit: the key must not pretend to have one
                assert not any(last.endswith(s) for s in ("_s", "_m", "_rad", "_ft", "_fps",
                                                          "_mps", "_deg")) or \
                    last in ("times_s",), (command, f.key)


def test_checker_catches_wrong_keys():
    good = {"alpha_rad": 0.1, "throttle": 0.2, "elevator_rad": 0.0, "residual_norm": 0.0,
            "mach": 0.6, "altitude_m": 4572.0, "vt_m_s": 190.0, "theta_rad": 0.1, "pow": 20.0,
            "xcg": 0.3}
    assert check_result("trim", good) == []
    bad = dict(good, vt_mps=good.pop("vt_m_s"))
    assert check_result("trim", bad) == ["result: undocumented key 'vt_mps'",
                                         "result: documented key 'vt_m_s' missing"]
    miss = {"mach": 0.4, "altitude_m": 1524.0, "level": 2, "why": ["t1 ..."]}
    probs = check_result("analyze", {"misses": [miss]}, F16)
    assert "misses[]: undocumented key 'why'" in probs
    assert "misses[]: documented key 'failed' missing" in probs
    assert "misses[]: condition key 'altitude_m' missing" in check_result(
        "analyze", {"misses": [{"mach": 0.4, "altitude": 1524.0}]}, F16)


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("schema")
    write_plant(d / "tiny.yaml", tiny_plant())
    write_lft(d / "pi.yaml", pi_controller(), kind="controller", name="pi")
    write_lft(d / "plant.yaml", cases.f16_uncertain_model(), kind="plant", name="f16_uncertain")
    cases.write_run_bag(d / "run1", {"elevator_eff": 0.2}, seed=1)
    return d


def test_inspect(files, capsys):
    """(model, trim and simulate: their README lines run in tests/test_readme_commands.py)"""
    from lpv_design.problems.f16_pitch import paper_lpv_model

    m = write_lft(files / "m.yaml", paper_lpv_model(), kind="model", name="m")
    out = _json(capsys, ["inspect", m])
    assert check_result("inspect", out) == [] and out["sample_time_s"] is None


def test_synth_dkd_reduce(files, capsys):
    ks, k, kr = files / "ks.yaml", files / "k.yaml", files / "kr.yaml"
    out = _json(capsys, ["synth", "--plant", files / "tiny.yaml", "--out", ks, "--grid", "3",
                         "--save-plant", files / "p.yaml"])
    assert check_result("synth", out) == []
    assert out["files"] == {"controller": str(ks), "plant": str(files / "p.yaml")}
    out = _json(capsys, ["dkd", "--plant", files / "tiny.yaml", "--iterations", "1", "--out", k,
                         "--omega-points", "20", "--max-fit-order", "1", "--figures", files])
    assert check_result("dkd", out) == []
    assert out["files"] == {"controller": str(k), "figures": [str(files / "mu_iterations.png")]}
    ev = out["mu_evaluation"]
    assert (ev["omega_points"], ev["omega_min_rad_s"], ev["omega_max_rad_s"]) == (20, 1e-2, 1e4)
    assert ev["points"] == 3 and ev["weights"] is None          # 3 points of one parameter
    out = _json(capsys, ["reduce", "--controller", k, "--order", "1", "--out", kr, "--plant",
                         files / "tiny.yaml", "--omega-points", "20"])
    assert check_result("reduce", out) == [] and out["files"] == {"controller": str(kr)}


def test_analyze(files, capsys):
    out = _json(capsys, ["analyze", "--controller", files / "pi.yaml", "--omega-points", "8",
                         "--dt", "0.01", "--t-end", "3", "--check-grid", "2"])
    assert check_result("analyze", out, F16) == []
    assert out["controller_file"] == str(files / "pi.yaml") and out["files"] == {"figures": []}
    assert set(out["mu_peak_at"]) == set(F16)
    assert out["mu_evaluation"]["points"] == len(out["hq"]) == 25
    for m in out["misses"]:
        for c in m["failed"]:
            assert c["criterion"] in out["hq"][0] and c["bound"] in ("max", "min")
            assert c["amount"] == pytest.approx(abs(c["value"] - c["limit"]))


def test_validate(files, capsys):
    out = _json(capsys, ["validate", "--model", files / "plant.yaml", "--bag", files / "run1",
                         "--delta-bound", "0.3", "--structure", "full"])
    assert check_result("validate", out, F16) == [] and out["files"] == {"figures": []}
