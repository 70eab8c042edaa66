"""The lpv-design CLI: JSON contract, human output, one-line errors with exit status 2."""

import json
import subprocess
import sys

import pytest

from lpv_design.cli import main


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "lpv_design.cli", *args], capture_output=True,
                          text=True, timeout=300)


def test_model_f16_paper_json(tmp_path, capsys):
    out = tmp_path / "m.yaml"
    assert main(["model", "f16-paper", "--out", str(out), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert {"kind", "states", "inputs", "outputs", "blocks", "order", "max_eval_error"} <= set(data)
    assert data["max_eval_error"] < 1e-10
    assert [(b["name"], b["size"]) for b in data["blocks"]] == [("mach", 3), ("altitude", 3)]
    assert out.exists()


def test_inspect_human_and_json(tmp_path, capsys):
    out = tmp_path / "m.yaml"
    main(["model", "f16-paper", "--out", str(out)])
    capsys.readouterr()
    assert main(["inspect", str(out)]) == 0
    text = capsys.readouterr().out
    assert "order: 6" in text and "mach" in text
    assert main(["inspect", str(out), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["kind"] == "model"


@pytest.mark.parametrize("args,pattern", [
    (["inspect", "/nonexistent/file.yaml"], "cannot read"),
    (["model", "no-such-model", "--out", "x.yaml"], "invalid choice"),
    (["model", "f16-paper"], "--out"),
    (["frobnicate"], "invalid choice"),
])
def test_errors_are_one_line_exit_2(args, pattern):
    proc = run_cli(*args)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert pattern in proc.stderr
    assert len(proc.stderr.strip().splitlines()) <= 2  # usage line + error line at most


def test_bad_file_is_one_line_error(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("format: lpv-lft/1\nkind: model\n")
    proc = run_cli("inspect", str(bad))
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert "field 'name': missing" in proc.stderr
    assert proc.stdout == ""
