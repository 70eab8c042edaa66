"""`lpv-design validate` / `weights` end to end on bags written from simulated runs."""

import json

import numpy as np
import pytest

from lpv_design import cli
from lpv_design.io import write_lft
from lpv_design.validation import cases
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
                                 "--plot", str(files / "g.png")])
    assert code == 0
    assert set(["invalidated", "gamma_max", "frequencies", "gamma", "method",
                "solve_time_s"]) <= set(res)
    assert res["invalidated"] is False and res["gamma_max"] < 1
    assert len(res["frequencies"]) == 60 == len(res["gamma"])
    assert abs(res["schedule"]["mach"] - 0.6) < 1e-3 and res["period_s"] == pytest.approx(10.0)
    assert (files / "g.png").stat().st_size > 1000
    code, res, _ = _run(capsys, ["validate", "--model", str(files / "plant.yaml"), "--bag",
                                 str(files / "wrong"), "--delta-bound", "0.3", "--json"])
    assert code == 0 and res["invalidated"] is True and res["gamma_max"] > 1.2


def test_weights_then_validate_with_weights(files, capsys):
    out = files / "w.yaml"
    code, res, _ = _run(capsys, ["weights", "--model", str(files / "plant.yaml"), "--bag",
                                 str(files / "run1"), "--bag", str(files / "run2"),
                                 "--order", "1", "--out", str(out), "--json"])
    assert code == 0 and res["n_runs"] == 2 and res["order"] == 1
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
