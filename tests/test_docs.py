"""The docs describe the CLI that exists, and the README's commands are the ones the Makefile runs."""

import re
from pathlib import Path

import pytest

from datacur.cli import COMMANDS, cli

TOP = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_every_command_and_option_is_documented(name):
    page = TOP / "docs" / "commands" / f"{name}.md"
    assert page.is_file(), f"no docs page for `datacur {name}`"
    text = page.read_text()
    assert f"datacur {name}" in text
    command = cli.get_command(None, name)
    for param in command.params:
        for flag in param.opts + param.secondary_opts:
            if flag.startswith("-"):
                assert flag in text, f"{flag} of `datacur {name}` is not in {page.name}"


def test_readme_opens_with_the_two_commands():
    lines = [line for line in (TOP / "README.md").read_text().splitlines() if line.startswith("make ")]
    assert [line.split()[1] for line in lines[:2]] == ["demo", "test"]
    targets = re.findall(r"^([a-z]+):", (TOP / "Makefile").read_text(), flags=re.M)
    assert {"demo", "test", "install", "lint", "bench", "clean"} <= set(targets)


def test_readme_links_exist():
    for link in re.findall(r"\]\(([^)#]+)\)", (TOP / "README.md").read_text()):
        assert (TOP / link).exists(), f"README links to missing {link}"


def test_ci_runs_the_readme_test_command():
    assert "make test" in (TOP / ".ci" / "run").read_text()
