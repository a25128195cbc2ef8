"""The README's first lines are the two commands a new user runs, and CI runs the second."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_first_lines_are_the_two_commands() -> None:
    lines = [line for line in (ROOT / "README.md").read_text().splitlines() if line.strip()]
    start, test = lines[1].strip(), lines[2].strip()
    assert start.startswith("pip install . && openmocap-studio")
    assert "--headless --synthetic --duration 10 -o take.trc" in start
    assert test.startswith('pip install -e ".[test]" && python -m pytest')


def test_ci_runs_the_readme_test_command() -> None:
    script = (ROOT / ".ci" / "run").read_text()
    pattern = re.search(r"sed -n 's/\^    \\\((.*?)\\\)\$/", script)
    assert pattern is not None, "the CI script extracts a command from README.md"
    readme = (ROOT / "README.md").read_text()
    assert re.search(r"^    pip install -e .*pytest.*$", readme, re.MULTILINE)
