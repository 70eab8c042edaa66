"""docs/weights_screen.md holds a row and the per-point figures of every bench/weights_screen.py case."""

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# loaded from its file: bench/ is no package
_spec = importlib.util.spec_from_file_location("weights_screen",
                                               ROOT / "bench" / "weights_screen.py")
weights_screen = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(weights_screen)


def test_every_case_has_its_row_and_its_points():
    text = (ROOT / "docs" / "weights_screen.md").read_text()
    rows = [line.split("|")[1].strip() for line in text.splitlines()
            if line.startswith("| ") and not line.startswith("| case")]
    labels = [case[0] for case in weights_screen.CASES]
    assert rows == labels
    for label in labels:
        points = next(line for line in text.splitlines() if line.startswith(f"* **{label}**"))
        assert points.count(" L") == 25, label
