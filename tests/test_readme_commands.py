"""Every `lpv-design` command in README.md's shell blocks parses with today's options, is RUN
(the long ones in the slow suite), and gives the figures README.md quotes next to it.

The quoted figures are read from README.md itself (regular expressions below), so the text
and the run cannot drift apart silently: a changed number fails here until the README says
what the code gives. ``demo --quick`` and the README's ``validate`` line run in
tests/test_demo.py (default suite), from a directory laid out as the README assumes.
"""

import json
import re
import shlex
import shutil
from pathlib import Path

import pytest

from lpv_design.cli import main
from lpv_design.commands.result_schema import check_result

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
TEXT = README.read_text()
F16 = ["mach", "altitude_m"]


def readme_commands():
    """``lpv-design ...`` lines of the ```sh blocks, continuations joined, comments dropped."""
    blocks = re.findall(r"```sh\n(.*?)```", TEXT, flags=re.S)
    out = []
    for block in blocks:
        for line in block.replace("\\\n", " ").splitlines():
            line = " ".join(line.split(" #", 1)[0].split())
            if line.startswith("lpv-design "):
                out.append(line)
    return out


def expand(line):
    """A README line with ``[--a] [--b X]`` optional groups -> every spelled-out alternative
    (none, each, all)."""
    groups = re.findall(r"\[([^\]]+)\]", line)
    base = " ".join(re.sub(r"\[[^\]]+\]", " ", line).split())
    if not groups:
        return [base]
    out = [base] + [f"{base} {g}" for g in groups]
    if len(groups) > 1:
        out.append(f"{base} {' '.join(groups)}")
    return out


def quoted(pattern):
    """The figures README.md quotes, as strings: the groups of ``pattern`` (whitespace-
    insensitive); fails when the README no longer says it."""
    m = re.search(pattern, " ".join(TEXT.split()))
    assert m, f"README.md no longer matches {pattern!r}"
    return m.groups()


def agrees(value, text):
    """``value`` rounds to the quoted ``text`` (its decimals, or its mantissa for 6e-14)."""
    if "e" in text.lower():
        mant = text.lower().split("e")[0]
        digits = len(mant.split(".")[1]) if "." in mant else 0
        return f"{value:.{digits}e}".replace("e-0", "e-").replace("e+0", "e+") == text
    dec = len(text.split(".")[1]) if "." in text else 0
    return abs(value - float(text)) <= 0.5 * 10 ** -dec + 1e-12


def test_agrees():
    assert agrees(3.2e-14, "3e-14") and not agrees(6.4e-14, "3e-14")
    assert agrees(0.3614, "0.361") and not agrees(0.3626, "0.361")
    assert agrees(24.99, "25") and not agrees(25.6, "25")


# ------------------------------------------------------------------ running the lines
def run(line, cwd, capsys, monkeypatch, status=0):
    """Run a README line in ``cwd``; its JSON object (or its text without --json)."""
    monkeypatch.chdir(cwd)
    words = shlex.split(line)[1:]
    rc = main(words)
    out = capsys.readouterr().out
    assert rc == status, out[-2000:]
    return json.loads(out) if "--json" in words else out


def _model_f16_paper(res, cwd):
    order, err = quoted(r"model f16-paper --out m\.yaml --json # paper polynomials as an LFT "
                        r"\(order (\d+), error ([\d.e-]+)\)")
    assert res["order"] == int(order) and agrees(res["max_eval_error"], err)
    assert not check_result("model", res) and (cwd / "m.yaml").exists()


def _inspect(text, cwd):
    assert "kind: model" in text and re.search(r"^order: 6$", text, flags=re.M)


def _trim(res, cwd):
    assert not check_result("trim", res) and res["residual_norm"] < 1e-10
    assert res["mach"] == 0.6 and res["altitude_m"] == 4572.0


def _simulate(res, cwd):
    seconds, rate = quoted(r"(\d+) s at (\d+) Hz in")
    assert not check_result("simulate", res)
    assert res["steps"] == int(seconds) * int(rate) and res["duration_s"] == float(seconds)
    assert res["q_peak_rad_s"] > 0                      # -1 deg elevator (trailing edge up): nose up


def _model_f16_nonlinear(res, cwd):
    median, = quoted(r"reproduces short-period eigenvalues to a median ([\d.]+) % off the grid")
    bound, = quoted(r"proven lower bound of ([\d.]+) %")
    assert agrees(100 * res["eig_median_rel_error_offgrid"], median)
    assert agrees(100 * res["eig_error_lower_bound_continuous"], bound)


def _model_hl20(res, cwd):
    grid, off = quoted(r"order-3 Mach fit eigenvalue error ([\d.e-]+) \(grid\) / ([\d.e-]+) "
                       r"\(off grid\)")
    assert res["fit_order"] == 3
    assert agrees(res["eig_max_rel_error"]["grid"], grid)
    assert agrees(res["eig_max_rel_error"]["off_grid"], off)


def _dkd_hl20(res, cwd):
    # robust HL-20 design: two iterations, the mixed-μ lower bound below the upper bound
    assert 1 <= len(res["mu_history"]) <= 2
    assert all(lo <= up * (1 + 1e-9) for lo, up in zip(res["mu_lower_history"],
                                                       res["mu_history"]))
    assert (cwd / "k_hl20.yaml").is_file()


def _synth(res, cwd):
    assert not check_result("synth", res) and res["status"] == "optimal"
    assert res["verified"]["passed"]


def _synth_rate_bounded(res, cwd):
    g_opt, g, cert, ratio = quoted(r"γ_opt is ([\d.]+), on the weights' own floor of 10; the "
                                   r"controller is built at ([\d.]+) and the shipped file is "
                                   r"certified at ([\d.]+), ([\d.]+) × that")
    assert not check_result("synth", res) and res["status"] == "certified"
    assert agrees(res["gamma_opt"], g_opt) and agrees(res["gamma"], g)
    assert agrees(res["certified"]["gamma"], cert)
    assert agrees(res["certified"]["ratio_to_gamma"], ratio)


def _screen(res, cwd):
    """The shipped weights' row of docs/weights_screen.md (generated by bench/weights_screen.py)."""
    row = next(line for line in (ROOT / "docs/weights_screen.md").read_text().splitlines()
               if line.startswith("| shipped |"))
    g, n1 = re.search(r"\| ([\d.]+) \(M [^|]*\| [\d.]+ \| (\d+) / ", row).groups()
    assert not check_result("screen", res, F16) and len(res["points"]) == 25
    assert agrees(res["gamma_max"], g) and res["level_counts"]["1"] == int(n1)


def _dkd_envelope(res, cwd):
    mu0, mu1 = quoted(r"measured μ ([\d.]+) → ([\d.]+) on the full envelope")
    order, = quoted(r"one (\d+)-state controller")
    assert not check_result("dkd", res) and res["robust_performance"]
    assert agrees(res["mu_history"][0], mu0) and agrees(min(res["mu_history"]), mu1)
    assert res["order"] == int(order)
    assert res["files"]["figures"] == ["figs/mu_iterations.png"]


def _dkd_mine(res, cwd):
    assert not check_result("dkd", res) and res["sources"]["problem"] == "my-aircraft"
    assert len(res["mu_history"]) <= 3


def _bank(res, cwd):
    mu, n1 = quoted(r"2 × 2 patches give μ ≤ ([\d.]+) and Level 1 at (\d+) of the 25 grid points")
    assert not check_result("bank", res, F16) and len(res["patches"]) == 4
    assert res["mu_peak"] <= float(mu) + 0.005
    levels = [h["level"] for p in res["patches"] for h in p["hq"]]
    assert len(levels) == 25 and levels.count(1) == int(n1)
    assert Path(res["files"]["bank"]) == Path("bank/bank.yaml")


def _reduce(res, cwd):
    order, mu = quoted(r"`--residualize-above 50 --method residualize` gives (\d+) states with "
                       r"μ ([\d.]+)")
    assert not check_result("reduce", res) and res["order"] == int(order)
    assert res["method"] == "residualize" and agrees(res["mu_peak_after"], mu)
    assert res["d_scalings_refitted"]


def _analyze(res, cwd):
    n1, n, c1, c = quoted(r"(\d+)/(\d+) Level 1 on the linear paper loops \((\d+)/(\d+) on the "
                          r"9 × 9 check grid\)")
    assert not check_result("analyze", res, F16) and len(res["hq"]) == int(n)
    assert res["level_counts"]["1"] == int(n1)
    assert res["check_grid"]["level_counts"]["1"] == int(c1) and len(res["check_grid"]["hq"]) == int(c)
    cert = res["certified_rate_bounded"]
    assert cert["scaled_plant"]                                   # on the recorded D-scaled plant
    g, g_grid, g_held = quoted(r"certified γ ([\d.]+)\*\* \(SDP on the 81 analysis points "
                               r"([\d.]+), ([\d.]+) at the 464 held-out points")
    first = cert["rounds"][0]
    assert agrees(cert["gamma"], g) and cert["gamma"] < 1.0
    assert agrees(first["gamma_sdp"], g_grid) and agrees(first["gamma_held_out"], g_held)
    assert cert["sim_gain_max"] <= cert["gamma"]
    assert (cwd / "figs" / "step_grid.png").exists()


def _montecarlo(res, cwd):
    assert not check_result("montecarlo", res, F16) and res["summary"]["n_runs"] == 200
    assert sum(res["summary"]["level_counts"].values()) == 200


def _weights(res, cwd):
    assert not check_result("weights", res, F16) and res["order"] == 1 and res["n_runs"] == 2


#: every README line -> (suite, check). "default" runs in the default suite; "slow" with -m slow;
#: "test_demo" is run by tests/test_demo.py (the demo's own directory)
RUNS = {
    "lpv-design model f16-paper --out m.yaml --json": ("default", _model_f16_paper),
    "lpv-design inspect m.yaml": ("default", _inspect),
    "lpv-design trim f16 --mach 0.6 --altitude-m 4572 --json": ("default", _trim),
    "lpv-design simulate f16 --duration 10 --elevator-step-deg -1 --json": ("default", _simulate),
    "lpv-design model f16-nonlinear --out m_nl.yaml --json": ("slow", _model_f16_nonlinear),
    "lpv-design model hl20 --fit-order 3 --out hl20.yaml --json": ("slow", _model_hl20),
    "lpv-design dkd --problem hl20-robust --iterations 2 --omega-points 37 --fit-order 0 "
    "--retry-damped --out k_hl20.yaml --json": ("slow", _dkd_hl20),
    "lpv-design synth --problem f16-paper --out k.yaml --json": ("slow", _synth),
    "lpv-design synth --problem f16-paper --rate-bounds mach=0.1,altitude=250 --rate-synthesis "
    "joint --design-grid 5 --basis-degree 2 --out k_rb.yaml --json": ("slow", _synth_rate_bounded),
    "lpv-design screen --problem f16-envelope --json": ("slow", _screen),
    "lpv-design dkd --problem f16-envelope --iterations 4 --fit-order 1 --no-certify --out k.yaml "
    "--figures figs --require-mu-below 1 --json": ("slow", _dkd_envelope),
    "lpv-design dkd --problem my_aircraft.yaml --iterations 3 --out k_mine.yaml --json":
        ("slow", _dkd_mine),
    "lpv-design bank --problem f16-paper --weights params/f16_weights_dkd.yaml --patches 2x2 "
    "--hq-tune --workers 2 --out bank --json": ("slow", _bank),
    "lpv-design reduce --controller k.yaml --order 7 --method residualize --residualize-above 50 "
    "--refit-scalings --out k7.yaml --json": ("slow", _reduce),
    "lpv-design analyze --controller k7.yaml --certify-refine 2 --figures figs --json":
        ("slow", _analyze),
    "lpv-design montecarlo --controller k7.yaml --runs 200 --seed 1 --workers 2 --json":
        ("slow", _montecarlo),
    "lpv-design validate --model build/demo/validation_model.yaml --bag build/demo/flight_bag "
    "--json": ("test_demo", None),
    "lpv-design weights --model plant.yaml --bag r1 --bag r2 --order 1 --out w.yaml --json":
        ("slow", _weights),
    "lpv-design demo": ("slow", None),
    "lpv-design demo --quick": ("test_demo", None),
    "lpv-design demo --problem hl20": ("slow", None),
    "lpv-design demo --quick --problem hl20": ("slow", None),
}


def lines():
    return [alt for line in readme_commands() for alt in expand(line)]


def test_readme_has_commands():
    assert len(readme_commands()) >= 15


def test_every_readme_command_is_run():
    assert sorted(set(lines())) == sorted(RUNS)


@pytest.mark.parametrize("line", lines())
def test_readme_command_parses(line):
    from lpv_design.commands.parser import build_parser

    build_parser().parse_args(shlex.split(line)[1:])


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    """The directory the README's commands run in (the repository's params/ visible)."""
    d = tmp_path_factory.mktemp("readme")
    (d / "params").symlink_to(ROOT / "params")
    return d


DEFAULT = [line for line, (suite, _) in RUNS.items() if suite == "default"]


def test_cheap_readme_commands_give_the_quoted_figures(work, capsys, monkeypatch):
    """Default suite: the cheap lines, in README order (inspect reads model's m.yaml)."""
    for line in DEFAULT:
        RUNS[line][1](run(line, work, capsys, monkeypatch), work)


def _my_aircraft(work):
    """The README's "my_aircraft.yaml": a user's own problem file (here the paper F-16 under
    another name, its weights path made absolute)."""
    text = (ROOT / "params/problems/f16-paper.yaml").read_text()
    text = text.replace("name: f16-paper", "name: my-aircraft").replace(
        "weights: ../f16_weights.yaml", f"weights: {ROOT / 'params/f16_weights.yaml'}")
    (work / "my_aircraft.yaml").write_text(text)


def _weights_inputs(work):
    """The README's plant.yaml and runs r1, r2 (simulated, as tests/test_validation_cli.py)."""
    from lpv_design.io import write_lft
    from lpv_design.problems import validation_cases as cases

    write_lft(work / "plant.yaml", cases.f16_uncertain_model(), kind="plant", name="f16")
    cases.write_run_bag(work / "r1", {"elevator_eff": 0.2}, seed=1)
    cases.write_run_bag(work / "r2", {"elevator_eff": 0.1}, seed=2)


SLOW = [line for line, (suite, check) in RUNS.items() if suite == "slow" and check]


@pytest.mark.slow
def test_long_readme_commands_give_the_quoted_figures(work, capsys, monkeypatch):
    """Slow suite (hours on 2 cores): the design lines in README order, each checked against
    the README's figures; reduce and analyze use the f16-envelope controller as the README's
    sequence does."""
    _my_aircraft(work)
    _weights_inputs(work)
    failed = []
    for line in DEFAULT + SLOW:          # every line runs; the failures are listed at the end
        try:
            RUNS[line][1](run(line, work, capsys, monkeypatch), work)
        except (AssertionError, json.JSONDecodeError, OSError) as exc:
            failed.append(f"{line}: {exc}")
    assert not failed, "\n".join(failed)


def _demo_figures(res, s):
    """The `make demo` figures README.md quotes, against the full demo's summary."""
    mus = quoted(r"D-K-D \(`f16-envelope` problem on that model: .*?`mu_iterations\.png`\): "
                 r"μ ([\d.]+) → ([\d.]+) \(")
    assert len(s["dkd"]["mu_history"]) == len(mus)
    assert all(agrees(v, q) for v, q in zip(s["dkd"]["mu_history"], mus))
    n0, n1, mu_r = quoted(r"reduces the controller (\d+) → (\d+) states \(μ ([\d.]+)\)")
    assert s["reduce"]["order_before"] == int(n0) and s["reduce"]["order"] == int(n1)
    assert agrees(s["reduce"]["mu_peak_after"], mu_r)
    n1, n_pts, c1, c = quoted(r"Level 1 at (\d+) of (\d+) grid points \(`step_grid\.png`; "
                              r"(\d+) of (\d+) on the 9 × 9 check grid\)")
    a = s["analyze"]
    assert a["level_counts"]["1"] == int(n1) and int(n_pts) == len(a["hq"])
    assert a["check_grid"]["level_counts"]["1"] == int(c1) and len(a["check_grid"]["hq"]) == int(c)
    t1, dq, dt = quoted(r"t1 ([\d.]+) s, Δq2/Δq1 ([\d.]+), Δt ([\d.]+) s → \*\*Level 1\*\*")
    f = s["flight"]
    assert agrees(f["t1_s"], t1) and agrees(f["dq2_dq1"], dq) and agrees(f["delta_t_s"], dt)
    assert f["level"] == 1
    g_max, = quoted(r"not invalidated, γ_max ([\d.]+);")
    assert not s["validation"]["invalidated"] and agrees(s["validation"]["gamma_max"], g_max)
    k1, k = quoted(r"\*\*Level 1 at (\d+) of (\d+)\*\* rated steps")
    e = s["envelope_flight"]
    assert e["level1_steps"] == int(k1) and e["rated_steps"] == int(k)
    assert [fl["level"] for fl in s["bank"]["flights"]] and s["bank"]["analyze"]["level_counts"]


@pytest.mark.slow
@pytest.mark.ros
def test_readme_full_demo_gives_the_quoted_figures(work, capsys, monkeypatch):
    """`lpv-design demo` (what `make demo` runs), its numbers against README.md's list."""
    res = run("lpv-design demo --json", work, capsys, monkeypatch)
    assert not check_result("demo", res)
    s = json.loads((work / "build/demo/summary.json").read_text())
    _demo_figures(res, s)


@pytest.mark.slow
@pytest.mark.parametrize("line", ["lpv-design demo --problem hl20",
                                  "lpv-design demo --quick --problem hl20"])
def test_readme_hl20_demo(line, tmp_path, capsys, monkeypatch):
    (tmp_path / "params").symlink_to(ROOT / "params")
    res = run(line + " --json", tmp_path, capsys, monkeypatch)
    assert not check_result("demo", res) and res["problem"] == "hl20"
    assert (tmp_path / "build/demo/report.html").exists()
    shutil.rmtree(tmp_path / "build")
