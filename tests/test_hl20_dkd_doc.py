"""docs/hl20.md quotes the generated HL-20 D-K-D results (docs/hl20_dkd_results.md) exactly."""

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _rows(text, first_header):
    lines = text.splitlines()
    i = next(k for k, line in enumerate(lines) if line.startswith(first_header))
    out = {}
    for line in lines[i + 2:]:
        if not line.startswith("|"):
            break
        cells = [c.strip() for c in line.strip("|").split("|")]
        out[cells[0]] = cells
    return out


def test_hl20_doc_table_is_the_generated_one():
    gen = _rows((ROOT / "docs" / "hl20_dkd_results.md").read_text(), "| Mach fit order")
    doc = _rows((ROOT / "docs" / "hl20.md").read_text(), "| Mach fit order")
    assert gen, "no generated rows"
    for order, g in gen.items():
        d = doc[order]
        # generated: order, Mach reps, Δ channels, plant states, μ history, best μ/lower, γ,
        # controller states, time, levels, t1, dq2/dq1, steady error
        assert d[1:5] == g[1:5]
        assert d[5] == g[5] and d[6] == g[6]
        assert d[7] == f"{g[8]} s" and d[8] == g[9] and d[9] == g[12]
    for order in {"2", "3", "4", "5"} - set(gen):
        assert doc[order][4] == "not measured"
