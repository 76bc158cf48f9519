"""Numbers the docs quote from a command are the numbers the command prints today.

The convention: a command's output quoted in docs/ goes in a ```console block, each command on a
`$ datacur ...` line followed by the lines it prints. This test builds `make demo`'s dataset (the
Makefile's demo commands before its report: synth --routes 40 --seed 0, index, filter, ...,
deterministic) in a temporary folder, runs every quoted command there and compares what it prints
with the quoted lines: every count exactly, file sizes to 2% (a page's wording moves the size a
little), times not at all (they are measurements of one machine). The report's performance table
and the sentence on the demo's scenarios and towns in docs/report.md are checked the same way.
"""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import polars as pl
import pytest
from click.testing import CliRunner
from test_demo import demo_commands

from datacur.cli import cli

TOP = Path(__file__).resolve().parents[1]
DOCS = sorted((TOP / "docs").rglob("*.md"))

#: A command's wall time ("in 4.1 s", "in 5.0s"): a measurement, not checked.
TIME = re.compile(r"\bin \d+(?:\.\d+)? ?s\b")
#: A file size ("(1.25 MB)"): checked to SIZE_TOLERANCE.
SIZE = re.compile(r"(\d+(?:\.\d+)?) (KB|MB|GB)\b")
SIZE_TOLERANCE = 0.02


def console_blocks(path: Path) -> list[tuple[int, str, list[str]]]:
    """(line number, command, expected output lines) of every `$ datacur` command in ```console blocks."""
    found: list[tuple[int, str, list[str]]] = []
    inside = current = False
    for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        if line.startswith("```"):
            inside, current = line.strip() == "```console" and not inside, False
        elif inside and line.startswith("$ datacur "):
            found.append((number, line[2:], []))
            current = True
        elif inside and current:
            found[-1][2].append(line)
    return found


QUOTED = [(path, *block) for path in DOCS for block in console_blocks(path)]


def run(command: str) -> str:
    args = shlex.split(command)
    assert args[0] == "datacur", command
    result = CliRunner().invoke(cli, args[1:])
    assert result.exit_code == 0, f"{command}\n{result.output}"
    return result.stdout


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    """`make demo`'s dataset and manifests in demo/ of a temporary folder, made by the Makefile's commands."""
    folder = tmp_path_factory.mktemp("docs-numbers")
    with pytest.MonkeyPatch.context() as patch:
        patch.chdir(folder)
        for command in demo_commands():
            args = shlex.split(command.replace("$(DEMO)", "demo"))
            if args[1] != "report":  # the quoted report commands run in the tests
                run(shlex.join(["datacur", *args[1:]]))
    return folder


@pytest.fixture(scope="module")
def outputs(demo):
    """What each quoted command prints, run in the demo folder (once per distinct command)."""
    printed: dict[str, str] = {}
    with pytest.MonkeyPatch.context() as patch:
        patch.chdir(demo)
        for _path, _number, command, _expected in QUOTED:
            if command not in printed:
                printed[command] = run(command)
    return printed


def same(expected: str, actual: str) -> bool:
    """Equal but for times, and sizes within SIZE_TOLERANCE."""
    expected, actual = TIME.sub("in ? s", expected), TIME.sub("in ? s", actual)
    wanted, got = SIZE.findall(expected), SIZE.findall(actual)
    if len(wanted) != len(got):
        return False
    for (want, unit), (have, have_unit) in zip(wanted, got, strict=True):
        if unit != have_unit or abs(float(want) - float(have)) > SIZE_TOLERANCE * float(have):
            return False
    return SIZE.sub("? B", expected) == SIZE.sub("? B", actual)


def test_the_docs_quote_report_output():
    """The report pages quote the demo report's summary line (the convention is in use)."""
    quoted = {path.name for path, *_ in QUOTED}
    assert {"report.md"} <= quoted
    assert any("datacur report" in command for _, _, command, _ in QUOTED)


@pytest.mark.parametrize(
    "path, number, command, expected",
    QUOTED,
    ids=[f"{path.relative_to(TOP)}:{number}" for path, number, *_ in QUOTED],
)
def test_quoted_output_is_what_the_command_prints(outputs, path, number, command, expected):
    actual = outputs[command].splitlines()
    assert len(actual) == len(expected), (actual, expected)
    for want, got in zip(expected, actual, strict=True):
        assert same(want, got), (
            f"{path.relative_to(TOP)}:{number} quotes\n  {want}\nbut `{command}` prints\n  {got}"
        )


def demo_report_line(outputs) -> re.Match:
    """The summary line of the demo's report (`make demo`'s command) among the quoted outputs."""
    report = next(c for c in outputs if c.startswith("datacur report demo/raw.parquet --compare"))
    return re.search(r"\(([\d.]+) MB\): ([\d,]+) frames against ([\d,]+) kept", outputs[report])


def test_the_performance_table_quotes_the_demo_report(outputs):
    text = (TOP / "docs" / "report.md").read_text(encoding="utf-8")
    row = re.search(r"^\| `make demo` size[^|]*\| ([\d,]+) \+ ([\d,]+) \|[^|]*\| ([\d.]+) MB \|", text, re.M)
    assert row, "docs/report.md has no `make demo` row in its performance table"
    printed = demo_report_line(outputs)
    assert (row[1], row[2]) == (printed[2], printed[3])
    assert abs(float(row[3]) - float(printed[1])) <= SIZE_TOLERANCE * float(printed[1])


def test_the_demo_scenarios_and_towns(demo):
    text = " ".join((TOP / "docs" / "report.md").read_text(encoding="utf-8").split())
    claim = re.search(r"the demo dataset has (\d+) scenarios and (\d+) towns", text)
    assert claim, "docs/report.md no longer says how many scenarios and towns the demo has"
    raw = pl.read_parquet(demo / "demo" / "raw.parquet", columns=["scenario", "town"])
    assert (int(claim[1]), int(claim[2])) == (raw["scenario"].n_unique(), raw["town"].n_unique())


def test_a_stale_number_is_caught():
    """The comparison itself: another count fails, another time passes, a size 5% off fails."""
    line = "wrote demo/report.html (1.25 MB): 10,181 frames against 3,260 kept, 7 sections in 4.1 s"
    assert same(line, line.replace("4.1 s", "12.8 s"))
    assert same(line, line.replace("1.25 MB", "1.26 MB"))
    assert not same(line, line.replace("3,260", "3,330"))
    assert not same(line, line.replace("1.25 MB", "1.32 MB"))
    assert not same(line, line.replace("1.25 MB", "1.25 GB"))


def test_the_filter_page_quotes_the_gap_warning(demo):
    """docs/commands/filter.md quotes the warning its `$ datacur filter demo/filtered.parquet ...`
    example prints on stderr (not compared by the console blocks, which hold stdout)."""
    page = TOP / "docs" / "commands" / "filter.md"
    [quoted] = [
        line
        for line in page.read_text(encoding="utf-8").splitlines()
        if line.startswith("warning: label-change:")
    ]
    [command] = [
        c for p, _, c, _ in QUOTED if p == page and c.startswith("datacur filter demo/filtered.parquet")
    ]
    with pytest.MonkeyPatch.context() as patch:
        patch.chdir(demo)
        result = CliRunner().invoke(cli, shlex.split(command)[1:])
    assert result.exit_code == 0 and result.stderr.splitlines() == [quoted]
