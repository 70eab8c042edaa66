"""Monte Carlo runs (lpv_design.synthesis.montecarlo, ``lpv-design montecarlo``): each run's
draw comes from (seed, run index) only, the perturbed loop equals an independent
python-control loop, the summary is the runs' worst values. (Serial vs a 2-worker cluster and
a killed worker: tests/test_sweep.py, slow.)"""

import json

import numpy as np
import pytest

from lpv_design.cli import main
from lpv_design.io import write_lft
from lpv_design.lft import Block
from lpv_design.problems import validation_cases as cases
from lpv_design.problems.f16_pitch import paper_coefficients
from lpv_design.synthesis.montecarlo import (ALLPASS_RAD_S, Draw, draw, fly, perturbed_actuator,
                                             summarize)
from lpv_design.units import FT
from test_analyze import pi_controller

ACT = ([20.2], [1.0, 20.2])
WU = ([2.0, 4.0], [1.0, 20.0])
BLOCKS = (Block.scheduling("mach", 0.6, 0.2), Block.scheduling("altitude", 4572.0, 3048.0, "m"))


def test_a_run_draws_from_its_seed_and_index_only():
    bounds = {"elevator_eff": 0.2, "m_alpha": 0.05}
    forward = [draw(7, i, BLOCKS, bounds) for i in range(50)]
    backward = [draw(7, i, BLOCKS, bounds) for i in reversed(range(50))][::-1]
    assert forward == backward
    assert draw(8, 3, BLOCKS, bounds) != forward[3] and forward[3] != forward[4]
    pts = np.array([[d.point["mach"], d.point["altitude"]] for d in forward])
    assert pts[:, 0].min() >= 0.4 and pts[:, 0].max() <= 0.8
    assert pts[:, 1].min() >= 1524.0 and pts[:, 1].max() <= 7620.0
    assert np.ptp(pts[:, 0]) > 0.3                                # spread over the envelope
    assert all(-1 <= d.input_gain <= 1 and ALLPASS_RAD_S[0] <= d.input_allpass_rad_s
               <= ALLPASS_RAD_S[1] for d in forward)
    assert all(abs(d.deltas[n]) <= b for d in forward for n, b in bounds.items())
    with pytest.raises(Exception, match="seed must be an integer >= 0, got seed=-1"):
        draw(-1, 0, BLOCKS)


def test_perturbed_actuator_is_act_times_one_plus_delta_wu():
    import control

    g, a = -0.7, 3.0
    num, den = perturbed_actuator(ACT, WU, g, a)
    delta = control.tf([-g, g * a], [1.0, a])
    ref = control.tf(*ACT) * (1 + delta * control.tf(*WU))
    for w in np.logspace(-2, 3, 12):
        s = 1j * w
        assert np.polyval(num, s) / np.polyval(den, s) == pytest.approx(complex(ref(s)), rel=1e-12)
        assert abs(complex(delta(s))) == pytest.approx(abs(g), rel=1e-12)   # |δ(jω)| = |g|
    assert len(num) < len(den)                                            # strictly proper


def _by_hand(mach, h_ft, d, kp=0.4, ki=2.0):
    """r -> q of the perturbed loop built independently with python-control from the paper
    polynomials: M_alpha + m_alpha * scale, elevator effectiveness (1 + elevator_eff)."""
    import control

    c = paper_coefficients(mach, h_ft)
    scale = abs(paper_coefficients(cases.MACH0, 15000.0)["M_alpha"])
    eff = 1.0 + d.deltas["elevator_eff"]
    G = control.ss([[c["Z_alpha"], 1.0], [c["M_alpha"] + d.deltas["m_alpha"] * scale, c["M_q"]]],
                   [[c["Z_de"] * eff], [c["M_de"] * eff]], [[0.0, 1.0]], [[0.0]])
    delta = control.tf([-d.input_gain, d.input_gain * d.input_allpass_rad_s],
                       [1.0, d.input_allpass_rad_s])
    plant = G * control.tf(*ACT) * (1 + delta * control.tf(*WU))
    L = control.tf([kp, ki], [1.0, 0.0]) * plant          # u = C(s) (q - r)
    return control.feedback(-L, 1)


def test_a_run_is_the_independent_perturbed_loop():
    import control

    d = Draw({"mach": 0.55, "altitude": 12000 * FT}, 0.8, 2.5,
             {"elevator_eff": -0.15, "m_alpha": 0.04})
    p = fly(cases.f16_uncertain_model(), ACT, WU, pi_controller(), d,
            lambda pt: 170.0, t_end=4.0, dt=0.01)
    ref = _by_hand(0.55, 12000.0, d)
    r = control.step_response(ref, T=p.t)
    assert p.stable and np.abs(p.q - np.squeeze(r.outputs)).max() <= 1e-7 * np.abs(p.q).max()
    assert p.assessment.metrics.q_ss == pytest.approx(float(control.dcgain(ref)), rel=1e-9)
    with pytest.raises(Exception, match=r"uncertainty values for \[\], the model has "
                                        r"uncertainty blocks \['elevator_eff', 'm_alpha'\]"):
        fly(cases.f16_uncertain_model(), ACT, WU, pi_controller(), Draw(d.point, 0.0, 1.0, {}),
            lambda pt: 170.0)


def _rec(run, level, t1, ratio, dt, err, stable=True):
    return {"run": run, "stable": stable, "level": level, "t1_s": t1, "dq2_dq1": ratio,
            "delta_t_s": dt, "steady_error": err}


def test_summary_is_the_worst_over_the_rated_runs():
    recs = [_rec(0, 1, 0.05, 0.1, 0.3, 0.01), _rec(1, 2, 0.15, 0.2, 0.1, -0.03),
            _rec(2, 3, 0.08, 0.7, 0.5, 0.0),
            _rec(3, None, None, None, None, None, stable=False)]
    s = summarize(recs)
    assert s["level_counts"] == {"1": 1, "2": 1, "3": 1, "none": 1} and not s["level1_all"]
    assert (s["unstable_runs"], s["unrated_runs"], s["n_runs"]) == (1, 0, 4)
    assert (s["t1_max_s"], s["dq2_dq1_max"], s["delta_t_min_s"], s["delta_t_max_s"],
            s["steady_error_max"]) == (0.15, 0.7, 0.1, 0.5, 0.03)
    assert s["worst_runs"] == {"t1_max_s": 1, "dq2_dq1_max": 2, "delta_t_min_s": 1,
                               "delta_t_max_s": 2, "steady_error_max": 1}
    none = summarize([recs[3]])
    assert none["t1_max_s"] is None and none["worst_runs"]["t1_max_s"] is None


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("mc")
    write_lft(d / "pi.yaml", pi_controller(), kind="controller", name="pi")
    write_lft(d / "unc.yaml", cases.f16_uncertain_model(), kind="model", name="f16_unc",
              bounds={"elevator_eff": 0.2, "m_alpha": 0.1})
    return d


def _mc(capsys, files, runs, *extra):
    argv = ["montecarlo", "--controller", str(files / "pi.yaml"), "--runs", str(runs),
            "--seed", "5", "--t-end", "3", "--dt", "0.01", *extra, "--json"]
    assert main(argv) == 0
    out, err = capsys.readouterr()
    assert "montecarlo" in err                                    # bar and notes on stderr
    return json.loads(out)


def test_cli_runs_and_summary(files, capsys):
    from lpv_design.commands.result_schema import check_result

    six = _mc(capsys, files, 6, "--model", str(files / "unc.yaml"))
    assert check_result("montecarlo", six, ["mach", "altitude_m"]) == []
    assert [r["run"] for r in six["runs"]] == list(range(6))
    assert six["sampling"]["uncertainty_bounds"] == {"elevator_eff": 0.2, "m_alpha": 0.1}
    for r in six["runs"]:
        d = draw(5, r["run"], BLOCKS, {"elevator_eff": 0.2, "m_alpha": 0.1})
        assert (r["mach"], r["altitude_m"], r["input_gain"], r["uncertainty"]) == (
            d.point["mach"], d.point["altitude"], d.input_gain, d.deltas)
    rated = [r for r in six["runs"] if r["level"] is not None]
    s = six["summary"]
    assert s["t1_max_s"] == max(r["t1_s"] for r in rated)
    assert s["level_counts"]["1"] == sum(r["level"] == 1 for r in six["runs"])
    assert [m["run"] for m in six["misses"]] == [r["run"] for r in six["runs"] if r["level"] != 1]
    # a run does not depend on how many runs the sweep has
    four = _mc(capsys, files, 4, "--model", str(files / "unc.yaml"))
    assert four["runs"] == six["runs"][:4]


def test_bad_options(files, capsys, tmp_path):
    from lpv_design.bank import write_bank

    base = ["montecarlo", "--controller", str(files / "pi.yaml")]
    assert main([*base, "--runs", "0"]) == 2
    assert "--runs=0 must be >= 1" in capsys.readouterr().err
    assert main([*base, "--seed", "-2"]) == 2
    assert "--seed=-2 must be >= 0" in capsys.readouterr().err
    bank = write_bank(tmp_path / "bank.yaml", [("p", files / "pi.yaml")])
    assert main(["montecarlo", "--controller", str(bank)]) == 2
    assert "a bank file; montecarlo flies one scheduled controller" in capsys.readouterr().err
