"""`datacur style MANIFEST [--by scenario] [--json]`: output, and exit 1 / 2 on bad inputs."""

from __future__ import annotations

import json

import polars as pl
from click.testing import CliRunner
from factories import write
from test_style import OTHER, approach, frames, reacting

from datacur.cli import cli
from datacur.manifest import read_metadata, write_manifest


def run(*args):
    return CliRunner().invoke(cli, ["style", *map(str, args)])


def test_table_by_scenario_and_json(tmp_path):
    path = write(frames(approach(), approach(OTHER)), tmp_path / "m.parquet")
    result = run(path)
    assert result.exit_code == 0, result.output
    assert (
        "2 episodes" in result.output
        and "walker" in result.output
        and "PedestrianCrossing" not in result.output
    )
    result = run(path, "--by", "scenario")
    assert result.exit_code == 0 and "PedestrianCrossing" in result.output and "Accident" in result.output
    result = run(path, "--json", "--by", "town")
    document = json.loads(result.output)
    assert document["by"] == "town" and [k["town"] for k in document["kinds"]] == ["Town12", "Town13"]


def test_bad_inputs(tmp_path):
    path = write(frames(approach()), tmp_path / "m.parquet")
    result = run(path, "--by", "weather")  # not a choice: usage error
    assert result.exit_code == 2 and "'--by'" in result.output
    result = run(tmp_path / "missing.parquet")
    assert result.exit_code == 2 and "does not exist" in result.output
    (tmp_path / "text.parquet").write_text("not parquet")
    result = run(tmp_path / "text.parquet")
    assert result.exit_code == 1 and result.output.startswith("error: ") and "Traceback" not in result.output
    old = write(frames(reacting(frames=2)).drop("reaction_points", "reaction_kind"), tmp_path / "old.parquet")
    result = run(old)
    assert result.exit_code == 1
    assert (
        "error: the style statistics" in result.output and "reaction_kind, reaction_points" in result.output
    )
    assert "re-index the data with this datacur" in result.output
    metadata = read_metadata(old) | {"format": "bench2drive"}
    b2d = write_manifest(pl.read_parquet(old), tmp_path / "b2d.parquet", metadata)
    result = run(b2d)
    assert result.exit_code == 1 and result.output.rstrip().endswith(
        "; only PDM-Lite manifests have them (this one is bench2drive)"
    )


def test_a_filtered_manifest_with_gaps_is_warned_about(tmp_path):
    path = write(frames(approach(), approach(OTHER)), tmp_path / "m.parquet")
    plain = run(path)
    assert plain.exit_code == 0 and plain.stderr == ""
    for keep_all, warned in ((True, False), (False, True)):
        out = tmp_path / f"f{keep_all}.parquet"
        args = [
            "filter",
            path,
            "--filter",
            "stride:step=2",
            "-o",
            out,
            *(["--keep-all"] if keep_all else []),
        ]
        assert CliRunner().invoke(cli, list(map(str, args))).exit_code == 0
        result = run(out)
        assert result.exit_code == 0 and result.stdout.startswith("expert style of ")
        assert (result.stderr != "") == warned, result.stderr
    assert result.stderr.startswith(f"warning: {out} is a filtered manifest, with ")
    assert json.loads(run(out, "--json").stdout)["gaps"] > 0
