"""docs/rate_sweep.md is what bench/rate_sweep.py gives (its cases, its figure, a fresh run)."""

import importlib.util
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# loaded from its file: bench/ is no package
_spec = importlib.util.spec_from_file_location("rate_sweep", ROOT / "bench" / "rate_sweep.py")
rate_sweep = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(rate_sweep)


def _rows(text):
    return [[c.strip() for c in line.strip("|").split("|")] for line in text.splitlines()
            if line.startswith("| ") and not line.startswith("| rate bound")]


def test_doc_rows_are_the_generator_cases_and_the_figure_exists():
    rows = _rows(rate_sweep.DOC.read_text())
    assert [r[0] for r in rows] == [rate_sweep._label(f) for f, _ in rate_sweep.cases()]
    assert rate_sweep.FIGURE.exists()
    assert "figures/rate_sweep.png" in rate_sweep.DOC.read_text()


def test_the_cases_scale_the_problem_rate_bounds():
    bounded = [opts for f, opts in rate_sweep.cases() if f is not None]
    assert [o[o.index("--rate-bounds") + 1] for o in bounded] == [
        "mach=0.01,altitude=25", "mach=0.1,altitude=250", "mach=1,altitude=2500"]
    fast, = [opts for f, opts in rate_sweep.cases() if f is None]
    assert "--rate-bounds" not in fast and "f16-paper" in fast


def test_writers_round_trip_a_table(tmp_path):
    rows = [{"factor": f, "mu_history": [2.0, 0.9 + i / 10], "mu": 0.9 + i / 10, "order": 10,
             "level1": 10 + i, "check_level1": 30 + i, "steady_error": 0.01, "dkd_s": 60.0}
            for i, f in enumerate((*rate_sweep.FACTORS, None))]
    doc = rate_sweep.write_doc(rows, tmp_path / "d.md")
    fig = rate_sweep.write_figure(rows, tmp_path / "f.png")
    parsed = _rows(Path(doc).read_text())
    assert [int(r[3]) for r in parsed] == [r["level1"] for r in rows]
    assert [r[5] for r in parsed] == ["1.00 %"] * len(rows)
    assert fig.stat().st_size > 1000


@pytest.mark.slow
def test_arbitrarily_fast_row_matches_a_fresh_run(tmp_path):
    factor, opts = rate_sweep.cases()[-1]
    got = rate_sweep.run_case(factor, opts, tmp_path, rate_sweep._dkd_results()._cli)
    row = next(r for r in _rows(rate_sweep.DOC.read_text()) if r[0] == "arbitrarily fast")
    assert [float(f"{m:.4g}") for m in got["mu_history"]] == \
        [float(v) for v in re.findall(r"[0-9.]+", row[1])]
    assert (got["level1"], got["check_level1"]) == (int(row[3]), int(row[4]))
