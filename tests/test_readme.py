"""The README's two commands are the newcomer's path; CI must run the same test command."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def readme_commands() -> list[str]:
    text = (ROOT / "README.md").read_text()
    return [block.strip() for block in re.findall(r"```bash\n(.*?)```", text, flags=re.S)]


def test_readme_opens_with_exactly_two_commands() -> None:
    commands = readme_commands()
    assert len(commands) == 2
    setup, test = commands
    assert setup.startswith("python3.11 -m venv .venv")
    assert "requirements-dev.txt" in setup
    assert "pytest" in test


def test_ci_runs_the_readme_test_command() -> None:
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    assert readme_commands()[1] in [line.strip() for line in ci]


def test_torch_is_pinned_only_in_constraints() -> None:
    constraints = (ROOT / "constraints.txt").read_text()
    assert "torch==2.13.0" in constraints
    for pyproject in ROOT.glob("packages/*/pyproject.toml"):
        text = pyproject.read_text()
        assert "torch==" not in text, pyproject
