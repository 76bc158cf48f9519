"""`merge_manifests`: shards back into the manifest one process writes; every way shards can clash."""

import json
import os
import subprocess
import sys
import time

import polars as pl
import pyarrow.parquet as pq
import pytest
from conftest import check_manifest

from datacur.errors import ManifestError
from datacur.filtering import filter_manifest_file
from datacur.indexing import index_dataset
from datacur.manifest import read_manifest, read_metadata
from datacur.merging import merge_manifests
from datacur.sharding import Shard
from datacur.synth import synthesize


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("merge") / "data"
    synthesize(root, routes=14, seed=4, faults=True, frames=(20, 50), sensors=("rgb",), nested=0.3)
    return root


@pytest.fixture(scope="module")
def full(dataset):
    return index_dataset([dataset], dataset.parent / "full.parquet", workers=1).output


def shards(dataset, folder, count, workers=1):
    return [
        index_dataset(
            [dataset], folder / f"s{index}.parquet", workers=workers, shard=Shard(index, count)
        ).output
        for index in range(count)
    ]


@pytest.mark.parametrize("count", [1, 3])
def test_the_merged_manifest_equals_a_one_process_index(dataset, full, tmp_path, count):
    parts = shards(dataset, tmp_path, count)
    summary = merge_manifests(list(reversed(parts)), tmp_path / "merged.parquet")  # any order
    merged = summary.output
    assert read_manifest(merged).equals(read_manifest(full), null_equal=True)
    assert read_metadata(merged)["routes"] == read_metadata(full)["routes"]
    assert summary.routes == 14 and summary.frames == read_manifest(full).height
    manifests = "manifest" if count == 1 else "manifests"
    assert summary.format().startswith(f"merged {count} {manifests} (shards of {count}): 14 routes")
    meta = read_metadata(merged)
    steps = [step["command"] for step in meta["lineage"]]
    assert steps == ["index"] * count + ["merge"] and "shard" not in meta
    assert meta["lineage"][-1]["rows_out"] == summary.frames
    check_manifest(merged)


def test_merge_streams_row_groups(dataset, tmp_path):
    # the writer's row groups, not one table per shard: many row groups in, bounded row groups out
    parts = shards(dataset, tmp_path, 2)
    merged = merge_manifests(parts, tmp_path / "merged.parquet").output
    from datacur.manifest import ManifestWriter

    sizes = [
        pq.ParquetFile(merged).metadata.row_group(i).num_rows
        for i in range(pq.ParquetFile(merged).num_row_groups)
    ]
    assert max(sizes) <= ManifestWriter(merged, pq.read_schema(merged)).row_group_size


def test_filter_decisions_on_a_shard_equal_those_on_the_merged_manifest(dataset, tmp_path):
    parts = shards(dataset, tmp_path, 3)
    merged = merge_manifests(parts, tmp_path / "merged.parquet").output
    on_merged = read_manifest(filter_manifest_file(merged, tmp_path / "fm.parquet", keep_all=True).path)
    for index, part in enumerate(parts):
        on_shard = read_manifest(
            filter_manifest_file(part, tmp_path / f"f{index}.parquet", keep_all=True).path
        )
        columns = ["route", "frame", "kept", "drop_reason", "keep_reason"]
        expected = on_merged.filter(pl.col("route").is_in(on_shard["route"].unique().implode()))
        assert on_shard.select(columns).equals(expected.select(columns), null_equal=True)
        assert on_shard["kept"].any() and not on_shard["kept"].all()


def test_a_route_in_two_manifests_is_an_error_naming_it(dataset, full, tmp_path):
    copy = tmp_path / "copy.parquet"
    copy.write_bytes(full.read_bytes())
    first_route = read_metadata(full)["routes"][0]["route"]
    with pytest.raises(
        ManifestError, match=f"route {first_route} is in both .*full.parquet and .*copy.parquet"
    ):
        merge_manifests([full, copy], tmp_path / "m.parquet")
    assert not (tmp_path / "m.parquet").exists()


def test_missing_shards_are_an_error_unless_allowed(dataset, tmp_path):
    parts = shards(dataset, tmp_path, 4)
    with pytest.raises(ManifestError, match=r"missing shard\(s\) 1/4, 3/4 \(the shards record 4\)"):
        merge_manifests([parts[0], parts[2]], tmp_path / "m.parquet")
    assert not (tmp_path / "m.parquet").exists()
    summary = merge_manifests([parts[0], parts[2]], tmp_path / "m.parquet", allow_missing=True)
    assert summary.missing == (1, 3) and "merged without shard(s) 1/4, 3/4" in summary.warning
    assert read_metadata(summary.output)["lineage"][-1]["parameters"]["missing_shards"] == [1, 3]


def test_shards_of_different_counts_or_given_twice(dataset, full, tmp_path):
    a = shards(dataset, tmp_path / "a", 2)
    b = shards(dataset, tmp_path / "b", 3)
    with pytest.raises(ManifestError, match="not shards of one --shard count"):
        merge_manifests([a[0], b[1]], tmp_path / "m.parquet")
    with pytest.raises(ManifestError, match="not shards of one --shard count.*not a shard"):
        merge_manifests([a[0], full], tmp_path / "m.parquet")
    again = tmp_path / "again.parquet"
    again.write_bytes(a[0].read_bytes())
    with pytest.raises(ManifestError, match="shard 0/2 is given twice"):
        merge_manifests([a[0], again, a[1]], tmp_path / "m.parquet")
    with pytest.raises(ManifestError, match="is given twice; give each shard manifest once"):
        merge_manifests([a[0], a[0]], tmp_path / "m.parquet")


def _with_metadata(path, target, **changes):
    table = pq.read_table(path)
    meta = {**read_metadata(path), **changes}
    pq.write_table(table.replace_schema_metadata({b"datacur": json.dumps(meta).encode()}), target)
    return target


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("format", "bench2drive", "differ in format"),
        ("roots", ["/elsewhere"], "differ in roots"),
        ("scanner_version", "0.0.1", "differ in scanner_version"),
        ("schema_version", 99, "schema version 99 is not supported"),
    ],
)
def test_shards_of_another_dataset_scanner_or_schema(dataset, tmp_path, key, value, message):
    parts = shards(dataset, tmp_path, 2)
    other = _with_metadata(parts[1], tmp_path / "other.parquet", **{key: value})
    with pytest.raises(ManifestError, match=message):
        merge_manifests([parts[0], other], tmp_path / "m.parquet")


def test_a_filtered_manifest_is_not_a_shard(dataset, tmp_path):
    parts = shards(dataset, tmp_path, 2)
    filtered = filter_manifest_file(parts[1], tmp_path / "filtered.parquet").path
    with pytest.raises(ManifestError, match="not a manifest written by datacur index .*'filter'"):
        merge_manifests([parts[0], filtered], tmp_path / "m.parquet")


def test_a_shard_task_killed_mid_write_leaves_nothing_merge_could_take_for_complete(dataset, tmp_path):
    """The shard writes to a hidden temporary file renamed only when complete; SIGKILL mid-run leaves
    that file behind (no cleanup runs), never a `.parquet` manifest, and merge refuses the temp file."""
    shard = tmp_path / "shards" / "s0.parquet"
    command = [
        sys.executable,
        "-m",
        "datacur",
        "index",
        str(dataset),
        "-o",
        str(shard),
        "--shard",
        "0/2",
        "-q",
    ]
    command += ["--workers", "1"]
    process = subprocess.Popen(command, start_new_session=True)
    deadline = time.monotonic() + 60
    temps = []
    while not temps and process.poll() is None and time.monotonic() < deadline:
        temps = list(shard.parent.glob(".s0.parquet.*.tmp")) if shard.parent.exists() else []
        time.sleep(0.002)
    os.killpg(process.pid, 9)
    process.wait()
    assert temps, "the shard finished before it could be killed"
    assert not shard.exists()
    assert sorted(shard.parent.glob("*.parquet")) == []  # what `datacur merge shards/*.parquet` sees
    with pytest.raises(ManifestError, match="not a Parquet file"):
        merge_manifests([temps[0]], tmp_path / "m.parquet")
