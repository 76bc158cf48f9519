"""The repository stands alone: no file reaches outside it, and every docs link resolves inside it."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

TOP = Path(__file__).resolve().parents[1]
LINK = re.compile(r"\]\(([^)#\s]+)(?:#[^)]*)?\)")
# Built from pieces so that this file does not match itself.
OUTSIDE = re.compile(r"\.\./" + "shared|(?<![\\w.])/" + "work/")


def _tracked_files() -> list[Path]:
    try:
        listed = subprocess.run(
            ["git", "ls-files"], cwd=TOP, capture_output=True, text=True, check=True
        ).stdout
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    return [TOP / name for name in listed.splitlines() if (TOP / name).is_file()]


def test_no_file_refers_to_a_folder_outside_the_repository():
    offenders = []
    for path in _tracked_files():
        if path.suffix in {".parquet", ".gz", ".png", ".jpg"}:
            continue
        text = path.read_text(errors="replace")
        offenders += [f"{path.relative_to(TOP)}:{m.group(0)}" for m in OUTSIDE.finditer(text)]
    assert offenders == []


def test_every_relative_markdown_link_resolves_inside_the_repository():
    broken = []
    for path in [p for p in _tracked_files() if p.suffix == ".md"]:
        for target in LINK.findall(path.read_text()):
            if re.match(r"^[a-z]+:", target):  # http:, https:, mailto:
                continue
            resolved = (path.parent / target).resolve()
            if not resolved.exists() or TOP not in resolved.parents and resolved != TOP:
                broken.append(f"{path.relative_to(TOP)} -> {target}")
    assert broken == []
