"""Generated documentation is current."""

from pathlib import Path

from lpv_design.cli_docs import cli_reference

ROOT = Path(__file__).resolve().parents[1]


def test_cli_reference_is_current(monkeypatch):
    monkeypatch.setenv("COLUMNS", "100")
    expected = cli_reference()
    path = ROOT / "docs" / "cli.md"
    assert path.read_text() == expected, (
        "docs/cli.md is stale: run `COLUMNS=100 python -m lpv_design.cli_docs docs/cli.md`")
