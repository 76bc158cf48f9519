"""Shards: every route in exactly one of N shards, whatever N and the tree; `--shard slurm`."""

import tempfile
from pathlib import Path

import polars as pl
import pytest
from factories import results, write_route
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from datacur.errors import ScanError
from datacur.indexing import index_dataset
from datacur.manifest import read_manifest, read_metadata
from datacur.sharding import Shard, parse_shard, shard_of, slurm_shard

SCENARIOS = ["Accident", "HighwayCutIn", "ParkingExit"]
route_names = st.builds(
    lambda scenario, town, number: f"{scenario}/Town{town:02d}_Rep0_{number}_0_route0_01_01_00_00_00",
    st.sampled_from(SCENARIOS),
    st.integers(1, 15),
    st.integers(0, 10_000),
)


@given(st.lists(route_names, min_size=1, max_size=40, unique=True), st.integers(1, 9))
def test_each_route_is_in_exactly_one_shard(routes, count):
    owners = {route: [i for i in range(count) if Shard(i, count).contains(route)] for route in routes}
    assert all(len(found) == 1 for found in owners.values())
    assert all(owners[route] == [shard_of(route, count)] for route in routes)


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.lists(st.tuples(route_names, st.integers(0, 3)), min_size=1, max_size=8, unique_by=lambda r: r[0]),
    st.integers(1, 5),
)
def test_the_union_of_the_shards_is_the_full_index(tree, count):
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "data"
        for route, frames in tree:
            write_route(root, route, frames=frames, results=results())
        full = read_manifest(index_dataset([root], Path(tmp) / "full.parquet", workers=1).output)
        parts, seen = [], []
        for index in range(count):
            shard = Shard(index, count)
            summary = index_dataset([root], Path(tmp) / f"{index}.parquet", workers=1, shard=shard)
            meta = read_metadata(summary.output)
            assert meta["shard"] == {"index": index, "count": count}
            assert meta["lineage"][-1]["parameters"]["shard"] == f"{index}/{count}"
            seen += [route["route"] for route in meta["routes"]]
            parts.append(read_manifest(summary.output))
        assert sorted(seen) == sorted(route for route, _ in tree)  # every route once, empty ones too
        union = pl.concat(parts).sort("route", "frame")
        assert union.equals(full.sort("route", "frame"), null_equal=True)


def test_the_shard_of_a_route_is_fixed():
    """blake2b (8 bytes, big-endian) of the relative path mod N: the same on every machine, in every
    process and in every datacur version, so array tasks of one run agree and re-runs reuse shards."""
    route = "Accident/Town12_Rep0_1044_0_route0_11_27_14_03_59"
    assert [shard_of(route, n) for n in (1, 2, 7, 1000)] == [0, 1, 4, 773]
    import subprocess
    import sys

    code = "from datacur.sharding import shard_of; print(shard_of('a/b', 1000))"
    other = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert int(other.stdout) == shard_of("a/b", 1000)


@pytest.mark.parametrize(("text", "expected"), [("0/1", (0, 1)), ("3/8", (3, 8)), (" 7/8 ", (7, 8))])
def test_parse_shard(text, expected):
    shard = parse_shard(text)
    assert (shard.index, shard.count) == expected and shard.format() == f"{expected[0]}/{expected[1]}"


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("8/8", "0 <= I < N"),
        ("1/0", "N >= 1"),
        ("-1/4", "expected I/N"),
        ("a/b", "expected I/N"),
        ("3", "expected I/N"),
    ],
)
def test_bad_shards(text, message):
    with pytest.raises(ScanError, match=message):
        parse_shard(text)


@pytest.mark.parametrize(
    ("environ", "expected"),
    [
        ({"SLURM_ARRAY_TASK_ID": "0", "SLURM_ARRAY_TASK_COUNT": "4", "SLURM_ARRAY_TASK_MIN": "0"}, (0, 4)),
        ({"SLURM_ARRAY_TASK_ID": "8", "SLURM_ARRAY_TASK_COUNT": "8", "SLURM_ARRAY_TASK_MIN": "1"}, (7, 8)),
        (
            {
                "SLURM_ARRAY_TASK_ID": "6",
                "SLURM_ARRAY_TASK_COUNT": "4",
                "SLURM_ARRAY_TASK_MIN": "0",
                "SLURM_ARRAY_TASK_STEP": "2",
            },
            (3, 4),
        ),
    ],
)
def test_slurm_shard(environ, expected):
    shard = parse_shard("slurm", environ)
    assert (shard.index, shard.count) == expected


@pytest.mark.parametrize(
    ("environ", "message"),
    [
        ({}, "SLURM_ARRAY_TASK_ID is not set; run it in a job array"),
        ({"SLURM_ARRAY_TASK_ID": "1"}, "SLURM_ARRAY_TASK_COUNT is not set"),
        ({"SLURM_ARRAY_TASK_ID": "x", "SLURM_ARRAY_TASK_COUNT": "2"}, "'x' is not a whole number"),
        (
            {"SLURM_ARRAY_TASK_ID": "7", "SLURM_ARRAY_TASK_COUNT": "3", "SLURM_ARRAY_TASK_MIN": "1"},
            "not one of 3 evenly spaced tasks",
        ),
    ],
)
def test_bad_slurm_environments(environ, message):
    with pytest.raises(ScanError, match=message):
        slurm_shard(environ)


def test_a_shard_without_routes_is_an_empty_manifest(tmp_path):
    route = "Accident/Town12_Rep0_1044_0_route0_11_27_14_03_59"
    write_route(tmp_path / "data", route, frames=2, results=results())
    other = 1 - shard_of(route, 2)
    summary = index_dataset([tmp_path / "data"], tmp_path / "s.parquet", workers=1, shard=Shard(other, 2))
    assert summary.routes == 0 and read_manifest(summary.output).height == 0
    assert summary.format().startswith(f"indexed 0 routes of shard {other}/2, 0 frames")


def test_reindexing_a_shard_reuses_only_the_same_shard(tmp_path):
    root = tmp_path / "data"
    for number in range(6):
        write_route(
            root, f"Accident/Town12_Rep0_{number}_0_route0_01_01_00_00_00", frames=2, results=results()
        )
    out = tmp_path / "s.parquet"
    first = index_dataset([root], out, workers=1, shard=Shard(0, 2))
    again = index_dataset([root], out, workers=1, shard=Shard(0, 2))
    assert again.routes_reused == first.routes and not again.rewritten
    other = index_dataset([root], out, workers=1, shard=Shard(1, 2))  # another shard: all read
    assert other.routes_reused == 0 and other.rewritten
