"""`lpv-design validate` / `weights` end to end on bags written from simulated runs."""

import json

import numpy as np
import pytest

from lpv_design import cli
from lpv_design.commands.result_schema import check_result
from lpv_design.io import write_lft
from lpv_design.problems import validation_cases as cases
from lpv_design.validation import excitation
from lpv_design.validation import frequency as F
from lpv_design.validation.data import uniform_signals, write_bag


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("val")
    model = cases.f16_uncertain_model()
    write_lft(d / "plant.yaml", model, kind="plant", name="f16_uncertain")
    cases.write_run_bag(d / "run1", {"elevator_eff": 0.2}, seed=1)
    cases.write_run_bag(d / "run2", {"elevator_eff": 0.1}, seed=2, storage="sqlite3")
    cases.write_run_bag(d / "wrong", {"elevator_eff": 0.2}, seed=3, alter=cases._actuator_lag())
    return d


def _run(capsys, argv):
    code = cli.main(argv)
    out, err = capsys.readouterr()
    return code, (json.loads(out) if code == 0 else None), err


def test_validate_true_and_wrong(files, capsys):
    code, res, _ = _run(capsys, ["validate", "--model", str(files / "plant.yaml"), "--bag",
                                 str(files / "run1"), "--delta-bound", "0.3", "--json",
                                 "--structure", "full", "--plot", str(files / "g.png")])
    assert code == 0
    assert not check_result("validate", res, ["mach", "altitude_m"])
    assert res["invalidated"] is False and res["gamma_max"] < 1
    assert len(res["frequencies_rad_s"]) == 60 == len(res["gamma"])
    assert abs(res["schedule"]["mach"] - 0.6) < 1e-3 and res["period_s"] == pytest.approx(10.0)
    assert res["files"]["figures"] == [str(files / "g.png")]
    assert (files / "g.png").stat().st_size > 1000
    code, res, _ = _run(capsys, ["validate", "--model", str(files / "plant.yaml"), "--bag",
                                 str(files / "wrong"), "--delta-bound", "0.3", "--json",
                                 "--structure", "full"])
    assert code == 0 and res["invalidated"] is True and res["gamma_max"] > 1.2


def test_weights_then_validate_with_weights(files, capsys):
    out = files / "w.yaml"
    code, res, _ = _run(capsys, ["weights", "--model", str(files / "plant.yaml"), "--bag",
                                 str(files / "run1"), "--bag", str(files / "run2"),
                                 "--order", "1", "--out", str(out), "--json"])
    assert code == 0 and res["n_runs"] == 2 and res["order"] == 1
    assert not check_result("weights", res, ["mach", "altitude_m"])
    assert res["files"] == {"weights": str(out), "figures": []}
    assert 0.15 < max(res["w_delta_min"]) < 0.25
    for run in ("run1", "run2"):
        code, v, _ = _run(capsys, ["validate", "--model", str(files / "plant.yaml"), "--bag",
                                   str(files / run), "--weights", str(out), "--json"])
        assert code == 0 and v["invalidated"] is False
    code, v, _ = _run(capsys, ["validate", "--model", str(files / "plant.yaml"), "--bag",
                               str(files / "wrong"), "--weights", str(out), "--json"])
    assert v["invalidated"] is True


def test_user_errors_exit_2(files, capsys, tmp_path):
    code, _, err = _run(capsys, ["validate", "--model", str(files / "plant.yaml"), "--bag",
                                 str(tmp_path / "none"), "--json"])
    assert code == 2 and "does not exist" in err
    # unsteady Mach: ramp 0.55 -> 0.65
    t = 0.01 * np.arange(3000)
    sig = uniform_signals(t, mach=np.linspace(0.55, 0.65, t.size), altitude=np.full(t.size, 4572.0),
                          pitch_rate=np.zeros(t.size), elevator_cmd=np.zeros(t.size))
    write_bag(tmp_path / "ramp", sig)
    code, _, err = _run(capsys, ["validate", "--model", str(files / "plant.yaml"), "--bag",
                                 str(tmp_path / "ramp"), "--period", "10", "--json"])
    assert code == 2 and "not steady" in err and "mach" in err
    code, _, err = _run(capsys, ["validate", "--model", str(files / "plant.yaml"), "--bag",
                                 str(files / "run1"), "--topics", "pitch_rate=/nope", "--json"])
    assert code == 2 and "/nope" in err


def test_hypothesis_comes_from_the_files(files, capsys, tmp_path):
    """No bound, no validation (issue 15); bound, noise spec, excitation and operating point
    from the files; the JSON reports them."""
    code, _, err = _run(capsys, ["validate", "--model", str(files / "plant.yaml"), "--bag",
                                 str(files / "run1"), "--json"])
    assert code == 2 and "no uncertainty bound" in err and "elevator_eff" in err
    model = cases.f16_uncertain_model()
    hyp = {"noise_std": {"q": 2e-4}, "operating_point": {"mach": 0.6, "altitude": 4572.0},
           "operating_tolerance": {"mach": 0.01, "altitude": 30.0}}
    # frozen (no scheduling), one real block: the exact real test
    lft = model.close({"mach": 0.6, "altitude": cases.ALT0_M, "m_alpha": 0.0})
    path = write_lft(tmp_path / "m.yaml", lft, kind="plant", name="m",
                     bounds={"elevator_eff": 0.25}, validation=hyp)
    # the synthetic run with its excitation message: 60 lines, period 10 s from the bag
    rec = cases.synthetic_record({"elevator_eff": 0.2}, seed=4, n_periods=6)
    n = rec["t"].size
    sig = uniform_signals(rec["t"], mach=np.full(n, 0.6), altitude=np.full(n, cases.ALT0_M),
                          pitch_rate=rec["y"], elevator_cmd=rec["u"])
    exc = excitation.Excitation("/control/elevator_cmd", np.deg2rad(1.0), 0.0, 1e6,
                                tuple(0.1 * k for k in range(1, 61)), 10.0)
    write_bag(tmp_path / "bag", sig, excitation=(exc, 0.0))
    code, res, err = _run(capsys, ["validate", "--model", str(path), "--bag",
                                   str(tmp_path / "bag"), "--json"])
    assert code == 0, err
    assert res["excitation"]["source"] == "bag" and res["n_frequencies"] == 60
    assert res["delta_bound"] == {"elevator_eff": 0.25}
    assert res["noise_source"] == "spec" and len(res["noise_bound"]) == 60
    c = F.noise_coverage(60)
    assert res["noise_bound"][0] == pytest.approx(c * 2e-4 / np.sqrt(1000 * 5))
    assert res["structure"] == "structured" and res["method"] == "real-scalar-exact"
    assert res["invalidated"] is False and res["gamma_complex_relaxation_max"] <= res["gamma_max"]
    assert res["flight_condition"]["mach"]["point"] == 0.6
    assert res["flight_condition"]["altitude_m"]["point"] == cases.ALT0_M
    assert not check_result("validate", res, ["mach", "altitude_m"])
    # the model-free estimate instead of the spec: the same verdict, one bound for all models
    code, res2, _ = _run(capsys, ["validate", "--model", str(path), "--bag",
                                  str(tmp_path / "bag"), "--noise-source", "data", "--json"])
    assert code == 0 and res2["noise_source"] == "data" and res2["invalidated"] is False
    # a model frozen elsewhere: the flight is off its operating point
    off = dict(hyp, operating_point={"mach": 0.65, "altitude": 4572.0})
    write_lft(tmp_path / "off.yaml", lft, kind="plant", name="off",
              bounds={"elevator_eff": 0.25}, validation=off)
    code, _, err = _run(capsys, ["validate", "--model", str(tmp_path / "off.yaml"), "--bag",
                                 str(tmp_path / "bag"), "--json"])
    assert code == 2 and "operating point" in err and "0.65" in err
