"""`datacur merge SHARD... -o OUT`: exit codes and messages."""

import pytest
from click.testing import CliRunner
from conftest import check_manifest
from factories import results, write_route

from datacur.cli import cli
from datacur.manifest import read_manifest

ROUTES = [f"Accident/Town12_Rep0_{n}_0_route0_01_01_00_00_00" for n in range(6)]


@pytest.fixture
def dataset(tmp_path):
    root = tmp_path / "data"
    for route in ROUTES:
        write_route(root, route, frames=2, results=results())
    return root


def run(*args, **kwargs):
    return CliRunner().invoke(cli, list(map(str, args)), **kwargs)


def index_shards(dataset, tmp_path, count):
    paths = [tmp_path / "shards" / f"{i}.parquet" for i in range(count)]
    for index, path in enumerate(paths):
        result = run("index", dataset, "-o", path, "--shard", f"{index}/{count}", "--workers", "1")
        assert result.exit_code == 0, result.output
        assert f"of shard {index}/{count}" in result.output
    return paths


def test_merge_writes_the_whole_manifest(dataset, tmp_path):
    paths = index_shards(dataset, tmp_path, 3)
    result = run("merge", *paths, "-o", tmp_path / "m.parquet")
    assert result.exit_code == 0, result.output
    assert result.output.startswith("merged 3 manifests (shards of 3): 6 routes, 12 frames; ")
    assert read_manifest(tmp_path / "m.parquet")["route"].unique(maintain_order=True).to_list() == ROUTES
    check_manifest(tmp_path / "m.parquet")


def test_the_default_output_is_under_manifests(dataset, tmp_path, monkeypatch):
    paths = index_shards(dataset, tmp_path, 2)
    monkeypatch.chdir(tmp_path)
    assert run("merge", *paths, "-q").exit_code == 0
    assert read_manifest(tmp_path / "manifests" / "data.parquet").height == 12


def test_a_missing_shard_exits_1_with_one_line_and_allow_missing_warns(dataset, tmp_path):
    paths = index_shards(dataset, tmp_path, 3)
    result = run("merge", paths[0], paths[2], "-o", tmp_path / "m.parquet")
    assert result.exit_code == 1 and result.output.count("\n") == 1
    assert result.output.startswith("error: missing shard(s) 1/3 (the shards record 3)")
    allowed = run("merge", paths[0], paths[2], "-o", tmp_path / "m.parquet", "--allow-missing")
    assert allowed.exit_code == 0
    assert "warning: merged without shard(s) 1/3" in allowed.stderr


def test_an_overlap_exits_1_naming_the_route(dataset, tmp_path):
    for name in ("a", "b"):
        assert run("index", dataset, "-o", tmp_path / f"{name}.parquet", "-q").exit_code == 0
    result = run("merge", tmp_path / "a.parquet", tmp_path / "b.parquet", "-o", tmp_path / "m.parquet")
    assert result.exit_code == 1 and f"error: route {ROUTES[0]} is in both" in result.output


@pytest.mark.parametrize(
    ("args", "message"),
    [(["merge"], "Missing argument 'SHARDS...'"), (["merge", "/no/such.parquet"], "does not exist")],
)
def test_usage_errors_exit_2(args, message):
    result = run(*args)
    assert result.exit_code == 2 and message in result.output
