"""`datacur metrics`: output shapes, options and every bad input with its exit status."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner
from factories import results, write_route

from datacur.cli import cli

DATA = Path(__file__).resolve().parent / "data" / "leaderboard"
CHECKPOINT = str(DATA / "checkpoint.json")
MERGED = str(DATA / "merged.json")


def run(*args: str):
    return CliRunner().invoke(cli, ["metrics", *args])


def test_table_output():
    result = run(CHECKPOINT)
    assert result.exit_code == 0, result.output
    assert "formula lb2.0" in result.output
    assert "RouteScenario_1_rep0" in result.output
    assert "IS! DS!" in result.output  # the route whose record ignores its collision
    assert "score check: 1 of 4 routes differ" in result.output
    assert "early termination at the mean route length L = 2.500 km" in result.output


def test_json_output_shape():
    result = run(MERGED, "--json", "--by", "scenario", "--penalty-scale", "0.2")
    assert result.exit_code == 0, result.output
    document = json.loads(result.output)
    assert document["by"] == "scenario" and document["penalty_scale"] == 0.2
    assert document["penalties"]["collisions_pedestrian"] == pytest.approx(0.1)
    assert [group["scenario"] for group in document["groups"]] == ["HazardAtSideLane", "ParkingExit"]
    assert len(document["routes"]) == 3 and document["summary"]["routes"] == 3


@pytest.mark.parametrize("by", ["route", "scenario", "town"])
def test_groupings(by):
    result = run(MERGED, "--by", by)
    assert result.exit_code == 0, result.output
    header = result.output.splitlines()[2]
    assert header.split()[0] == by


def test_formula_lb21_is_named():
    result = run(CHECKPOINT, "--formula", "lb2.1", "--json")
    assert result.exit_code == 0, result.output
    document = json.loads(result.output)
    assert document["formula"] == "lb2.1"
    assert document["routes"][1]["is"] == pytest.approx(1 / 1.5)
    assert run(CHECKPOINT, "--formula", "lb2.1", "--penalty-scale", "2").exit_code == 0


def test_dataset_root_and_manifest(tmp_path):
    root = tmp_path / "data"
    write_route(
        root, "Accident/Town12_Rep0_10_route0_01_01_00_00_00", results=results("Completed", 70.0, red_light=1)
    )
    assert run(str(root), "--by", "town").exit_code == 0
    manifest = tmp_path / "m.parquet"
    assert CliRunner().invoke(cli, ["index", str(root), "-o", str(manifest), "--workers", "1"]).exit_code == 0
    result = run(str(manifest), "--json")
    assert result.exit_code == 0, result.output
    document = json.loads(result.output)
    assert document["routes"][0]["is"] == pytest.approx(0.7)
    assert document["routes"][0]["coefficient"] == pytest.approx(0.7**10)  # 0.1 km from meta.route_length
    assert not any("route_length" in note for note in document["notes"])


def test_a_bad_record_is_left_out_and_a_stray_results_file_is_not_a_route(tmp_path):
    from factories import write_json_gz

    root = tmp_path / "data"
    for number in range(3):
        write_route(root, f"Accident/Town12_Rep0_{number}_route0_01_01_00_00_00", results=results())
    bad = root / "Accident" / "Town12_Rep0_2_route0_01_01_00_00_00" / "results.json.gz"
    write_json_gz(bad, {"status": 5, "scores": "high", "infractions": []})
    write_json_gz(root / "results.json.gz", results("Failed", 0.0))  # beside the scenario folders
    result = run(str(root), "--json")
    assert result.exit_code == 0, result.output
    document = json.loads(result.output)
    assert [r["status"] for r in document["routes"]] == ["Perfect", "Perfect"]
    assert (
        "1 results.json.gz file with missing or wrongly typed fields is left out "
        "(`datacur index` names them as route errors)" in document["notes"]
    )
    route = root / "Accident" / "Town12_Rep0_0_route0_01_01_00_00_00"
    assert json.loads(run(str(route), "--json").output)["routes"][0]["status"] == "Perfect"  # one route


@pytest.mark.parametrize(
    "content, message",
    [
        ('{"records": []}', "not a leaderboard checkpoint"),
        ("{not json", "not a leaderboard checkpoint (not JSON"),
        ('{"_checkpoint": {"records": ["x"]}}', "record 0 of _checkpoint.records is not a JSON object"),
        ('{"_checkpoint": {"records": []}}', "no route records"),
    ],
)
def test_bad_json_is_exit_1_naming_the_file(tmp_path, content, message):
    path = tmp_path / "bad.json"
    path.write_text(content)
    result = run(str(path))
    assert result.exit_code == 1
    assert result.output.startswith("error: ") and message in result.output
    assert "Traceback" not in result.output and len(result.output.strip().splitlines()) == 1


def test_folder_without_results_is_exit_1(tmp_path):
    write_route(tmp_path, "Accident/Town12_Rep0_10_route0_01_01_00_00_00")
    result = run(str(tmp_path))
    assert result.exit_code == 1 and "no readable results.json.gz" in result.output


def test_zero_km_and_missing_length_are_null_not_errors(tmp_path):
    document = json.loads(Path(CHECKPOINT).read_text())
    document["_checkpoint"]["records"][0]["meta"] = {}
    path = tmp_path / "c.json"
    path.write_text(json.dumps(document))
    result = run(str(path), "--json")
    assert result.exit_code == 0, result.output
    routes = json.loads(result.output)["routes"]
    assert routes[0]["km"] is None and routes[0]["coefficient"] is None
    assert routes[2]["km"] == 0.0 and routes[2]["coefficient"] is None


@pytest.mark.parametrize(
    "args",
    [
        ["--by", "weather"],
        ["--formula", "lb3"],
        ["--penalty-scale", "0"],
        ["--penalty-scale", "-1"],
        ["--penalty-scale", "abc"],
        ["--penalty-scale", "2"],  # lb2.0: 0.8 x 2 > 1 would reward a stop infraction
        ["--penalty-scale", "nan"],
    ],
)
def test_bad_option_values_are_exit_2(args):
    result = run(CHECKPOINT, *args)
    assert result.exit_code == 2, result.output
    assert "Usage:" in result.output


def test_missing_input_is_exit_2(tmp_path):
    assert run(str(tmp_path / "nope.json")).exit_code == 2
    assert run().exit_code == 2
