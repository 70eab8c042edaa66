"""Every `lpv-design` command in README.md's shell blocks parses with today's options."""

import re
import shlex
from pathlib import Path

import pytest

from lpv_design.cli import build_parser

README = Path(__file__).resolve().parents[1] / "README.md"


def readme_commands():
    """``lpv-design ...`` lines of the ```sh blocks, continuations joined, comments dropped."""
    blocks = re.findall(r"```sh\n(.*?)```", README.read_text(), flags=re.S)
    out = []
    for block in blocks:
        for line in block.replace("\\\n", " ").splitlines():
            line = line.split(" #", 1)[0].strip()
            if line.startswith("lpv-design "):
                out.append(line)
    return out


def test_readme_has_commands():
    assert len(readme_commands()) >= 15


@pytest.mark.parametrize("line", readme_commands())
def test_readme_command_parses(line):
    words = shlex.split(line)[1:]
    # "[--quick]"-style optional groups: every alternative spelled out must parse
    words = [w.strip("[]") for w in words]
    build_parser().parse_args(words)
