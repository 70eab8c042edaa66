"""docs/dkd_results.md is what bench/dkd_results.py gives (its cases, and a fresh run)."""

import importlib.util
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# loaded from its file: bench/ is no package
_spec = importlib.util.spec_from_file_location("dkd_results", ROOT / "bench" / "dkd_results.py")
dkd_results = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(dkd_results)


def _rows():
    text = (ROOT / "docs" / "dkd_results.md").read_text()
    return [line for line in text.splitlines() if line.startswith("| ") and "`lpv-design dkd" in line]


def test_doc_rows_are_the_generator_cases():
    rows = _rows()
    quick = [f"{label}: `lpv-design dkd {' '.join(d)}`, reduce `{' '.join(r)}`"
             for label, d, r in dkd_results.QUICK]
    assert len(rows) >= len(quick)
    for q, row in zip(quick, rows):
        assert row.startswith(f"| {q} |"), (q, row)


@pytest.mark.slow
def test_half_envelope_row_matches_a_fresh_run(tmp_path):
    label, d, r = dkd_results.QUICK[1]
    got = dkd_results.run_case(label, d, r, tmp_path)
    row = next(x for x in _rows() if x.startswith(f"| {label}:"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    mu_doc = [float(v) for v in re.findall(r"[0-9.]+", cells[1])]
    assert [float(f"{m:.4g}") for m in got["mu_history"]] == mu_doc
    assert float(f"{got['mu_reduced']:.4g}") == float(cells[4])
    c = got["levels"]
    assert cells[5] == f"{c['1']} / {c['2']} / {c['3']}"
