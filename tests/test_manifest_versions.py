"""Manifest schema version 2 (float32 [x, y] points) and the version 1
manifests written before it: every command reads them, every writer upgrades them, `datacur index`
never copies their rows (docs/manifest.md, "Schema versions")."""

from __future__ import annotations

import gzip
import json
from pathlib import Path

import numpy as np
import polars as pl
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner
from conftest import check_manifest

from datacur.cli import cli
from datacur.filters.label_change import checkpoint_angles, label_change_mask
from datacur.indexing import index_dataset
from datacur.manifest import (
    POINT,
    POINT_V1,
    POINTS,
    SCHEMA_VERSION,
    path_expr,
    read_manifest,
    read_metadata,
    upgrade_metadata,
    upgrade_schema,
)
from datacur.packs import export_packs, read_pack

#: The [x, y] point columns of a PDM-Lite manifest: float64 in version 1, float32 in version 2.
POINT_COLUMNS = ("checkpoints", "target_point", "target_point_next", "aim_wp")
#: Their measurement keys.
KEYS = {"checkpoints": "route", **{name: name for name in POINT_COLUMNS[1:]}}


def run(*args: object) -> object:
    return CliRunner().invoke(cli, [str(arg) for arg in args])


def float64_points(manifest: Path) -> dict[str, pa.Array]:
    """The point columns of `manifest` as version 1 stored them: the float64 values of the frames'
    measurements files, read again (null where the manifest has null)."""
    frame = read_manifest(manifest)
    files = frame.select(path_expr("measurements_path", read_metadata(manifest)))["measurements_path"]
    values: dict[str, list[object]] = {column: [] for column in POINT_COLUMNS}
    for row, path in enumerate(files.to_list()):
        document = {}
        if path is not None and frame["valid"][row]:
            with gzip.open(path) as file:
                document = json.load(file)
        for column in POINT_COLUMNS:
            present = frame[column][row] is not None
            values[column].append(document[KEYS[column]] if present else None)
    return {
        column: pa.array(values[column], type=pa.list_(POINT_V1) if column == "checkpoints" else POINT_V1)
        for column in POINT_COLUMNS
    }


def write_v1(manifest: Path, target: Path) -> Path:
    """`manifest` (version 2) as datacur wrote it before version 2: float64 points (the files'
    values), zstd without byte-stream-split, `schema_version` 1."""
    table = pq.read_table(manifest)
    for column, array in float64_points(manifest).items():
        table = table.set_column(table.schema.get_field_index(column), column, array)
    document = {**read_metadata(manifest), "schema_version": 1}
    table = table.replace_schema_metadata({b"datacur": json.dumps(document).encode()})
    pq.write_table(table, target, compression="zstd", row_group_size=20_000)
    return target


@pytest.fixture(scope="module")
def manifests(tmp_path_factory) -> dict[str, Path]:
    from datacur.synth import synthesize

    folder = tmp_path_factory.mktemp("versions")
    synthesize(folder / "data", routes=6, seed=3, faults=False, frames=(30, 60), sensors=("rgb",))
    index_dataset([folder / "data"], folder / "v2.parquet", workers=1)
    return {
        "ROOT": folder / "data",
        "V2": folder / "v2.parquet",
        "V1": write_v1(folder / "v2.parquet", folder / "v1.parquet"),
    }


def encodings(path: Path) -> dict[str, set[str]]:
    """Parquet column path -> the encodings of its column chunks (all row groups)."""
    metadata = pq.ParquetFile(path).metadata
    found: dict[str, set[str]] = {}
    for group in range(metadata.num_row_groups):
        for index in range(metadata.num_columns):
            chunk = metadata.row_group(group).column(index)
            found.setdefault(chunk.path_in_schema, set()).update(chunk.encodings)
            assert chunk.compression == "ZSTD"
    return found


def test_a_new_manifest_is_version_2_with_float32_points(manifests):
    path = manifests["V2"]
    check_manifest(path)
    assert read_metadata(path)["schema_version"] == SCHEMA_VERSION == 2
    schema = pq.read_schema(path)
    assert schema.field("checkpoints").type == POINTS == pa.list_(pa.list_(pa.float32(), 2))
    assert all(schema.field(name).type == POINT for name in POINT_COLUMNS[1:])
    assert schema.field("speed").type == pa.float64()  # the other floats stay float64
    # zstd (encodings() checks every chunk), floats plain: byte-stream-split would cost polars' reads
    used = encodings(path)
    assert "BYTE_STREAM_SPLIT" not in used["checkpoints.list.element.list.element"] | used["speed"]
    assert "RLE_DICTIONARY" in used["town"]  # strings, integers and flags dictionary-encoded, as before


def test_the_version_1_fixture_is_what_datacur_wrote_before(manifests):
    schema = pq.read_schema(manifests["V1"])
    assert schema.field("checkpoints").type == pa.list_(POINT_V1) and schema.field("aim_wp").type == POINT_V1
    encodings(manifests["V1"])  # zstd, as datacur wrote them
    v1, v2 = read_manifest(manifests["V1"]), read_manifest(manifests["V2"])
    # the file's float64 values, of which version 2 stores the nearest float32
    assert v1["checkpoints"].cast(pl.List(pl.Array(pl.Float32, 2))).equals(v2["checkpoints"])
    assert not v1["checkpoints"].equals(v2["checkpoints"].cast(pl.List(pl.Array(pl.Float64, 2))))


def test_upgrade_schema_and_metadata():
    v1 = pa.schema(
        [
            pa.field("checkpoints", pa.list_(POINT_V1)),
            pa.field("wide", pa.large_list(POINT_V1)),
            pa.field("target_point", POINT_V1, nullable=False),
            pa.field("triple", pa.list_(pa.float64(), 3)),
            pa.field("speed", pa.float64()),
        ],
        metadata={b"k": b"v"},
    )
    upgraded = upgrade_schema(v1)
    assert upgraded.types == [POINTS, POINTS, POINT, pa.list_(pa.float64(), 3), pa.float64()]
    assert not upgraded.field("target_point").nullable and upgraded.metadata == {b"k": b"v"}
    assert upgrade_schema(upgraded) == upgraded
    assert upgrade_metadata({"schema_version": 1, "format": "x"}) == {"schema_version": 2, "format": "x"}
    assert upgrade_metadata({"schema_version": 99}) == {"schema_version": 99}  # not ours to rewrite


def test_a_version_1_manifest_meets_the_contract_and_every_command_reads_it(manifests, tmp_path):
    v1 = manifests["V1"]
    check_manifest(v1)
    filtered = tmp_path / "filtered.parquet"
    result = run("filter", v1, "-o", filtered)
    assert result.exit_code == 0, result.output
    assert run("weights", v1, "-o", tmp_path / "w.json").exit_code == 0
    result = run("report", v1, "--compare", filtered, "-o", tmp_path / "r.html")
    assert result.exit_code == 0, result.output
    assert (tmp_path / "r.html").stat().st_size > 0
    # the same decisions as on the version 2 manifest of the same data
    result = run("filter", manifests["V2"], "-o", tmp_path / "filtered2.parquet")
    assert result.exit_code == 0, result.output
    for name in ("route", "frame", "keep_reason"):
        assert read_manifest(filtered)[name].equals(read_manifest(tmp_path / "filtered2.parquet")[name])


@pytest.mark.parametrize(
    "command",
    [
        ["filter", "--keep-all"],
        ["split", "--by", "town", "--val", "Town12"],
        ["weights", "-o", "{tmp}/w.json", "--write-column"],
    ],
)
def test_a_command_writing_from_a_version_1_manifest_writes_version_2(manifests, tmp_path, command):
    out = tmp_path / "out.parquet"
    args = [part.replace("{tmp}", str(tmp_path)) for part in command]
    if args[0] == "weights":
        args.append(str(out))
    else:
        args += ["-o", str(out)]
    result = run(args[0], manifests["V1"], *args[1:])
    assert result.exit_code == 0, result.output
    assert read_metadata(out)["schema_version"] == SCHEMA_VERSION
    schema = pq.read_schema(out)
    assert all(
        schema.field(name).type == (POINTS if name == "checkpoints" else POINT) for name in POINT_COLUMNS
    )
    upgraded = read_manifest(out).sort("route", "frame")["checkpoints"]
    expected = read_manifest(manifests["V2"]).sort("route", "frame")["checkpoints"]
    assert upgraded.equals(expected)  # rounded to the nearest float32, as a fresh index stores them


def test_index_onto_a_version_1_manifest_reads_every_route(manifests, tmp_path):
    out = tmp_path / "m.parquet"
    out.write_bytes(manifests["V1"].read_bytes())
    summary = index_dataset([manifests["ROOT"]], out, workers=1)
    assert (summary.routes_read, summary.routes_reused, summary.rewritten) == (6, 0, True)
    assert read_metadata(out)["schema_version"] == SCHEMA_VERSION
    assert read_manifest(out).equals(read_manifest(manifests["V2"]))


def test_index_copies_no_rows_from_a_manifest_recording_version_1(manifests, tmp_path):
    """Decided by the recorded version, not by the columns: a file whose columns look like version
    2's but whose metadata says 1 is read again, not trusted."""
    out = tmp_path / "m.parquet"
    table = pq.read_table(manifests["V2"])
    document = {**read_metadata(manifests["V2"]), "schema_version": 1}
    pq.write_table(table.replace_schema_metadata({b"datacur": json.dumps(document).encode()}), out)
    summary = index_dataset([manifests["ROOT"]], out, workers=1)
    assert (summary.routes_read, summary.routes_reused) == (6, 0)
    assert read_metadata(out)["schema_version"] == SCHEMA_VERSION


def test_merge_upgrades_version_1_shards_and_refuses_a_mix(manifests, tmp_path):
    root = manifests["ROOT"]
    shards = [tmp_path / f"{index}.parquet" for index in range(2)]
    for index, path in enumerate(shards):
        result = run("index", root, "-o", path, "--shard", f"{index}/2", "--workers", "1")
        assert result.exit_code == 0, result.output
    old = [write_v1(path, tmp_path / f"{index}.v1.parquet") for index, path in enumerate(shards)]
    result = run("merge", *old, "-o", tmp_path / "merged.parquet")
    assert result.exit_code == 0, result.output
    merged = tmp_path / "merged.parquet"
    check_manifest(merged)
    assert read_metadata(merged)["schema_version"] == SCHEMA_VERSION
    assert read_manifest(merged).equals(read_manifest(manifests["V2"]))
    result = run("merge", shards[0], old[1], "-o", tmp_path / "mixed.parquet")
    assert result.exit_code == 1
    assert "differ in schema_version (2 vs 1): shards of different schema versions cannot be merged" in (
        result.output
    )
    assert not (tmp_path / "mixed.parquet").exists()


def test_a_pack_of_a_version_1_manifest_keeps_float64_and_indexes_to_version_2(manifests, tmp_path):
    export_packs(manifests["V1"], tmp_path / "packs")
    route = read_manifest(manifests["V1"])["route"][0]
    packed, _ = read_pack(next((tmp_path / "packs").rglob("*.h5")))
    assert packed.schema.field("checkpoints").type == pa.list_(POINT_V1)  # read back exactly
    assert route
    index_dataset([tmp_path / "packs"], tmp_path / "from-packs.parquet", workers=1)
    back = read_manifest(tmp_path / "from-packs.parquet").sort("route", "frame")
    assert read_metadata(tmp_path / "from-packs.parquet")["schema_version"] == SCHEMA_VERSION
    assert back["checkpoints"].equals(read_manifest(manifests["V2"]).sort("route", "frame")["checkpoints"])


def test_label_change_decisions_on_float32_points_equal_those_on_float64(tmp_path):
    """The filter computes angles from the stored values: float32 storage moves no decision here.

    30 synthetic routes (7,665 frames, 2,981 label changes): the float64 checkpoints are the
    measurements files' values read again, the float32 ones what `datacur index` stores.
    """
    from datacur.synth import synthesize

    synthesize(tmp_path / "data", routes=30, seed=0, faults=False, sensors=[])
    index_dataset([tmp_path / "data"], tmp_path / "m.parquet", workers=1)
    stored = read_manifest(tmp_path / "m.parquet")
    wide = stored.with_columns(
        checkpoints=pl.Series(float64_points(tmp_path / "m.parquet")["checkpoints"]).cast(
            pl.List(pl.Array(pl.Float64, 2))
        )
    )
    assert stored["checkpoints"].dtype == pl.List(pl.Array(pl.Float32, 2))
    # stored: each coordinate the nearest float32 of the file's value (round to nearest, not truncated)
    coordinates = np.asarray(wide["checkpoints"].explode().drop_nulls().to_list(), dtype=np.float64)
    stored_coordinates = np.asarray(stored["checkpoints"].explode().drop_nulls().to_list(), dtype=np.float32)
    assert np.array_equal(stored_coordinates, coordinates.astype(np.float32))
    narrow_mask = label_change_mask(stored).to_numpy()
    wide_mask = label_change_mask(wide).to_numpy()
    moved = int((narrow_mask != wide_mask).sum())
    assert (stored.height, int(wide_mask.sum()), moved) == (7_665, 2_981, 0)
    # how far float32 moves the angles the rule compares (degrees): far below the 0.5 threshold
    difference = np.abs(checkpoint_angles(stored) - checkpoint_angles(wide))
    assert np.nanmax(difference) < 1e-4
