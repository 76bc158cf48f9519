"""`datacur style MANIFEST [--by scenario] [--json]`: output, and exit 1 / 2 on bad inputs."""

from __future__ import annotations

import json

from click.testing import CliRunner
from factories import write
from test_style import OTHER, approach, frames, reacting

from datacur.cli import cli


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
