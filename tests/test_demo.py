"""End-to-end in the default suite: `lpv-design demo --quick` from design to validated flight.

Both README lines run here verbatim (tests/test_readme_commands.py lists them): `lpv-design
demo --quick` in a fresh directory (products in its build/demo/), then the README's
`lpv-design validate --model build/demo/validation_model.yaml --bag build/demo/flight_bag`.
"""

import json
import shlex
import subprocess
import sys

import pytest

from lpv_design.commands.result_schema import check_result
from test_report import CHROMIUM, decoded_images

pytestmark = pytest.mark.ros


def _readme_line(prefix):
    """The README's ``lpv-design`` line starting with ``prefix`` (optional groups spelled out)."""
    from test_readme_commands import expand, readme_commands

    (line,) = [alt for ln in readme_commands() for alt in expand(ln) if alt == prefix or
               (alt.startswith(prefix) and "validate" in prefix)]
    return shlex.split(line)[1:]


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    cwd = tmp_path_factory.mktemp("demo")
    proc = subprocess.run([sys.executable, "-m", "lpv_design.cli",
                           *_readme_line("lpv-design demo --quick"), "--json"], cwd=cwd,
                          capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return cwd / "build" / "demo", json.loads(proc.stdout)


def test_demo_products_and_numbers(demo):
    out, res = demo
    for name in ("f16_nonlinear_model.yaml", "controller_dkd.yaml", "controller.yaml",
                 "closed_loop.json", "closed_loop.png", "validation.json", "report.html",
                 "mu_iterations.png", "step_grid.png", "summary.json"):
        assert (out / name).exists(), name
    assert (out / "flight_bag" / "metadata.yaml").exists()
    assert res["controller_order"] == 7
    assert len(res["mu_history"]) == 2 and res["mu_history"][1] < res["mu_history"][0]
    flight = json.loads((out / "closed_loop.json").read_text())
    assert flight["samples"] == 600 and flight["plant"] == "f16"
    assert flight["level"] == 1 and not flight["failed"], flight["failed"]
    assert abs(flight["steady_error"]) < 0.1 and flight["files"]["figures"]
    val = json.loads((out / "validation.json").read_text())
    assert not check_result("validate", val, ["mach", "altitude_m"])
    assert len(val["frequencies_rad_s"]) == len(val["gamma"]) > 10
    assert not check_result("demo", res)
    assert res["files"]["report"] == "build/demo/report.html"


def test_readme_validation_command_on_the_demo_bag(demo, tmp_path):
    """README: `lpv-design validate --model build/demo/validation_model.yaml --bag
    build/demo/flight_bag --json` on the demo's own recording, no other flag: the hypothesis (design weight W_u on the input
    uncertainty, operating point) is in the model file, the excitation in the bag. The
    design model passes; models with another control power or an extra delay do not."""
    from lpv_design.io import read_lft, write_lft
    from lpv_design.problems.validation_cases import with_input_change
    from sim_nodes.validation_flights import validate

    out, _ = demo
    proc = subprocess.run([sys.executable, "-m", "lpv_design.cli",
                           *_readme_line("lpv-design validate")], cwd=out.parent.parent,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    res = json.loads(proc.stdout)
    print(f"demo bag: gamma_max {res['gamma_max']:.4f} at {res['worst_frequency_rad_s']:.3g} rad/s")
    assert res["invalidated"] is False
    assert res["excitation"]["source"] == "bag" and res["n_frequencies"] == 25
    assert res["delta_bound"] == {"input_unc": {"num": [0.5, 2.0], "den": [1.0, 20.0]}}
    assert res["noise_source"] == "data" and len(res["noise_bound"]) == 25
    assert abs(res["flight_condition"]["mach"]["mean"] - 0.6) < 0.02
    mf = read_lft(out / "validation_model.yaml")
    for k, delay in ((10.0, 0), (3.0, 0), (1.5, 0), (0.5, 0), (-1.0, 0), (1.0, 5)):
        path = write_lft(tmp_path / f"w{k}_{delay}.yaml", with_input_change(mf.lft, k, delay),
                         kind="plant", name="wrong", bounds=mf.bounds, validation=mf.validation)
        wrong = validate(path, out / "flight_bag")
        print(f"effectiveness x {k}, delay {10 * delay} ms: gamma_max {wrong['gamma_max']:.3f}")
        assert wrong["invalidated"] is True, (k, delay, wrong["gamma_max"])


def test_demo_full_envelope_bank(demo):
    """The quick demo's 2x1 bank covers the full 5x5 grid with mu < 1 and flies over DDS."""
    out, res = demo
    bank = res["bank"]
    assert (out / "bank" / "bank.yaml").exists() and (out / "bank" / "step_grid.png").exists()
    assert bank["mu_peak"] < 1
    assert sum(bank["level_counts"].values()) == 25 and bank["level_counts"]["3"] == 0
    assert len(bank["flight_levels"]) == 3 and max(bank["flight_levels"]) <= 2
    summary = json.loads((out / "summary.json").read_text())
    patches = {f["patch"] for f in summary["bank"]["flights"]}
    assert patches == {"m0_h0", "m1_h0"}   # the flights exercise both patches


@pytest.mark.skipif(CHROMIUM is None, reason="Debian chromium not installed (.ci/run installs it)")
def test_demo_report_renders_with_all_images(demo):
    out, _ = demo
    html = (out / "report.html").read_text()
    n_img = html.count("<img ")
    assert n_img >= 8   # mu per iteration, HQ grid, closed loop, validation gamma, bank grid + 3 flights
    assert decoded_images(out / "report.html") == (n_img, n_img)


def test_demo_report_explains_its_numbers(demo):
    """Rendered report of the real demo: which μ each number is, the live validator as a
    table, the reason beside every non-Level-1 point, the steady-state error, the bank patch
    per point."""
    import html

    from lpv_design.report import miss_reason, mu_basis

    out, _ = demo
    text = (out / "report.html").read_text()
    s = json.loads((out / "summary.json").read_text())
    assert "Which μ is which" in text
    for stage in ("dkd", "reduce", "analyze"):
        assert html.escape(mu_basis(s[stage]["mu_evaluation"])) in text, stage
    assert "live validator (last /diagnostics verdict)" in text and "{&#x27;verdict" not in text
    assert "<td class=\"text\">verdict</td>" in text
    analyses = [s["analyze"]] + ([s["bank"]["analyze"]] if "bank" in s else [])
    for a in analyses:
        for m in a["misses"]:
            assert html.escape(miss_reason(m)) in text
    assert text.count("<th>steady error %</th>") == len(analyses)
    assert "Steady-state error of the pitch-rate step" in text
    if "bank" in s:
        assert "<th>patch</th>" in text


def test_rate_text_reads_the_dkd_rate_bounds():
    """The report's design sentence from a dkd result's ``rate_bounds`` (its JSON shape)."""
    from lpv_design.commands.demo import _rate_text

    rb = {"mach": {"per_s": 0.1, "units": "1/s", "normalised_per_s": 0.5},
          "altitude": {"per_s": 250.0, "units": "m/s", "normalised_per_s": 0.082}}
    assert _rate_text({"rate_bounds": rb}) == (", rate bounds |dmach/dt| <= 0.1 1/s, "
                                               "|daltitude/dt| <= 250 m/s")
    assert _rate_text({}) == ", parameters arbitrarily fast"


def test_certificate_text_gives_the_verdict_from_gamma():
    from lpv_design.commands.demo import _certificate_text

    c = {"gamma": 0.9237, "scaled_plant": True, "dense_grid_points": 87,
         "gamma_dense_grid": 0.923, "between_points": 458, "gamma_between": 0.9237,
         "rounds": [{}, {}, {}], "sim_gain_max": 0.5885}
    text = _certificate_text(c)
    assert "γ 0.9237 (certified" in text and "D-scaled plant" in text and "3 SDP(s)" in text
    assert "not certified (γ >= 1)" in _certificate_text({**c, "gamma": 1.0154})
    assert _certificate_text(None) == ""
