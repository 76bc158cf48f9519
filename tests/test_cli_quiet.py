"""`-q/--quiet` on every command that writes its result to a file: nothing on stdout, the same
files written, and warnings still on stderr."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from click.testing import CliRunner

from datacur.cli import cli

#: Each command's arguments (after the command name), given the dataset root and a work folder;
#: the path it writes is the last argument.
COMMANDS = {
    "synth": lambda root, work: [
        "synth",
        "--routes",
        "2",
        "--frames",
        "10",
        "20",
        "--sensors",
        "none",
        work / "syn",
    ],
    "index": lambda root, work: ["index", root, "--workers", "1", "-o", work / "m.parquet"],
    "filter": lambda root, work: ["filter", work / "m.parquet", "-o", work / "f.parquet"],
    "weights": lambda root, work: ["weights", work / "m.parquet", "-o", work / "w.json"],
    "report": lambda root, work: ["report", work / "m.parquet", "-o", work / "r.html"],
    "export": lambda root, work: ["export", work / "m.parquet", "-o", work / "packs"],
    "split": lambda root, work: [
        "split",
        work / "m.parquet",
        "--val-fraction",
        "0.5",
        "-o",
        work / "s.parquet",
    ],
    "validate": lambda root, work: ["validate", work / "m.parquet", "-o", work / "p.parquet"],
    "merge": lambda root, work: [
        "merge",
        work / "shard0.parquet",
        work / "shard1.parquet",
        "-o",
        work / "g.parquet",
    ],
}


def run(*args: object):
    return CliRunner().invoke(cli, [str(arg) for arg in args])


@pytest.fixture(scope="module")
def indexed(tmp_path_factory):
    from datacur.synth import synthesize

    root = tmp_path_factory.mktemp("quiet") / "data"
    synthesize(root, routes=3, seed=4, faults=False, frames=(30, 40), sensors=())
    work = root.parent
    assert run("index", root, "--workers", "1", "-o", work / "m.parquet").exit_code == 0
    for shard in (0, 1):
        assert (
            run("index", root, "--shard", f"{shard}/2", "-o", work / f"shard{shard}.parquet").exit_code == 0
        )
    return root


@pytest.mark.parametrize("name", list(COMMANDS))
def test_quiet_prints_nothing_and_writes_the_same_output(name, indexed, tmp_path):
    outputs = []
    for quiet in (False, True):
        work = tmp_path / ("quiet" if quiet else "loud")
        work.mkdir()
        for path in indexed.parent.glob("*.parquet"):
            (work / path.name).write_bytes(path.read_bytes())
        args = COMMANDS[name](indexed, work)
        result = run(*args, *(["-q"] if quiet else []))
        assert result.exit_code == 0, result.output
        assert (result.stdout == "") == quiet, result.stdout
        outputs.append(Path(args[-1]))
    assert all(path.exists() for path in outputs)
    if outputs[0].is_file() and outputs[0].suffix == ".json":
        texts = [path.read_text().replace(f"/{path.parent.name}/", "/") for path in outputs]
        assert texts[0] == texts[1]  # the same weights; only the manifest's folder differs


def test_a_warning_still_goes_to_stderr(indexed, tmp_path):
    work = indexed.parent
    filtered = tmp_path / "f.parquet"
    assert run("filter", work / "m.parquet", "-o", filtered, "-q").exit_code == 0
    again = run("filter", filtered, "-o", tmp_path / "again.parquet", "-q")  # a filtered manifest has gaps
    assert again.exit_code == 0 and again.stdout == ""
    assert again.stderr.startswith("warning: ") and "have no frame t-1" in again.stderr


def test_validate_quiet_and_strict_tell_by_the_exit_status(indexed, tmp_path):
    broken = tmp_path / "data"
    shutil.copytree(indexed, broken)
    next(broken.glob("*/*/measurements/0001.json.gz")).write_bytes(b"")
    clean = run("validate", indexed, "--strict", "-q", "--workers", "1")
    assert clean.exit_code == 0 and clean.output == ""
    found = run("validate", broken, "--strict", "-q", "--workers", "1")
    assert found.exit_code == 1 and found.output == ""
    both = run("validate", indexed, "-q", "--json")
    assert both.exit_code == 2 and "give --json or -q/--quiet, not both" in both.output
