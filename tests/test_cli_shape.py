"""One command shape: every command parses options, calls one library verb and prints the verb's
`format()`; the output option has one name, and each command module stays small."""

from __future__ import annotations

import importlib
from pathlib import Path

import pytest

from datacur.cli import COMMANDS, command_location
from datacur.errors import DatacurError
from datacur.indexing import IndexSummary
from datacur.report import ReportSummary
from datacur.synth import SENSOR_FOLDERS, SynthSummary, parse_sensors

ROOT = Path(__file__).resolve().parent.parent


def command(name: str):
    module, function = command_location(name)
    return getattr(importlib.import_module(module), function)


@pytest.mark.parametrize("name", ["index", "filter", "weights", "report", "split"])
def test_the_output_option_is_dash_o_output(name):
    outputs = [p for p in command(name).params if p.name == "output"]
    assert len(outputs) == 1 and outputs[0].opts == ["-o", "--output"]


@pytest.mark.parametrize("name", list(COMMANDS))
def test_each_command_module_is_well_under_60_lines(name):
    path = ROOT / (command_location(name)[0].replace(".", "/") + ".py")
    assert len(path.read_text().splitlines()) < 60, path


def test_the_command_list_imports_no_command():
    """`datacur --help` lists every command with its line from COMMANDS, without importing a
    command module (the report's pulls in matplotlib: ~1 s)."""
    import subprocess
    import sys

    code = """
import sys
from click.testing import CliRunner
from datacur.cli import COMMANDS, cli, command_location
result = CliRunner().invoke(cli, ["--help"])
assert result.exit_code == 0, result.output
for name, summary in COMMANDS.items():
    assert f"  {name} " in result.output and summary in result.output, name
heavy = [m for m in sys.modules if m.partition(".")[0] in ("polars", "pyarrow", "matplotlib", "numpy")]
assert not heavy, heavy
assert not {command_location(name)[0] for name in COMMANDS} & set(sys.modules)
"""
    subprocess.run([sys.executable, "-c", code], check=True)


@pytest.mark.parametrize("name", list(COMMANDS))
def test_each_listed_line_is_short_and_a_sentence(name):
    summary = COMMANDS[name]
    assert summary.endswith(".") and len(f"  {name:<10}{summary}") <= 80, summary


def test_report_summary_format_is_the_printed_line():
    summary = ReportSummary(Path("r.html"), 1_250_000, 10_181, 3_260, ["Overview", "Routes"], 2.04)
    assert summary.format() == (
        "wrote r.html (1.25 MB): 10,181 frames against 3,260 kept, 2 sections (Overview, Routes) in 2.0 s"
    )
    alone = ReportSummary(Path("r.html"), 2_000, 5, None, ["Overview"], 0.0)
    assert alone.format() == "wrote r.html (0.00 MB): 5 frames, 1 section (Overview) in 0.0 s"


def test_index_summary_warns_about_undecodable_names_only_when_there_are_some():
    summary = IndexSummary(
        Path("m.parquet"), "pdm-lite", routes=3, undecodable_names=1_200, undecodable_routes=2
    )
    assert summary.warning is not None
    assert summary.warning.startswith("1,200 names in 2 routes are not valid UTF-8")
    one = IndexSummary(Path("m.parquet"), "pdm-lite", routes=3, undecodable_names=1, undecodable_routes=1)
    assert one.warning is not None and one.warning.startswith("1 name in 1 route is not valid UTF-8")
    assert IndexSummary(Path("m.parquet"), "pdm-lite").warning is None


def test_summaries_are_frozen():
    summary = SynthSummary(Path("out"), 0, [], [])
    assert summary.format() == "wrote 0 routes, 0 frames, 0 faults to out in 0.0 s"
    for frozen in (summary, IndexSummary(Path("m"), "x"), ReportSummary(Path("r"), 0, 0, None)):
        with pytest.raises(AttributeError):
            frozen.seconds = 1.0


def test_parse_sensors():
    assert parse_sensors("all") is None and parse_sensors("none") == ()
    assert parse_sensors(" boxes, rgb ") == ("boxes", "rgb")
    assert "measurements" not in SENSOR_FOLDERS
    for bad in ("measurements", "rgb,radar", ","):
        with pytest.raises(DatacurError, match="use 'all', 'none' or some of: "):
            parse_sensors(bad)


@pytest.mark.parametrize(
    ("args", "hint"),
    [
        (["indx"], "No such command 'indx'. Did you mean 'index'?"),
        (["reprot", "x"], "No such command 'reprot'. Did you mean 'report'?"),
        (["index", ".", "--format", "pdm"], "unknown scanner 'pdm'. Did you mean 'pdm-lite'?"),
        (["filter", "x.parquet", "--preset", "TFPP"], "unknown preset 'TFPP'. Did you mean 'tfpp-loader'?"),
    ],
)
def test_a_mistyped_name_is_a_usage_error_with_a_did_you_mean(args, hint, tmp_path, monkeypatch):
    from click.testing import CliRunner

    from datacur.cli import cli

    monkeypatch.chdir(tmp_path)
    (tmp_path / "x.parquet").write_bytes(b"PAR1")
    result = CliRunner().invoke(cli, args)
    assert result.exit_code == 2 and hint in result.output, result.output


def test_did_you_mean():
    from datacur.wording import did_you_mean

    assert did_you_mean("pdm", ["bench2drive", "pdm-lite"]) == " Did you mean 'pdm-lite'?"
    assert did_you_mean("Bench", ["bench2drive", "pdm-lite"]) == " Did you mean 'bench2drive'?"
    assert did_you_mean("lable-change", ["label-change", "valid"]) == " Did you mean 'label-change'?"
    assert did_you_mean("zzz", ["label-change", "valid"]) == ""
    assert did_you_mean("", ["valid"]) == ""
