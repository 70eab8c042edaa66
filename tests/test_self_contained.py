"""The repository is self-contained: no file cites design notes that are not in it.

The methods and conventions live in docs/method.md, docs/file_format.md and
docs/architecture.md; code and docs cite those sections. A citation of the team's
former planning notes (their names are built below so this file does not match
itself) or of a path outside the repository fails here.
"""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCANNED = ["lpv_design", "lpv_ros", "sim_nodes", "bench", "tests", "docs", "params", "ros",
           "README.md", "Makefile", "pyproject.toml"]
SUFFIXES = {".py", ".md", ".yaml", ".yml", ".toml", ".txt", ".xml", ""}
PATTERN = re.compile("|".join([r"\b" + "SP" "EC" + r"\b", "DES" "IGN" + r"\.md",
                               r"\.\./" + "shared", "/wo" "rk/", r"\bnotes/", "seeds" + "/"]))


def _files():
    for name in SCANNED:
        path = ROOT / name
        paths = [path] if path.is_file() else sorted(path.rglob("*"))
        for p in paths:
            if p.is_file() and p.suffix in SUFFIXES and "__pycache__" not in p.parts:
                yield p


def _hits():
    hits = {}
    for p in _files():
        try:
            text = p.read_text(encoding="utf-8")
        except UnicodeDecodeError:
            continue
        lines = [f"{i}: {line.strip()}" for i, line in enumerate(text.splitlines(), 1)
                 if PATTERN.search(line)]
        if lines:
            hits[p.relative_to(ROOT).as_posix()] = lines
    return hits


def test_pattern_catches_a_citation():
    assert PATTERN.search("conventions (" + "SP" "EC" + ".md §2)")
    assert PATTERN.search("see " + "DES" "IGN" + ".md")
    assert not PATTERN.search('normalization="spec" (docs/method.md §2)')


def test_no_citation_outside_the_repository():
    hits = _hits()
    assert not hits, ("cite docs/method.md, docs/file_format.md or docs/architecture.md "
                      f"instead: {hits}")


def test_cited_method_sections_exist():
    headings = set(re.findall(r"^## (§\w+)\.", (ROOT / "docs" / "method.md").read_text(),
                              re.M))
    cited = set()
    for p in _files():
        if p.suffix in {".py", ".md", ".yaml"}:
            cited |= set(re.findall(r"method\.md (§\w+)", p.read_text(encoding="utf-8")))
    assert cited and cited <= headings, f"cited {sorted(cited - headings)} missing in {headings}"
