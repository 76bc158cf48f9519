"""`datacur validate`: exit codes (--strict), -o, --json, and bad inputs with their exit status."""

from __future__ import annotations

import json

import polars as pl
import pyarrow.parquet as pq
from click.testing import CliRunner
from factories import results, write_route

from datacur.cli import cli
from datacur.indexing import index_dataset

ROUTE = "Accident/Town12_Rep0_1_route0_01_01_00_00_00"


def run(*args: str):
    return CliRunner().invoke(cli, ["validate", *args, "--workers", "1"])


def dataset(tmp_path, broken=False):
    root = tmp_path / "data"
    folder = write_route(root, ROUTE, frames=4, results=results())
    if broken:
        (folder / "rgb" / "0002.jpg").write_bytes(b"")
    return root


def test_a_clean_root_exits_0_also_with_strict(tmp_path):
    root = dataset(tmp_path)
    for flags in ((), ("--strict",)):
        result = run(str(root), *flags)
        assert result.exit_code == 0, result.output
        assert f"validated {root}: 1 route, 4 frames, 12 files (header check)" in result.output
        assert "no problems found" in result.output


def test_problems_exit_1_only_with_strict(tmp_path):
    root = dataset(tmp_path, broken=True)
    relaxed = run(str(root))
    assert relaxed.exit_code == 0, relaxed.output
    lines = relaxed.output.splitlines()
    assert lines[1].split() == ["kind", "route", "frame", "file", "message"]
    assert lines[2].split()[:3] == ["empty_file", ROUTE, "2"]
    assert lines[-1] == "1 problems: empty_file 1"
    strict = run(str(root), "--strict")
    assert strict.exit_code == 1 and strict.output == relaxed.output.replace(
        relaxed.output.splitlines()[0], strict.output.splitlines()[0]
    )


def test_output_and_json_on_a_manifest(tmp_path):
    manifest = tmp_path / "m.parquet"
    index_dataset([dataset(tmp_path, broken=True)], manifest, workers=1)
    out = tmp_path / "problems.parquet"
    result = run(str(manifest), "-o", str(out), "--json")
    assert result.exit_code == 0, result.output
    document = json.loads(result.output)
    assert document["counts"] == {"empty_file": 1} and document["deep"] is False
    assert document["rows"][0]["kind"] == "empty_file" and document["rows"][0]["frame"] == 2
    assert pq.read_table(out).to_pylist() == document["rows"]
    assert document["output"] == str(out)
    again = run(str(manifest), "-o", str(manifest))
    assert again.exit_code == 1 and "exists and is not a datacur problem table" in again.output


def test_bad_inputs(tmp_path):
    missing = run(str(tmp_path / "nope"))
    assert missing.exit_code == 2 and "does not exist" in missing.output
    text = tmp_path / "notes.txt"
    text.write_text("hello")
    not_parquet = run(str(text))
    assert not_parquet.exit_code == 1
    assert not_parquet.output.startswith("error: ") and "not a Parquet file" in not_parquet.output
    plain = tmp_path / "plain.parquet"
    pl.DataFrame({"a": [1]}).write_parquet(plain)
    not_manifest = run(str(plain))
    assert not_manifest.exit_code == 1 and "without datacur metadata" in not_manifest.output
    empty = tmp_path / "empty"
    empty.mkdir()
    no_dataset = run(str(empty))
    assert no_dataset.exit_code == 1 and "no known dataset layout" in no_dataset.output
    bad_format = run(str(empty), "--format", "pdm-lit")
    assert bad_format.exit_code == 2
