"""End to end: the exact commands of `make demo`, run in a temporary folder, and their outputs."""

import json
import re
import shlex
import subprocess
import sys
from pathlib import Path

import polars as pl
from conftest import check_manifest

TOP = Path(__file__).resolve().parents[1]


def demo_commands() -> list[str]:
    """The `datacur ...` lines of the Makefile's demo recipe."""
    makefile = (TOP / "Makefile").read_text()
    recipe = re.search(r"^demo:.*\n((?:\t.*\n)+)", makefile, flags=re.M).group(1)
    return [line.strip() for line in recipe.splitlines() if "$(BIN)/datacur " in line]


def test_make_demo_commands_produce_every_output(tmp_path):
    commands = demo_commands()
    assert [shlex.split(c)[1] for c in commands] == ["synth", "index", "filter", "weights", "report"]
    for command in commands:
        args = shlex.split(command.replace("$(DEMO)", str(tmp_path / "demo")))[1:]
        result = subprocess.run(
            [sys.executable, "-m", "datacur", *args], capture_output=True, text=True, cwd=tmp_path
        )
        assert result.returncode == 0, f"{command}\n{result.stdout}\n{result.stderr}"
        assert "Traceback" not in result.stderr

    demo = tmp_path / "demo"
    check_manifest(demo / "raw.parquet")
    check_manifest(demo / "filtered.parquet", "--filtered")
    raw = pl.read_parquet(demo / "raw.parquet")
    filtered = pl.read_parquet(demo / "filtered.parquet")
    assert (~raw["valid"]).sum() > 0  # the demo dataset has faults, and they are rows
    assert 0.2 < filtered.height / raw.height < 0.7
    assert set(filtered["keep_reason"]) == {"label_change", "random"}
    weights = json.loads((demo / "weights.json").read_text())
    assert weights["frames"] == filtered.height and len(weights["weights"]) == 8
    html = (demo / "report.html").read_text()
    # self-contained: the only script is the page's own inline table sorting, nothing is loaded
    assert "<script src" not in html and html.count("<script") == 1
    assert not re.search(r'(src|href)="https?://', html)
    assert html.count("<section") >= 7
