"""`lpv-design trim f16` and `lpv-design simulate f16`."""

import json

import pytest

from lpv_design.cli import main


def _run(capsys, argv):
    rc = main(argv)
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_trim_cli_json(capsys):
    rc, out, _ = _run(capsys, ["trim", "f16", "--mach", "0.6", "--altitude-m", "4572", "--json"])
    assert rc == 0
    d = json.loads(out)
    assert set(d) >= {"alpha_rad", "throttle", "elevator_rad", "residual_norm"}
    assert d["residual_norm"] < 1e-9 and 0 < d["throttle"] < 1 and d["elevator_rad"] < 0


def test_trim_cli_book_case(capsys):
    rc, out, _ = _run(capsys, ["trim", "f16", "--vt-mps", str(502 * 0.3048), "--altitude-m", "0",
                               "--xcg", "0.35", "--json"])
    assert rc == 0
    assert json.loads(out)["alpha_rad"] == pytest.approx(0.03691, abs=5e-6)


def test_trim_cli_failure_exit_2(capsys):
    rc, out, err = _run(capsys, ["trim", "f16", "--mach", "0.2", "--altitude-m", "12000", "--json"])
    assert rc == 2 and out == ""
    assert "no level-flight trim at M=0.2000" in err and "residual norm" in err
    assert len(err.strip().splitlines()) == 1


def test_simulate_cli(capsys):
    rc, out, _ = _run(capsys, ["simulate", "f16", "--duration", "10", "--elevator-step-deg", "-1",
                               "--json"])
    assert rc == 0
    d = json.loads(out)
    assert d["steps"] == 1000 and d["dt_s"] == 0.01
    assert d["q_peak_rad_s"] > 0.02          # trailing edge up -> nose up
    assert d["delta_alpha_final_rad"] > 0
    assert d["real_time_factor"] > 0 and d["cpu_time_s"] > 0
