"""Figures quoted in docs/*.md are what the code gives today.

Each check finds a sentence of a doc by a regular expression whose groups are the quoted
numbers and compares every quoted number with the value computed here: they must agree to
the precision quoted (half a unit of the last digit written). A doc edited to another
number, or code that changes the figure, fails the check. Covered here: docs/handling.md,
f16_model.md, method.md, lft.md, problems.md, hl20.md (trims, fits, closure),
synthesis.md (the default and spec designs, one-parameter and old-weights γ, the bench's
load-independent figures: slow; the rate-bounded table against the README's checked
figures), mu.md (slow), rate_bounded_curve.md (slow, against its generator), bank.md
(against the generated docs/bank_results.md, and README.md's bank sentence), validation.md
(against the generated docs/validation_demo.md; the matrix and detection-power tables'
format and verdicts), nodes.md (parameter tables; the bench tables' rows and the figures the
text derives from them) and README.md's highlights. Elsewhere: README.md's command figures in
tests/test_readme_commands.py, docs/dkd_results.md in tests/test_dkd_results_doc.py, the
validation cases' γ in tests/test_validation_cases.py. The policy (checked, generated, or a
dated load-dependent measurement): docs/architecture.md "Numbers in README and docs".
"""

from __future__ import annotations

import functools
import re
from decimal import Decimal
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"


def quoted(doc, pattern):
    """The numbers (as written) captured by ``pattern`` in ``docs/<doc>``, whitespace-folded."""
    text = re.sub(r"\s+", " ", (DOCS / doc).read_text())
    m = re.search(pattern, text)
    assert m, f"docs/{doc}: no text matches {pattern!r} (reworded? update this check)"
    return m.groups()


def agrees(written, value):
    """``value`` rounds to ``written`` (half a unit of its last digit, e.g. 0.095 -> 5e-4)."""
    written = written.replace("−", "-")            # the docs' minus sign
    exp = Decimal(written).as_tuple().exponent
    return abs(float(written) - value) <= 0.5 * 10.0 ** exp * (1 + 1e-9)


def check(doc, pattern, values):
    got = quoted(doc, pattern)
    assert len(got) == len(values), (doc, got)
    bad = [(w, v) for w, v in zip(got, values) if not agrees(w, v)]
    assert not bad, f"docs/{doc}: quoted vs computed {bad} (pattern {pattern!r})"


def test_handling_reference_model_figures():
    """docs/handling.md: the paper's reference model 16/(s²+4s+16) at M 0.6 / 15000 ft."""
    from scipy import signal

    from lpv_design.handling import handling_qualities, true_airspeed_fps
    from lpv_design.units import FT

    t = np.arange(0.0, 10.0, 1e-3)
    _, q = signal.step(([16.0], [1.0, 4.0, 16.0]), T=t)
    a = handling_qualities(t, q, mach=0.6, altitude_m=15000 * FT)
    vt = true_airspeed_fps(0.6, 15000 * FT)
    assert a.level == 1
    check("handling.md", r"`16/\(s²\+4s\+16\)` gives t1 = ([\d.]+) s, Δq2/Δq1 = ([\d.]+), "
          r"Δt = ([\d.]+) s \(Level 1 at M 0\.6, 15000 ft: VT = (\d+) ft/s, Δt window "
          r"\[([\d.]+), ([\d.]+)\] s\)",
          [a.metrics.t1, a.metrics.dq2_dq1, a.metrics.dt, vt, 9.0 / vt, 500.0 / vt])


@pytest.mark.parametrize("doc, dt_unit", [("handling.md", ""), ("method.md", " s")])
def test_level_limit_tables(doc, dt_unit):
    """docs/handling.md and docs/method.md §4: the Level 1 / Level 2 limit table is
    lpv_design.handling.LIMITS."""
    from lpv_design.handling import LIMITS

    rows = {"t1 max": ("t1", r"([\d.]+) s \| ([\d.]+) s"),
            "Δq2/Δq1 max": ("dq2_dq1", r"([\d.]+) \| ([\d.]+)"),
            "Δt max": ("dt_max", rf"([\d.]+)/VT{dt_unit} \| ([\d.]+)/VT{dt_unit}"),
            "Δt min": ("dt_min", rf"([\d.]+)/VT{dt_unit} \| ([\d.]+)/VT{dt_unit}")}
    for label, (key, cells) in rows.items():
        _, l1, l2 = LIMITS[key]
        check(doc, re.escape(f"| {label} | ") + cells + r" \|", [l1, l2])


@pytest.mark.parametrize("written, value, ok", [("0.095", 0.0953, True), ("0.095", 0.0956, False),
                                                 ("634", 634.4, True), ("634", 635.0, False)])
def test_the_precision_rule_can_fail(written, value, ok):
    assert agrees(written, value) is ok


N = r"([-−]?[\d.]+)"


@pytest.mark.parametrize("xcg, label", [(0.30, "xcg 0.30: alpha, throttle, elevator"),
                                        (0.35, "xcg 0.35"), (0.38, "xcg 0.38")])
def test_f16_book_trims(xcg, label):
    """docs/f16_model.md: our trims of Table 3.6-3 (VT 502 ft/s, sea level)."""
    import math

    from lpv_design.models.f16 import F16Model
    from lpv_design.models.f16_trim import trim_level
    from lpv_design.units import FT

    tp = trim_level(F16Model(xcg), vt_mps=502 * FT, altitude_m=0.0)
    check("f16_model.md", re.escape(f"| Table 3.6-3, {label} | ") + rf"{N} rad, {N}, {N}° \(book",
          [tp.alpha_rad, tp.throttle, math.degrees(tp.elevator_rad)])


def test_f16_trim_command_line_and_short_period():
    """docs/f16_model.md: the `trim f16` example output and the short-period row."""
    from lpv_design.models.f16 import F16Model
    from lpv_design.models.f16_trim import short_period_at, trim_level
    from lpv_design.units import FT

    tp = trim_level(F16Model(0.30), mach=0.6, altitude_m=4572.0)
    check("f16_model.md", rf'\{{"alpha_rad": {N}, "throttle": {N}, "elevator_rad": {N},',
          [tp.alpha_rad, tp.throttle, tp.elevator_rad])
    _, sp = short_period_at(0.6, 15000 * FT, xcg=0.30)
    ev = np.linalg.eigvals([[sp.Z_alpha, sp.Z_q], [sp.M_alpha, sp.M_q]])
    ev = ev[np.argsort(-ev.imag)]
    check("f16_model.md", rf"M 0\.6 / 15000 ft, xcg 0\.30 \| Z_alpha {N}, M_alpha {N}, M_q {N}, "
          rf"Z_de {N}, M_de {N}, Z_q {N}; poles {N} ± {N}j",
          [sp.Z_alpha, sp.M_alpha, sp.M_q, sp.Z_de, sp.M_de, sp.Z_q, ev[0].real, ev[0].imag])
    _, sp35 = short_period_at(0.6, 15000 * FT, xcg=0.35)
    ev = np.sort(np.linalg.eigvals([[sp35.Z_alpha, sp35.Z_q], [sp35.M_alpha, sp35.M_q]]).real)
    check("f16_model.md", rf"same, xcg 0\.35 \| poles \+{N}, {N} \(statically", [ev[1], ev[0]])


# ------------------------------------------------------------------ docs/method.md §4
_SYMBOL = {"Zα": "Z_alpha", "Mα": "M_alpha", "Mq": "M_q", "Zδe": "Z_de", "Mδe": "M_de"}


def test_method_paper_polynomials():
    """docs/method.md §4: the five polynomials as printed are f16_pitch.PAPER_POLYNOMIALS."""
    from lpv_design.problems.f16_pitch import PAPER_POLYNOMIALS

    text = (DOCS / "method.md").read_text().replace("−", "-")
    powers = {"": (0, 0), "h": (0, 1), "M": (1, 0), "M h": (1, 1), "M²": (2, 0), "M² h": (2, 1)}
    for sym, name in _SYMBOL.items():
        m = re.search(rf"^{sym} += (.+)$", text, flags=re.M)
        assert m, f"docs/method.md: no polynomial line for {sym}"
        terms = re.findall(r"([+-]?) ?(\d\.\d+e[+-]\d+) ?((?:M²|M)?(?: ?h)?)", m.group(1))
        got = {powers[p.strip()]: float(s + v) for s, v, p in terms}
        assert got == PAPER_POLYNOMIALS[name], (sym, got)


def test_method_coefficients_and_poles_at_the_centre():
    from lpv_design.problems.f16_pitch import paper_coefficients

    c = paper_coefficients(0.6, 15000.0)
    ev = np.linalg.eigvals([[c["Z_alpha"], 1.0], [c["M_alpha"], c["M_q"]]])
    ev = ev[np.argsort(-ev.imag)]
    check("method.md", rf"At M = 0\.6, h = 15000 ft they give Zα ≈ {N}, Mα ≈ {N}, Mq ≈ {N}, "
          rf"Zδe ≈ {N}, Mδe ≈ {N} and short-period poles ≈ {N} ± {N}j",
          [c[n] for n in _SYMBOL.values()] + [ev[0].real, ev[0].imag])


def test_method_envelope_normalisation_and_rate_bounds():
    """docs/method.md §2b/§4: the envelope, its normalisation in metres, and the f16-envelope
    rate bounds in normalised units."""
    from lpv_design.problems.f16_pitch import scheduling_blocks
    from lpv_design.problems.problem_file import find_problem
    from lpv_design.units import FT

    mach, alt = scheduling_blocks()
    check("method.md", r"Design envelope M ∈ \[([\d.]+), ([\d.]+)\], h ∈ \[(\d+), (\d+)\] ft, "
          r"normalised `δM = \(M − ([\d.]+)\)/([\d.]+)`, `δh = \(h − (\d+) ft\)/(\d+) ft`",
          [mach.center - mach.half_range, mach.center + mach.half_range,
           (alt.center - alt.half_range) / FT, (alt.center + alt.half_range) / FT,
           mach.center, mach.half_range, alt.center / FT, alt.half_range / FT])
    check("method.md", r"\(center (\d+) m, half range (\d+) m\)", [alt.center, alt.half_range])
    rb = find_problem("f16-envelope").rate_bounds
    check("method.md", r"`\|Ṁ\| ≤ ([\d.]+) /s`, `\|ḣ\| ≤ (\d+) m/s`, i\.e\. `\|θ̇_M\| ≤ ([\d.]+) "
          r"/s` and `\|θ̇_h\| ≤ ([\d.]+) /s`",
          [rb["mach"], rb["altitude"], rb["mach"] / mach.half_range,
           rb["altitude"] / alt.half_range])


def test_method_weights():
    """docs/method.md §4: the weights quoted are params/f16_weights.yaml's."""
    from lpv_design.synthesis.pitch_rate_plant import load_weights

    w = load_weights(ROOT / "params" / "f16_weights.yaml")
    (num,), den = w.reference_model
    wn = np.sqrt(den[2])
    check("method.md", r"reference model `(\d+)/\(s² \+ (\d+)s \+ (\d+)\)` \(ζ = ([\d.]+), "
          r"ωn = (\d+) rad/s\); actuator `([\d.]+)/\(s \+ ([\d.]+)\)`",
          [num, den[1], den[2], den[1] / (2 * wn), wn, w.actuator[0][0], w.actuator[1][1]])
    check("method.md", r"sensor noise weight W_n \((\d+) % of the measurement\); elevator-rate "
          r"weight W_c \((\d+) deg/s maximum rate\)",
          [100 * w.noise_gain / w.command_gain, w.rate_limit_deg_s])


# ------------------------------------------------------------------ docs/lft.md
@functools.lru_cache(maxsize=1)
def paper_eval_error():
    """``max_eval_error`` of the paper LFT (2048 evaluations; docs/lft.md and README.md)."""
    from lpv_design.problems import f16_pitch

    return f16_pitch.max_eval_error(f16_pitch.paper_lpv_model())


def test_lft_paper_model_order_and_accuracy():
    """docs/lft.md: the paper model's realisation (blocks, naive order, error over 2048
    points) and the M² coefficients that make δM need 4 repetitions."""
    from lpv_design.problems import f16_pitch

    lft = f16_pitch.paper_lpv_model()
    sizes = {b.name: b.size for b in lft.scheduling_blocks}
    npts = 2 * len(f16_pitch.envelope_grid())
    check("lft.md", r"`lpv-design model f16-paper` gives δM × (\d) and δh × (\d) \(the naive "
          r"monomial-by-monomial realisation: (\d+)\); the LFT equals the polynomials to "
          r"([\d.e-]+) over (\d+) points",
          [sizes["mach"], sizes["altitude"], f16_pitch.naive_order(), paper_eval_error(), npts])
    check("lft.md", r"## The paper's F-16 model: order (\d), lower bound (\d)",
          [sum(sizes.values()), 5])
    coef = f16_pitch.normalised_coefficients(f16_pitch.PAPER_POLYNOMIALS)
    qdot = 1                                       # row of q̇ in [[A, B], [C, D]]
    m2, m2h = coef[(2, 0)][qdot], coef[(2, 1)][qdot]
    check("lft.md", rf"{N} : {N} vs {N} : {N}\)", [m2[0], m2[2], m2h[0], m2h[2]])


def test_lft_delta_h_rank_of_the_delta_m_minimal_realisation():
    """docs/lft.md: the δM-minimal realisation (left factoring: z1 = the two varying rows of
    the δM coefficient, z2 = the q̇ row of the δM² one) and the δh coefficient of the 5 × 3
    map from the inputs to [y; z1; z2] (y: the two varying rows)."""
    from lpv_design.problems import f16_pitch

    c = f16_pitch.normalised_coefficients(f16_pitch.PAPER_POLYNOMIALS)
    f1, f2 = c[(1, 0)][:2], c[(2, 0)][:2]
    r, = quoted("lft.md", r"needs `rank \[\[F1, F2\], \[F2, 0\]\] = (\d)` repetitions")
    assert np.linalg.matrix_rank(np.block([[f1, f2], [f2, np.zeros_like(f2)]])) == int(r)
    assert np.count_nonzero(np.abs(c[(2, 0)]).sum(axis=1)) == 1      # only the q̇ row has δM²
    h = np.vstack([c[(0, 1)][:2], c[(1, 1)][:2], c[(2, 1)][1:2]])
    sv = np.linalg.svd(h, compute_uv=False)
    check("lft.md", rf"whose δh coefficient has rank (\d) \(singular values {N}, {N}, {N}\)",
          [np.linalg.matrix_rank(h), *sv])


# ------------------------------------------------------------------ docs/problems.md
def test_problems_table_is_the_shipped_files():
    """docs/problems.md: weights, rate bounds and HL-20 options of the shipped problems, the
    hl20 generator's fit orders and its number of physical uncertainty blocks."""
    from lpv_design.models.hl20 import UNCERTAIN_PARAMETERS
    from lpv_design.problems.problem_file import find_problem, problem_names

    text = re.sub(r"\s+", " ", (DOCS / "problems.md").read_text())
    rows = {n: (w, b) for n, w, b in
            re.findall(r"\| `([\w-]+)` \| [^|]+ \| `([^`]+)` \| ([^|]+) \|", text)}
    assert sorted(rows) == problem_names()
    for name, (weights, bounds) in rows.items():
        p = find_problem(name)
        assert Path(p.weights_file) == ROOT / weights, name
        if p.rate_bounds is None:
            assert bounds.startswith("none"), name
        else:
            quoted_bounds = dict(re.findall(r"(\w+) ([\d.]+) ", bounds + " "))
            assert {k: float(v) for k, v in quoted_bounds.items()} == p.rate_bounds, name
    hl = find_problem("hl20-nominal")
    check("problems.md", r"HL-20 Mach fit of order (\d) \(generator `hl20`\)",
          [hl.generator_options["fit_order"]])
    assert hl.generator_options["uncertainty"] is False and \
        hl.generator_options["states"] == ["q", "alpha"]          # "nominal, states q and alpha"
    lo, hi = quoted("problems.md", r"`fit_order` \((\d)\.\.(\d), the order")
    from lpv_design.errors import ModelFileError
    from lpv_design.problems.problem_file import GENERATORS

    for bad in (int(lo) - 1, int(hi) + 1):          # refused before any fitting
        with pytest.raises(ModelFileError, match=rf"expected an integer {lo}\.\.{hi}, got {bad}"):
            GENERATORS["hl20"](fit_order=bad)
    words = {"eight": 8}
    n, = quoted("problems.md", r"`uncertainty` \(true keeps the (\w+) physical uncertainty")
    assert words[n] == len(UNCERTAIN_PARAMETERS)


# ------------------------------------------------------------------ docs/synthesis.md


def test_synthesis_rate_bounded_figures_are_the_checked_ones():
    """docs/synthesis.md's rate-bounded table quotes the README's figures (recomputed by the
    slow README test, tests/test_readme_commands.py) and the γ(ν) curve of the generated
    docs/rate_bounded_curve.md (bench/rate_curve.py)."""
    readme = re.sub(r"\s+", " ", (ROOT / "README.md").read_text())
    g_opt, g, cert, ratio = re.search(
        r"γ_opt is ([\d.]+), on the weights' own floor of 10; the controller is built at "
        r"([\d.]+) and the shipped file is certified at ([\d.]+), ([\d.]+) × that",
        readme).groups()
    vals = [float(v) for v in (g_opt, g, cert, ratio, g)]
    check("synthesis.md", r"\| γ_opt \(rate-bounded\) \| ([\d.]+) \| \| controller built at "
          r"\(δ = 0\.1\) \| ([\d.]+) \|", vals[:2])
    check("synthesis.md", r"/ \*\*([\d.]+)\*\* \(([\d.]+) × the claimed ([\d.]+)\)", vals[2:])
    curve = re.findall(r"^\| [\d.]+ \| [\d.]+ \| [\d.]+ \| ([\d.]+) \| [\d.]+ \|$",
                       (DOCS / "rate_bounded_curve.md").read_text(), flags=re.M)
    ag, = quoted("rate_bounded_curve.md", r"Apkarian–Gahinet γ_opt \(same plant\): ([\d.]+)\.")
    check("synthesis.md", r"× the bounds: ([\d.]+), ([\d.]+), ([\d.]+), ([\d.]+), ([\d.]+), "
          r"against the arbitrarily fast AG γ_opt ([\d.]+) on the same plant",
          [float(v) for v in curve] + [float(ag)])


def _cli(argv):
    """``lpv-design ARGV --json`` in this process: its result."""
    import contextlib
    import io
    import json

    from lpv_design.cli import main

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main([*argv, "--json"]) == 0
    return json.loads(out.getvalue())


def _synth(tmp, *options):
    path = tmp / f"k{len(list(tmp.iterdir()))}.yaml"
    return _cli(["synth", "--problem", "f16-paper", *options, "--out", str(path)]), path


@pytest.mark.slow
def test_synthesis_f16_paper_design(tmp_path):
    """docs/synthesis.md "Measured": `synth --problem f16-paper` (δ 0.1, 0.03, 0.2), its
    verification, the centre step response, and the spec normalisation (≈ 4 min)."""
    from lpv_design.io import read_lft
    from lpv_design.problems.f16_pitch import paper_lpv_model
    from lpv_design.synthesis.closed_loop_hq import frozen_closed_loop, step_response

    res, k = _synth(tmp_path)
    v = res["verified"]
    check("synthesis.md", r"δ = 0\.1, envelope normalisation\): γ_opt = ([\d.]+), γ = ([\d.]+); "
          r"verification passed: (\d+) grid points all stable, max frozen gain ([\d.]+), "
          r"analysis γ = ([\d.]+) \(certified at γ\(1\+1e-3\)\), switching simulation V "
          r"monotone, growth ≤ ([\d.]+); controller order (\d+), blocks mach (\d), altitude (\d);",
          [res["gamma_opt"], res["gamma"], v["grid_points"], v["max_frozen_gain"],
           v["analysis_gamma"], v["sim_max_growth"], res["order"], res["blocks"]["mach"],
           res["blocks"]["altitude"]])
    assert v["passed"] and v["all_stable"] and v["analysis_certified"] and v["sim_v_monotone"]
    assert v["sim_max_growth"] <= float(quoted("synthesis.md", r"growth ≤ ([\d.]+);")[0])
    check("synthesis.md", r"fastest frozen controller pole ([\d.]+e\d) rad/s",
          [res["fastest_controller_pole_rad_s"]])
    lo, hi = quoted("synthesis.md", r"cond\(X_cl\) ≈ 1e(\d)–1e(\d)")
    assert 10 ** int(lo) <= res["cond_xcl"] <= 10 ** int(hi)
    # the frozen loop at the centre (actuator of the weights the design used)
    K = read_lft(k).lft
    (A, B, C, D), _ = frozen_closed_loop(paper_lpv_model(), ([20.2], [1.0, 20.2]), K, 0.6, 4572.0)
    t, q = step_response(A, B, C, D, t_end=5.0, dt=0.001)
    _, ref = step_response(np.array([[0.0, 1.0], [-16.0, -4.0]]), np.array([[0.0], [16.0]]),
                           np.array([[1.0, 0.0]]), np.zeros((1, 1)), t_end=1.0, dt=0.001)
    check("synthesis.md", r"\(q\(1 s\) ≈ ([\d.]+), q\(5 s\) ≈ ([\d.]+), reference ([\d.]+) at 1 s\)",
          [q[1000], q[5000], ref[-1]])
    # larger δ lowers the fastest pole, the analysis γ stays
    runs = {0.1: res}
    for d in (0.03, 0.2):
        runs[d] = _synth(tmp_path, "--delta", str(d))[0]
    check("synthesis.md", r"Larger δ lowers the pole \(δ = 0\.03: ([\d.]+e\d), 0\.1: ([\d.]+e\d), "
          r"0\.2: ([\d.]+e\d) rad/s; the analysis γ stays ≈ ([\d.]+) while",
          [runs[d]["fastest_controller_pole_rad_s"] for d in (0.03, 0.1, 0.2)]
          + [runs[0.1]["verified"]["analysis_gamma"]])
    for d in (0.03, 0.2):
        assert runs[d]["verified"]["analysis_gamma"] == pytest.approx(
            runs[0.1]["verified"]["analysis_gamma"], rel=0.01)
    spec, kspec = _synth(tmp_path, "--normalization", "spec")
    s = spec["verified"]
    check("synthesis.md", r"gives γ_opt = ([\d.]+), γ = ([\d.]+) — the scaled gain is then only "
          r"guaranteed for ‖Θ‖ ≤ 1/γ ≈ ([\d.]+) — verified on that box \(max frozen gain "
          r"([\d.]+), analysis γ ([\d.]+)\)",
          [spec["gamma_opt"], spec["gamma"], 1 / spec["gamma"], s["max_frozen_gain"],
           s["analysis_gamma"]])
    # robust-performance μ on the 5 x 5 grid, 80 frequencies
    an, an_spec = (_cli(["analyze", "--controller", str(c), "--omega-points", "80",
                         "--check-grid", "0"]) for c in (k, kspec))
    unstable = sum(not p["stable"] for p in an_spec["hq"])
    check("synthesis.md", r"of the default controller peaks at \*\*([\d.]+)\*\*; the spec "
          r"controller, certified on ‖Θ‖ ≤ 1/γ only, is unstable at (\d+) of the (\d+) points "
          r"\(μ = ∞\)", [an["mu_peak"], unstable, len(an_spec["hq"])])
    assert an["stable_everywhere"] and an_spec["mu_peak"] == float("inf")


def _one_parameter_gammas(weights_file=None):
    """γ_opt (δ = 0.1, direct SDP) of the f16-paper plant scheduled on Mach only (altitude
    closed at its centre), on altitude only, on neither (frozen at the centre) and on both."""
    from lpv_design.problems.design_sources import sources_from_problem
    from lpv_design.synthesis.lpv_hinf import lpv_hinf
    from lpv_design.synthesis.plant import GeneralizedPlant

    plant = sources_from_problem("f16-paper", weights_file=weights_file).plant()
    out = {}
    for key, closed in (("mach", {"altitude"}), ("altitude", {"mach"}),
                        ("frozen", {"mach", "altitude"}), ("both", set())):
        lft = plant.lft.close({b.name: b.center for b in plant.scheduling_blocks
                               if b.name in closed}) if closed else plant.lft
        p = GeneralizedPlant(lft, plant.exogenous_inputs, plant.control_inputs,
                             plant.performance_outputs, plant.measured_outputs)
        out[key] = lpv_hinf(p.plant_data(), delta=0.1, method="sdp").gamma_opt
    return out


@pytest.mark.slow
def test_synthesis_scheduling_cost_and_the_old_weights(tmp_path):
    """docs/synthesis.md "Why the envelope γ is large" and the weak-Wp paragraph: γ_opt with one
    scheduling parameter, today's and the earlier weights (Wp (0.1 s + 0.2)/(s + 0.02)), the
    old weights' spec design and its frozen loops; the ‖Ω‖_F bound (≈ 5 min)."""
    from lpv_design.errors import SynthesisError
    from lpv_design.problems.design_sources import sources_from_problem
    from lpv_design.synthesis.lpv_hinf import lpv_hinf

    new = _one_parameter_gammas()
    text = (ROOT / "params" / "f16_weights.yaml").read_text()
    num, den = quoted("synthesis.md", r"weak Wp `\(([\d.]+) s \+ [\d.]+\)/\(s \+ ([\d.]+)\)`")
    old_file = tmp_path / "old_weights.yaml"
    old_file.write_text(re.sub(r"(?m)^performance_weight: .*$", "performance_weight: {num: "
                               "[0.1, 0.2], den: [1.0, 0.02]}", text))
    assert (num, den) == ("0.1", "0.02")
    old = _one_parameter_gammas(str(old_file))
    check("synthesis.md", r"the frozen LTI design reaches ([\d.]+) at the centre; scheduling on "
          r"Mach alone \(altitude frozen\) gives ([\d.]+), on altitude alone ([\d.]+), on both "
          r"([\d.]+) \(old weights: ([\d.]+) / ([\d.]+) / ([\d.]+)\)",
          [new["frozen"], new["mach"], new["altitude"], new["both"], old["mach"],
           old["altitude"], old["both"]])
    spec, kspec = _synth(tmp_path, "--weights", str(old_file), "--normalization", "spec")
    an = _cli(["analyze", "--controller", str(kspec), "--omega-points", "80", "--check-grid", "0"])
    unstable = sum(not p["stable"] for p in an["hq"])
    check("synthesis.md", r"gives envelope γ_opt ([\d.]+) and spec γ_opt ([\d.]+), and that spec "
          r"controller is unstable at (\d+) of the (\d+) points",
          [old["both"], spec["gamma_opt"], unstable, len(an["hq"])])
    assert an["mu_peak"] == float("inf")
    pd = sources_from_problem("f16-paper").plant().plant_data()
    lo, hi = quoted("synthesis.md", r"hard ‖Ω‖_F bound \(`omega_bound`\) of (\d+) or (\d+) is "
                    r"infeasible")
    for bound in (float(lo), float(hi)):
        with pytest.raises(SynthesisError, match="controller LMI infeasible"):
            lpv_hinf(pd, delta=0.1, method="sdp", omega_bound=bound)
    check("synthesis.md", r"the minimised ‖Ω‖_F without it is ([\d.]+e\d)",
          [lpv_hinf(pd, delta=0.1, method="sdp").omega_norm])


@pytest.mark.slow
def test_synthesis_bench_figures():
    """docs/synthesis.md and README.md: the load-independent figures of bench/synthesis.py
    (the reliability counts of ours vs slycot hinfsyn, the worst γ_opt error, slycot's centre γ,
    direct SDP vs bisection γ and solve counts); its timings are printed (≈ 3 min)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("bench_synthesis",
                                                  ROOT / "bench" / "synthesis.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    f16, lti = bench.f16_rows(), bench.lti_reliability_rows()
    for r in f16 + lti:
        print(f"{r['what']} | {r['ours']:.4g} | {r['baseline']:.4g} | {r['ratio']:.4g}")
    bad, worst = lti[0], lti[1]
    check("synthesis.md", r"returned γ\(1\+1e-3\) in \*\*(\d+)/20\*\* cases; slycot/python-control "
          r"`hinfsyn` in \*\*(\d+)/20\*\*", [bad["ours"], bad["baseline"]])
    check("synthesis.md", r"worst \|γ_opt/γ_Riccati − 1\| ours ([\d.e-]+)\.", [worst["ours"]])
    check("synthesis.md", r"own controller in (\d+)/20, ours in (\d+)/20 \(the counts",
          [bad["baseline"], bad["ours"]])
    readme = re.sub(r"\s+", " ", (ROOT / "README.md").read_text())
    m = re.search(r"violated its returned γ in (\d+) of 20 seeded random 4-state problems, ours "
                  r"in (\d+) of 20", readme)
    assert m and (int(m[1]), int(m[2])) == (bad["baseline"], bad["ours"]), m
    gam = float(re.search(r"slycot centre LTI gam ([\d.]+)", f16[1]["what"]).group(1))
    check("synthesis.md", r"slycot solves one LTI problem, γ = ([\d.]+),", [gam])
    n_sdp, n_bis = re.search(r"direct SDP \((\d+) solves\) vs bisection \((\d+) feasibility",
                             f16[2]["what"]).groups()
    check("synthesis.md", r"γ_opt by the direct SDP \((\d+) solves\) versus bisection \((\d+) "
          r"feasibility SDPs\): ([\d.]+) vs ([\d.]+) \(slow test\)",
          [int(n_sdp), int(n_bis), f16[3]["ours"], f16[3]["baseline"]])


# ------------------------------------------------------------------ docs/mu.md
@pytest.mark.slow
def test_mu_random_structures_agreement_and_gaps():
    """docs/mu.md: 200 random structures (tests/test_mu.py's generator, default_rng(11)): our
    bounds vs a direct ab13md call, and the lower-bound gaps (≈ 3 min: mixed lower bounds)."""
    from test_mu import ab13md_reference, cplx, dims, random_structure

    from lpv_design.synthesis.mu import mu_bounds

    rng = np.random.default_rng(11)
    rel, gap, complex_only = [], [], []
    for _ in range(200):
        blocks = random_structure(rng, square_only=False)
        M = cplx(rng, *dims(blocks))
        ref = ab13md_reference(M, blocks)
        if ref == 0:
            continue
        pt = mu_bounds(M, blocks)
        rel.append(abs(pt.upper - ref) / ref)
        gap.append((pt.upper - pt.lower) / pt.upper)
        complex_only.append(all(b[0] != "real_scalar" for b in blocks))
    rel, gap, co = np.array(rel), np.array(gap), np.array(complex_only)
    check("mu.md", r"`default_rng\(11\)` with the generator of tests/test_mu\.py, (\d+) with "
          r"μ > 0\): max relative difference ([\d.e-]+)\.", [rel.size, rel.max()])
    check("mu.md", r"over the same (\d+) structures: complex-only \((\d+)\) median ([\d.e-]+), "
          r"max ([\d.e-]+); mixed \((\d+)\) median ([\d.e-]+), 90th percentile ([\d.]+), max "
          r"([\d.]+)\.",
          [gap.size, co.sum(), np.median(gap[co]), gap[co].max(), (~co).sum(),
           np.median(gap[~co]), np.percentile(gap[~co], 90), gap[~co].max()])


@pytest.mark.slow
def test_mu_lmi_against_ab13md_on_20_structures():
    """docs/mu.md: the independent LMI bound vs ab13md on the 20 structures of default_rng(5)
    (tests/test_mu.py runs the first 10; ≈ 1 min)."""
    from test_mu import lmi_vs_ab13md

    rel, co = lmi_vs_ab13md(20)
    worse = rel[~co].max()
    within = int(np.sum(np.abs(rel) < 1e-3))
    check("mu.md", r"complex-only max \|rel\| ([\d.e-]+); mixed max ([\d.e-]+) worse, (\d+)/20 "
          r"within 1e-3; in the other one \(the (\d+)th\) the LMI is ([\d.e-]+) \*lower\*",
          [np.abs(rel[co]).max(), worse, within, np.argmin(rel) + 1, -rel.min()])
    assert within == 19 and rel.size == 20


@pytest.mark.slow
def test_mu_repeated_real_block_vs_split():
    """docs/mu.md: repeated real scalar (r=2) + 1x2 full block on 20 random matrices of
    default_rng(6): how much the full-D/G LMI lowers the bound against splitting the real
    block into 1x1 blocks (ab13md) (≈ 45 s)."""
    from test_mu import cplx

    from lpv_design.synthesis.mu import mu_bounds

    rng = np.random.default_rng(6)
    blocks = [("real_scalar", 2), ("complex_full", (1, 2))]
    split = [("real_scalar", 1), ("real_scalar", 1), ("complex_full", (1, 2))]
    gain = []
    for _ in range(20):
        M = cplx(rng, 4, 3)
        pt, ps = mu_bounds(M, blocks), mu_bounds(M, split)
        assert pt.method == "lmi" and ps.method == "ab13md"
        gain.append(100 * (1 - pt.upper / ps.upper))
    check("mu.md", r"20 random 4x3 matrices \(`default_rng\(6\)`.*?by median ([\d.]+) % "
          r"\(max ([\d.]+) %\)", [np.median(gain), max(gain)])


# ------------------------------------------------------------------ docs/validation.md
def test_validation_demo_flight_figures_are_the_generated_ones():
    """docs/validation.md "Why the design model fails": its tables and figures are those of
    docs/validation_demo.md (written by bench/demo_validation.py from a full demo's recording)."""
    import math

    gen = (DOCS / "validation_demo.md").read_text()
    doc = (DOCS / "validation.md").read_text()
    tables = [ln for ln in gen.splitlines() if ln.startswith(("| design model (", "| plant's own",
                                                              "| k |", "| γ_max |"))]
    assert len(tables) == 5
    missing = [ln for ln in tables if ln not in doc.splitlines()]
    assert not missing, f"docs/validation.md lacks the generated rows {missing}"
    g = re.sub(r"\s+", " ", gen)
    mach, alt = (float(v) for v in re.search(r"mean M ([\d.]+) / (\d+) m", g).groups())
    hyp, live = re.search(r"not invalidated, γ_max ([\d.]+) at [\d.]+ rad/s; live validator "
                          r"OK, γ_max ([\d.]+)\.", g).groups()
    frf = {}
    for label in ("design model vs linearisation", "linearisation at M 0.6 / 4572 m vs"):
        row = next(ln for ln in gen.splitlines() if ln.startswith(f"| {label}"))
        frf[label] = [tuple(float(x) for x in c) for c in
                      re.findall(r"([-+][\d.]+) % / ([-+][\d.]+)°", row)]
    freqs = [float(f) for f in next(ln for ln in gen.splitlines()
                                    if ln.startswith("| f, Hz |")).strip("|").split("|")[1:]]
    d = dict(zip(freqs, frf["design model vs linearisation"]))
    p = dict(zip(freqs, frf["linearisation at M 0.6 / 4572 m vs"]))
    check("validation.md", r"40 s, mean M ([\d.]+) / (\d+) m\)", [mach, alt])
    check("validation.md", rf"it has \+{N} % gain and \+{N}° phase at 0\.4 Hz \({N} % and "
          rf"\+{N}° at 0\.2 Hz; from 1 Hz up about \+(\d) % and < (\d)°\)",
          [*d[0.4], *d[0.2], 6, 1])
    assert all(abs(gain - 6) < 1 and abs(ph) < 1 for f, (gain, ph) in d.items() if f >= 1)
    check("validation.md", r"admits up to ±([\d.]+)° \(asin 0\.2\)",
          [math.degrees(math.asin(0.2))])
    gamma_point = re.search(r"\| plant's own linearisation \(7 states\) at M 0\.6 / 4572 m \| "
                            r"0\.1 \| \*\*([\d.]+)\*\*", gen).group(1)
    check("validation.md", r"the ([\d.]+) Mach / (\d+) m offset between the flight's mean and "
          r"the frozen point gives ([\d.]+) % / ([\d.]+)° at 0\.4 Hz, enough for γ ([\d.]+) with",
          [0.6 - mach, alt - 4572.0, *p[0.4], float(gamma_point)])
    check("validation.md", r"not invalidated, γ_max ([\d.]+)\*\* at 2\.51 rad/s; live validator "
          r"OK, γ ([\d.]+)\.", [float(hyp), float(live)])


def test_validation_matrix_table_is_the_generator_format():
    """docs/validation.md: the matrix table has the rows of validation_cases.MATRIX (labels,
    bounds, expectations) in the generator's format (sim_nodes.validation_flights.markdown),
    every verdict is the expected one, and the figures of the text below it; the flights'
    amplitude × length and the multisine's attitude offset."""
    from lpv_design.problems.validation_cases import MATRIX
    from sim_nodes.profiles import make_profile
    from sim_nodes.validation_flights import (FLIGHTS, FREQS, POWER_AMPLITUDE, POWER_LENGTHS,
                                              POWER_NOISE)

    text = (DOCS / "validation.md").read_text()
    head = ("| model | bound | expected | " + " | ".join(
        f"flight {f.id}: gamma_max (complex relax.)" for f in FLIGHTS) + " |")
    lines = text.splitlines()
    k = lines.index(head)
    rows = lines[k + 2:k + 2 + len(MATRIX)]
    cell = r"(\*\*)?([\d.]+)(\*\*)? \(([\d.]+)\)"
    ratio = []
    for row, ln in zip(MATRIX, rows):
        m = re.fullmatch(rf"\| {re.escape(row[1])} \| {row[5]:g} \| (not invalidated|invalidated)"
                         rf" \| {cell} \| {cell} \| {cell} \|", ln)
        assert m, (row, ln)
        assert (m[1] == "invalidated") == row[6], ln
        g = m.groups()[1:]
        for i in range(len(FLIGHTS)):
            bold, gam, _, gc = g[4 * i:4 * i + 4]
            assert (bold == "**") == row[6] == (float(gam) > 1), ln
            if row[0].startswith(("delay", "wsp")):
                ratio.append(float(gam) / float(gc))
    check("validation.md", r"their gain-and-phase errors are ([\d.]+)–([\d.]+)× further from the "
          r"real set", [min(ratio), max(ratio)])
    floor_over, floor_under = 100 * (1 / 0.9 - 1), 100 * (1 - 1 / 1.1)
    check("validation.md", r"the set itself reaches \+([\d.]+) % / −([\d.]+) % \(1/\(1 ∓ 0\.1\)\)",
          [floor_over, floor_under])
    head = ("| noise std, rad/s | bound | " + " | ".join(
        f"{L:g} s: over / under (true gamma)" for L in POWER_LENGTHS) + " |")
    k = lines.index(head)
    power = lines[k + 2:k + 2 + 2 * len(POWER_NOISE)]
    for i, ln in enumerate(power):
        noise, bound = POWER_NOISE[i // 2], (0.0, 0.1)[i % 2]
        m = re.fullmatch(rf"\| {noise:g} \| {bound:g} \| " + " \\| ".join(
            [r"(\d+) % / (\d+) % \(([\d.]+)\)"] * len(POWER_LENGTHS)) + r" \|", ln)
        assert m, ln
        v = [float(x) for x in m.groups()]
        assert all(g < 1 for g in v[2::3]), ln                  # the true model passes
        if bound:                                               # the set's own floors
            assert min(v[0::3]) >= round(floor_over) and min(v[1::3]) >= round(floor_under), ln
    p = make_profile("multisine", 1.0, 0.0, 1e6, FREQS)
    t = np.arange(0.0, 5.0, 1e-3)                   # one period
    attitude = np.cumsum([p(x) for x in t]) * 1e-3
    most = max([f.amplitude * f.duration_s for f in FLIGHTS]
               + [POWER_AMPLITUDE * max(POWER_LENGTHS)])
    check("validation.md", r"mean offset \(([\d.]+) rad per rad/s of amplitude for these (\d+) "
          r"lines\).*?keep amplitude × length ≤ ([\d.]+) rad",
          [attitude.mean(), len(FREQS), most])


@pytest.mark.slow
def test_mu_bench_system_mixed_sweep():
    """docs/mu.md: on bench/mu.py's system with the mixed structure (real 1x1 + 2x3 full), the
    largest relative gap of our sweep (at its μ peak) and warm- vs cold-started ab13md (≈ 20 s)."""
    import importlib.util

    from lpv_design.synthesis.mu import frequency_response, mu_sweep

    spec = importlib.util.spec_from_file_location("bench_mu", ROOT / "bench" / "mu.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    w = np.logspace(-2, 3, bench.NW)
    F = frequency_response(bench.representative_system(), w)
    res = mu_sweep(F, w, [("real_scalar", 1), ("complex_full", (2, 3))], warm_start=True,
                   lower=True)
    assert np.argmax(res.relative_gap) == np.argmax(res.upper)        # "at its μ peak"
    check("mu.md", r"\(up to (\d+) % on `bench/mu\.py`'s mixed structure",
          [100 * res.relative_gap.max()])
    cold, _ = bench._bare_ab13md(F, warm=False, itype0=1)
    warm, _ = bench._bare_ab13md(F, warm=True, itype0=1)
    check("mu.md", r"on `bench/mu\.py`'s mixed sweep by up to (\d+) % at one frequency",
          [100 * np.max(np.abs(warm - cold) / cold)])


# ------------------------------------------------------------------ docs/nodes.md
NODES = {"scheduler_node": ("lpv_ros.scheduler_node", "SchedulerNode"),
         "plant_node": ("sim_nodes.plant_node", "PlantNode"),
         "pilot_node": ("sim_nodes.pilot_node", "PilotNode"),
         "autopilot_node": ("sim_nodes.autopilot_node", "AutopilotNode")}


def parameter_table(node):
    """``[(names, default cell, range cell or None)]`` of the first parameter table under
    ``## NODE`` in docs/nodes.md."""
    text = (DOCS / "nodes.md").read_text()
    section = re.search(rf"^## {node} .*?\n(.*?)(?=^## )", text, flags=re.M | re.S).group(1)
    lines = [ln for ln in section.splitlines() if ln.startswith("| ")]
    header = [c.strip() for c in lines[0].strip("|").split(" | ")]
    out = []
    for ln in lines[2:]:
        cells = [c.strip() for c in re.split(r"(?<!\\)\|", ln.strip().strip("|"))]
        names = re.findall(r"`(\w+)`", cells[0])
        out.append((names, cells[1], cells[2] if header[2] == "range" else None))
    return out


def _cell_values(cell, n):
    """The default cell as ``n`` written values (None: not a literal, e.g. "see topics")."""
    cell = re.sub(r"\s*\([^)]*\)", "", cell).strip()        # "0.4363 (25°)" -> "0.4363"
    parts = [p.strip() for p in cell.split(", ")] if n > 1 else [cell]
    if len(parts) == 1 and n > 1:
        parts = parts * n                                    # one value for every name
    return parts if len(parts) == n else [None] * n


def _same(written, value):
    if written is None or written.startswith("see "):
        return True
    if value is None or isinstance(value, (list, tuple)):
        return written.strip("`") == ("[]" if not value else str(list(value)))
    if isinstance(value, bool):
        return written == str(value).lower()
    if isinstance(value, (int, float)):
        return agrees(written.replace("−", "-"), float(value))
    return written.strip("`") == ('""' if value == "" else value)


@pytest.mark.ros
def test_node_parameter_tables_are_the_declared_defaults_and_ranges():
    """docs/nodes.md: every default and range in the parameter tables of the scheduler, plant,
    pilot and autopilot nodes is what the node declares (a node built with its defaults)."""
    import importlib

    import rclpy
    from rclpy.context import Context

    ctx = Context()
    rclpy.init(context=ctx)
    try:
        for node_name, (module, cls) in NODES.items():
            node = getattr(importlib.import_module(module), cls)(context=ctx)
            try:
                rows = parameter_table(node_name)
                assert len(rows) >= 5, node_name
                bad = []
                for names, default, rng in rows:
                    for name, written in zip(names, _cell_values(default, len(names))):
                        value = node.get_parameter_or(name).value   # None: an empty array
                        if not _same(written, value):
                            bad.append(f"{name}: doc {written!r}, node {value!r}")
                        m = re.fullmatch(r"([-−\d.e]+)–([-−\d.e]+)", rng or "")
                        if m:
                            d = node.describe_parameters([name])[0]
                            r = d.floating_point_range or d.integer_range
                            got = (r[0].from_value, r[0].to_value) if r else None
                            if got is None or not all(agrees(w.replace("−", "-"), v)
                                                      for w, v in zip(m.groups(), got)):
                                bad.append(f"{name}: doc range {rng}, node {got}")
                assert not bad, f"docs/nodes.md, {node_name}: {bad}"
            finally:
                node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


def test_nodes_bank_step_cost_table_is_bench_output():
    """docs/nodes.md "Step cost": the rows of bench/bank.py's output (labels), each ratio
    ours / baseline within the rounding of the µs written (timings themselves are dated,
    not checked: docs/architecture.md "Numbers in README and docs")."""
    text = (DOCS / "nodes.md").read_text()
    sec = text[text.index("Step cost (`python bench/bank.py"):]
    rows = re.findall(r"^\| (.+?) \| (\d+) µs \| (\d+) µs \| ([\d.]+) \|$", sec, flags=re.M)[:6]
    labels = [r"bank step, one patch \([\d/]+ states\) vs single controller: median",
              r"bank step, one patch: p99", r"bank step in the overlap, standby warm-up: median",
              r"bank step in the overlap, warm_start=False: median",
              r"switching sample \(\d+ switches\): median", r"switching sample: max"]
    assert len(rows) == len(labels)
    for pat, (what, ours, base, ratio) in zip(labels, rows):
        assert re.fullmatch(pat, what), what
        o, b = float(ours), float(base)
        lo, hi = (o - 0.5) / (b + 0.5), (o + 0.5) / (b - 0.5)
        assert lo - 0.005 <= float(ratio) <= hi + 0.005, (what, ours, base, ratio)
    src = (ROOT / "bench" / "bank.py").read_text()
    for label in ("one patch: p99", "standby warm-up: median", "warm_start=False: median",
                  "switching sample: max"):
        assert label in src, label


def test_nodes_dds_table_and_the_text_about_it():
    """docs/nodes.md "Measured (`python bench/network_faults.py` ...)": the figures the text
    derives from the table are its cells (the table itself is a dated realtime measurement)."""
    text = re.sub(r"[ \t]+", " ", (DOCS / "nodes.md").read_text())
    rows = re.findall(r"^\| (\d+)(?: ± \d+ ms)? \| (\d+) % \| (\d+) \| ([\d.]+) ms \| ([\d.]+) ms "
                      r"\| ([\d.]+) % \|$", text, flags=re.M)
    assert len(rows) == 12
    t = {(int(d), int(p)): (float(med), float(miss)) for d, p, _, med, _, miss in rows}
    over = [med - 2 * d for (d, _), (med, _) in t.items()]
    check("nodes.md", r"median latency ≈ 2 × delay \+ ([\d.]+)–([\d.]+) ms", [min(over), max(over)])
    check("nodes.md", r"1 − \(1 − p\)² = ([\d.]+) / ([\d.]+) / (\d+) % for p = 1 / 5 / 20 %, "
          r"measured ([\d.]+) / ([\d.]+) / ([\d.]+) % at 0 ms",
          [100 * (1 - (1 - p) ** 2) for p in (0.01, 0.05, 0.2)]
          + [t[(0, p)][1] for p in (1, 5, 20)])
    check("nodes.md", r"best-effort readers \(an older sample after a newer one\): ([\d.]+)–"
          r"([\d.]+) % missed at 0 % loss", [t[(5, 0)][1], t[(20, 0)][1]])


def test_nodes_fast_path_table_and_readme():
    """docs/nodes.md "handling qualities of the flown loop" (bench/fast_path.py's rows) and what
    README.md says about it: the largest t1 / Δt changes, overall and for the D-K-D designs."""
    text = (DOCS / "nodes.md").read_text()
    sec = text[text.index("handling qualities of the flown loop**"):]
    rows = re.findall(r"^\| (.+?) \| [\d /]+ Hz \| [\d. /]+ % \| ([\d. /]+) % \| ([\d. /]+) % \|$",
                      sec, flags=re.M)[:3]
    assert len(rows) == 3
    worst = {name: max(float(v) for c in cells for v in c.split(" / ")) for name, *cells in rows}
    dkd = max(v for k, v in worst.items() if "demo" in k)
    readme = re.sub(r"\s+", " ", (ROOT / "README.md").read_text())
    m = re.search(r"within (\d+) % of the exact hold in the measured loops \(≤ ([\d.]+) % for the "
                  r"D-K-D designs", readme)
    assert m, "README.md: the fast-path sentence is reworded"
    assert max(worst.values()) <= float(m[1]) and agrees(m[2], dkd) and dkd <= float(m[2])


# ------------------------------------------------------------------ docs/hl20.md
def test_hl20_trim_table():
    """docs/hl20.md: the trims along the reference glide and their nominal poles."""
    from lpv_design.problems import hl20_longitudinal as P

    rows = re.findall(r"^\| (0\.\d\d) \| (.+) \|$", (DOCS / "hl20.md").read_text(), flags=re.M)
    assert len(rows) == 7
    for mach, rest in rows:
        tp = P.trim(float(mach))
        ev = P.sorted_poles(P.linearize_direct(tp.x, tp.u)[0])
        cells = rest.split(" | ")
        written = [cells[0], cells[1], cells[2], cells[3], cells[4],
                   *cells[5].split(" / ")]
        values = [tp.altitude, tp.x[2], np.rad2deg(tp.x[1]), np.rad2deg(tp.x[3]),
                  np.rad2deg(tp.u[0]), tp.surfaces_deg[1], tp.surfaces_deg[2]]
        poles = re.findall(r"(-[\d.]+)(?:±([\d.]+)j)?", cells[6])
        for re_, im in poles:
            written.append(re_)
            values.append(ev[0].real)
            if im:
                written.append(im)
                values.append(ev[0].imag)
                ev = ev[2:]
            else:
                ev = ev[1:]
        assert ev.size == 0, mach
        bad = [(w, v) for w, v in zip(written, values) if not agrees(w, v)]
        assert not bad, f"docs/hl20.md, Mach {mach}: quoted vs computed {bad}"


# ------------------------------------------------------------------ README.md highlights
def test_readme_highlights():
    """README.md "Measured highlights": the LFT figures (recomputed), the μ agreement (the
    figure docs/mu.md's slow check recomputes), the HL-20 closure (docs/hl20.md's) and the
    number of validation cases."""
    from lpv_design.problems import f16_pitch
    from lpv_design.problems import validation_cases as cases

    readme = re.sub(r"\s+", " ", (ROOT / "README.md").read_text())

    def said(pattern):
        m = re.search(pattern, readme)
        assert m, f"README.md: no text matches {pattern!r}"
        return m.groups()

    lft = f16_pitch.paper_lpv_model()
    err, npts, order, naive, bound = said(r"paper F-16 LFT equals the polynomials to ([\d.e-]+) "
                                          r"over (\d+) points; order (\d) vs (\d+) naive \(rank "
                                          r"bound (\d)")
    assert agrees(err, paper_eval_error()) and int(npts) == 2 * 32 * 32
    assert (int(order), int(naive), int(bound)) == (lft.order, f16_pitch.naive_order(), 5)
    ab, = said(r"agrees with SLICOT ab13md to ([\d.e-]+) on 200 random structures")
    mu_doc, = quoted("mu.md", r"μ > 0\): max relative difference ([\d.e-]+)\.")
    assert agrees(ab, float(mu_doc))
    closure, = said(r"LFT closure = perturbed linearisation to ([\d.e-]+);")
    hl, = quoted("hl20.md", r"max relative eigenvalue error ([\d.e-]+) \(acceptance")
    assert agrees(closure, float(hl))
    n, = said(r"(\d+) paper-style cases, each a test")
    assert int(n) == len(cases.CASES) + len(cases.NL_CASES)


# ------------------------------------------------------------------ docs/bank.md
def bank_results():
    """docs/bank_results.md (bench/bank_results.py) as ``{case label: {"summary": [cells],
    "patches": {name: [cells]}, "misses": [(mach, altitude_m, [criteria])]}}``."""
    text = (DOCS / "bank_results.md").read_text()
    out = {}
    for ln in text.splitlines():
        if ln.startswith("| ") and "`lpv-design bank " in ln:
            cells = [c.strip() for c in ln.strip("|").split(" | ")]
            out[cells[0]] = {"summary": cells, "patches": {}, "misses": []}
    for label, body in re.findall(r"^## (.+?)\n(.*?)(?=^## |\Z)", text, flags=re.M | re.S):
        for ln in body.splitlines():
            if re.match(r"\| m\d_h\d \|", ln):
                cells = [c.strip() for c in ln.strip("|").split(" | ")]
                out[label]["patches"][cells[0]] = cells
        miss = re.search(r"^analyze misses: (.*)\.$", body, flags=re.M).group(1)
        for m in re.finditer(r"M ([\d.]+) / (\d+) m: Level \d, ([^;]+)", miss):
            out[label]["misses"].append((float(m[1]), float(m[2]),
                                         re.findall(r"(\w+_s|dq2_dq1) [\d.]+ vs", m[3])))
    return out


def test_bank_results_doc_is_the_generator_format():
    """docs/bank_results.md has only bench/bank_results.py's cases, their commands, and one
    patch table per case with the patches of its split."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("bank_results", ROOT / "bench" /
                                                  "bank_results.py")
    gen = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(gen)
    res = bank_results()
    by_label = {v[0]: (k, v) for k, v in gen.CASES.items()}
    assert res and set(res) <= set(by_label)
    for label, r in res.items():
        _, (_, model, opts, nine) = by_label[label]
        cmd = " ".join([*(["--problem", "f16-paper"] if model == "paper" else
                          ["--model", "nl.yaml"]), *gen.W, *gen.COMMON, *opts])
        assert r["summary"][1] == f"`lpv-design bank {cmd}`", label
        nm, nh = (int(v) for v in opts[opts.index("--patches") + 1].split("x"))
        assert sorted(r["patches"]) == [f"m{i}_h{j}" for i in range(nm) for j in range(nh)]
        assert (r["summary"][5] != "–") == nine, label


def _floats(cell):
    return [float(v) for v in re.findall(r"\d+\.\d+", cell)]


def test_bank_untuned_figures_are_the_generated_ones():
    """docs/bank.md "Measured": the untuned 2x2 figures are docs/bank_results.md's, and the
    single-controller figure is docs/dkd_results.md's."""
    r = bank_results()["paper model, 2x2, untuned"]
    names = ("m0_h0", "m0_h1", "m1_h0", "m1_h1")
    mu = [float(r["patches"][n][6]) for n in names]
    gam = [float(r["patches"][n][3]) for n in names]
    assert all(r["patches"][n][4].endswith("→ 7 (" + r["patches"][n][4].split("(")[1])
               for n in names)
    peak, = _floats(r["summary"][3].split("(")[0])
    where = re.search(r"\((m\d_h\d), M ([\d.]+) / (\d+) m\)", r["summary"][3]).groups()
    levels = [int(v) for v in r["summary"][4].split(" / ")]
    text = re.sub(r"\s+", " ", (DOCS / "bank.md").read_text())
    m = re.search(r"\*\*Untuned 2x2, 7 states\*\* \(paper model\): patch μ ([\d.]+), ([\d.]+), "
                  r"([\d.]+), ([\d.]+) \(m0_h0, m0_h1, m1_h0, m1_h1\), every γ < 1 \(largest "
                  r"([\d.]+)\)\. On the full 5×5 grid \(`analyze`, each point with its selected "
                  r"patch\) the μ peak is ([\d.]+) \((m\d_h\d), M ([\d.]+) / (\d+) m\), Level 1 / 2 "
                  r"/ 3 = (\d+) / (\d+) / (\d+), all 25 frozen loops stable", text)
    assert m, "docs/bank.md: the untuned 2x2 sentence is reworded (update this check)"
    g = m.groups()
    assert all(agrees(w, v) for w, v in zip(g[:6], [*mu, max(gam), peak])), (g, mu, gam, peak)
    assert max(gam) < 1 and r["summary"][6] == "all"
    assert g[6] == where[0] and agrees(g[7], float(where[1])) and agrees(g[8], float(where[2]))
    assert [int(v) for v in g[9:12]] == levels
    t1 = {(M, h) for M, h, c in r["misses"] if "t1_s" in c}
    dt = {(M, h) for M, h, c in r["misses"] if "delta_t_s" in c}
    m = re.search(r"t1 over at M ([\d.]+) from (\d+) m up \(and at M ([\d.]+) / (\d+) m\) and Δt "
                  r"too long at h ≥ (\d+) m", text)
    assert m, "docs/bank.md: the untuned 2x2 misses are reworded"
    M0, h0, M1, h1, hdt = (float(v) for v in m.groups())
    assert t1 == {(M0, h) for h in (3048.0, 4572.0, 6096.0, 7620.0) if h >= h0} | {(M1, h1)}
    assert min(h for _, h in dt) == hdt and all(h >= hdt for _, h in dt)
    assert {c for *_, cs in r["misses"] for c in cs} <= {"t1_s", "delta_t_s"}
    single = re.search(r"team weights.*?\| [\d.]+ → [\d.]+ → ([\d.]+) \|",
                       (DOCS / "dkd_results.md").read_text()).group(1)
    check("bank.md", r"stalls far above μ 1 \(docs/dkd_results\.md: ([\d.]+) with",
          [float(single)])


#: bench/bank_results.py case label -> how docs/bank.md names the tuned bank
TUNED = {"paper model, 2x2, HQ-tuned (the README's command)": "Paper 2x2, tuned",
         "paper model, 3x3, HQ-tuned": "Paper 3x3, tuned",
         "paper model, 2x2, HQ-tuned at 7 and 8 states": "Paper 2x2, tuned at 7 and 8 states",
         "nonlinear-fit model, 2x2, HQ-tuned": "Nonlinear-fit 2x2, tuned",
         "nonlinear-fit model, 3x3, HQ-tuned": "Nonlinear-fit 3x3, tuned"}


def test_bank_tuned_figures_are_the_generated_ones():
    """docs/bank.md "HQ tuning, measured" and README.md's bank sentence: every tuned bank
    quoted is a case of docs/bank_results.md, with its Level counts, kept gains, patch μ,
    analyze μ and time; a tuned bank the README quotes is there too."""
    res = bank_results()
    text = re.sub(r"\s+", " ", (DOCS / "bank.md").read_text())
    quoted_banks = re.findall(r"\*\*((?:Paper|Nonlinear-fit) [^*]*tuned[^*]*)\*\*", text)
    assert set(quoted_banks) <= set(TUNED.values()), quoted_banks
    for label, title in TUNED.items():
        if title not in quoted_banks:
            continue
        assert label in res, f"docs/bank.md quotes {title!r}, docs/bank_results.md lacks it"
        r = res[label]
        m = re.search(re.escape(f"**{title}**") + r"[^:]*: 5×5 Level 1 / 2 / 3 = (\d+) / (\d+) / "
                      r"(\d+), 9×9 (\d+) / (\d+) / (\d+), all loops stable; kept g ([\d., ]+) "
                      r"\(([\w, ]+)\); patch μ at g·Wp ≤ ([\d.]+); analyze μ peak ([\d.]+) "
                      r"\(nominal Wp\); `bank` (\d+) s", text)
        assert m, f"docs/bank.md: no sentence for {title!r} in the checked format"
        g = m.groups()
        assert " / ".join(g[0:3]) == r["summary"][4] and " / ".join(g[3:6]) == r["summary"][5]
        assert r["summary"][6] == "all"
        names = g[7].split(", ")
        assert sorted(names) == sorted(r["patches"])
        assert [float(v) for v in g[6].split(", ")] == [float(r["patches"][n][5]) for n in names]
        assert agrees(g[8], float(r["summary"][2])) and agrees(g[9], _floats(r["summary"][3])[0])
        assert g[10] == r["summary"][7]
        assert float(r["summary"][2]) < 1
    tuned = [res[k] for k in TUNED if k in res]
    check("bank.md", r"The tuned μ is for g·Wp \(up to ([\d.]+) in docs/bank_results\.md\)",
          [max(float(r["summary"][2]) for r in tuned)])
    r33 = res["paper model, 3x3, HQ-tuned"]
    designs = sum(len(re.findall(r"g [\d.]+: ", c[7])) for c in r33["patches"].values())
    check("bank.md", r"the tuned paper 3x3 bank: (\d+) designs for (\d+) patches; `bank` (\d+) s",
          [designs, len(r33["patches"]), float(r33["summary"][7])])
    readme = re.sub(r"\s+", " ", (ROOT / "README.md").read_text())
    m = re.search(r"HQ-tuned with 7 states: 2 × 2 patches give μ ≤ ([\d.]+) and Level 1 at (\d+) "
                  r"of the 25 grid points(?:, 3 × 3 give μ ≤ ([\d.]+) and Level 1 at (\d+))?", readme)
    assert m, "README.md no longer states the tuned banks' μ and Level 1 counts"
    for (mu, n1), title in ((m.groups()[:2], "Paper 2x2, tuned"),
                            (m.groups()[2:], "Paper 3x3, tuned")):
        if mu is None:
            continue
        label = next(k for k, v in TUNED.items() if v == title)
        if label not in res and title == "Paper 2x2, tuned":
            continue          # the slow tests/test_readme_commands.py runs it (_bank)
        assert label in res, f"README.md quotes the {title} bank, docs/bank_results.md lacks it"
        assert agrees(mu, float(res[label]["summary"][2]))
        assert int(n1) == int(res[label]["summary"][4].split(" / ")[0])


def test_hl20_fit_table_and_closure():
    """docs/hl20.md: the order-2 and order-3 Mach fits (their ``model_report``) and the LFT
    closure check at the 11 grid/off-grid Mach numbers (≈ 3 s)."""
    from lpv_design.problems import hl20_longitudinal as P

    models = {k: P.fit_lpv(k) for k in (2, 3)}
    rep = {k: P.model_report(m) for k, m in models.items()}
    off = [m for m in P.MACH_OFF_GRID if min(P.MACH_GRID) < m < max(P.MACH_GRID)]
    for k, mdl in models.items():       # errors by mode: eigenvalues sorted by modulus
        by_mode = {}
        for where, machs in (("grid", P.MACH_GRID), ("off_grid", off)):
            rel = np.array([P.match_eigenvalues(r["eig_direct"], r["eig_lpv"])[2] for r in
                            P.eigen_errors(mdl.lft, machs, P.VALIDATION_DELTAS)])
            by_mode[where] = {"short period": rel[:, :2].max(), "phugoid": rel[:, 2:4].max(),
                              "height mode": rel[:, 4].max()}
        rep[k]["by_mode"] = by_mode
    text = re.sub(r"\s+", " ", (DOCS / "hl20.md").read_text())

    def row(label, key, *fmt):
        m = re.search(re.escape(f"| {label} | ") + r"(.+?) \| (.+?) \|", text)
        assert m, f"docs/hl20.md: no row {label!r}"
        for k, cell in zip((2, 3), m.groups()):
            written = re.findall(r"[\d.]+(?:e-\d+)?", cell)
            values = key(rep[k])
            assert len(written) == len(values) and all(agrees(w, v) for w, v in
                                                       zip(written, values)), (label, k, cell, values)

    row("Mach repetitions, entry-by-entry realisation", lambda r: [r["mach_repetitions_entrywise"]])
    row("Mach repetitions, monomial-by-monomial (`sum k rank C_k`)",
        lambda r: [r["mach_repetitions_unreduced"]])
    row("**Mach repetitions after factoring + reduction** (paper: 20 / 30)",
        lambda r: [r["mach_repetitions"]])
    row("Delta channels before → after reduction",
        lambda r: [r["delta_channels_unreduced"], r["delta_channels"]])
    row("LFT order (Mach + Delta)", lambda r: [r["mach_repetitions"] + r["delta_channels"]])
    row("max abs. fit residual of a matrix entry", lambda r: [r["fit_max_abs_residual"]])
    row("eig. max rel. error, grid Mach, Delta ∈ {0, ±20 %}",
        lambda r: [r["eig_max_rel_error"]["grid"]])
    row("eig. max rel. error, off-grid Mach 0.325/0.425/0.525/0.575",
        lambda r: [r["eig_max_rel_error"]["off_grid"]])
    row("same, by mode (grid / off-grid): short period",
        lambda r: [r["by_mode"]["grid"]["short period"], r["by_mode"]["off_grid"]["short period"]])
    for mode in ("phugoid", "height mode"):
        row(mode, lambda r, mode=mode: [r["by_mode"]["grid"][mode], r["by_mode"]["off_grid"][mode]])
    row("eig. error vs **re-trimmed** perturbed plant (fit + trim shift), grid / off",
        lambda r: [r["eig_max_rel_error_retrimmed"]["grid"],
                   r["eig_max_rel_error_retrimmed"]["off_grid"]])
    row("max cond(I - D_blk Delta) over the vertices of all blocks",
        lambda r: [r["well_posed_max_cond_vertices"]])
    closure = max(r["max_rel_error"] for m in P.MACH_GRID + P.MACH_OFF_GRID
                  for r in P.closure_check(m, random_directions=4))
    check("hl20.md", r"at all (\d+) grid/off-grid Mach numbers, Delta = ±0\.2, ±0\.4 \(all "
          r"parameters\) and (\d) random directions each: max relative eigenvalue error "
          r"([\d.e-]+) \(acceptance",
          [len(P.MACH_GRID + P.MACH_OFF_GRID), 4, closure])


# ------------------------------------------------------------------ docs/rate_bounded_curve.md
@pytest.mark.slow
def test_rate_bounded_curve_is_current():
    """docs/rate_bounded_curve.md (written by bench/rate_curve.py): its γ values are what the
    generator computes today (≈ 6 min)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("rate_curve", ROOT / "bench" / "rate_curve.py")
    rate_curve = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(rate_curve)
    m = rate_curve.measure()
    gammas = re.findall(r"^\| [\d.]+ \| [\d.]+ \| [\d.]+ \| ([\d.]+) \| [\d.]+ \|$",
                        (DOCS / "rate_bounded_curve.md").read_text(), flags=re.M)
    assert len(gammas) == len(m["curve"])
    assert all(agrees(w, g) for w, (_, g, _) in zip(gammas, m["curve"])), (gammas, m["curve"])
    check("rate_bounded_curve.md", r"\(5 x 5 grid\): ([\d.]+)\. Arbitrarily fast Apkarian–Gahinet "
          r"γ_opt \(same plant\): ([\d.]+)\.", [m["frozen_max"], m["ag"]])


@pytest.mark.slow
def test_synthesis_lti_agreement_figures():
    """docs/synthesis.md "Measured": the 11 LTI problems of tests/test_synthesis.py (γ_opt vs
    the Riccati γ-bisection, achieved norm / returned γ at δ = 0.03) and the textbook values."""
    from test_synthesis import (LTI_CASES, achieved_norm, random_lti, textbook_mixed_sensitivity,
                                to_plant)

    from lpv_design.synthesis.lpv_hinf import lpv_hinf
    from lpv_design.synthesis.riccati import riccati_gamma_opt

    rel, ratio = [], []
    for kind, seed in LTI_CASES:
        mats = textbook_mixed_sensitivity() if kind == "textbook" else random_lti(seed)
        g_ric = riccati_gamma_opt(*mats)
        pd = to_plant(*mats)
        res = lpv_hinf(pd, delta=0.03)
        rel.append(abs(res.gamma_opt / g_ric - 1))
        ratio.append(achieved_norm(pd, res)[0] / res.gamma)
        if kind == "textbook":
            textbook = (g_ric, res.gamma_opt)
    check("synthesis.md", r"\(tests/test_synthesis\.py, (\d+) problems: .*?Riccati γ_opt ([\d.]+), "
          r"and (\d+) seeded random", [len(LTI_CASES), textbook[0], len(LTI_CASES) - 1])
    check("synthesis.md", r"\|γ_opt/γ_Riccati − 1\| ≤ ([\d.e-]+) on every one \(1 % required; "
          r"textbook ([\d.]+) vs ([\d.]+)\); achieved closed-loop norm / returned γ between "
          r"([\d.]+) and ([\d.]+)",
          [max(rel), textbook[1], textbook[0], min(ratio), max(ratio)])
    # "Algorithm and numerics" 1.: the contragredient re-solve on the textbook problem
    from lpv_design.synthesis.lpv_hinf import balance_states, minimize_gamma

    hist = minimize_gamma(balance_states(to_plant(*textbook_mixed_sensitivity()))[0],
                          method="sdp").history
    check("synthesis.md", r"this takes γ from ([\d.]+) to ([\d.]+), Riccati: ([\d.]+)\)",
          [hist[0][0], hist[1][0], textbook[0]])
