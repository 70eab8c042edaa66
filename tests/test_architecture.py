"""The package layering of docs/architecture.md holds: `lint-imports` keeps every contract.

The contracts are in pyproject.toml (``[tool.importlinter]``). The second test runs the
same tool on a deliberately reversed layering of this tree and requires it to fail, so a
passing run means the contracts were really checked.
"""

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LINT = [sys.executable, "-c",
        "import sys; from importlinter.cli import lint_imports_command; "
        "sys.exit(lint_imports_command())"]


def _lint(*args):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}   # analyse this tree, not an installed copy
    return subprocess.run([*LINT, "--no-cache", *args], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=300)


def test_import_contracts_are_kept():
    res = _lint()
    assert res.returncode == 0, res.stdout[-4000:] + res.stderr[-2000:]
    assert "0 broken" in res.stdout and "BROKEN" not in res.stdout


def test_a_reversed_layering_is_reported_broken(tmp_path):
    cfg = tmp_path / "reversed.toml"
    cfg.write_text('[tool.importlinter]\nroot_packages = ["lpv_design", "sim_nodes"]\n\n'
                   '[[tool.importlinter.contracts]]\nname = "reversed"\ntype = "layers"\n'
                   'layers = ["lpv_design", "sim_nodes"]\n')
    res = _lint("--config", str(cfg))
    assert res.returncode != 0
    assert "reversed BROKEN" in res.stdout and "sim_nodes." in res.stdout
