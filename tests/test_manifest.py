import json

import polars as pl
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from conftest import check_manifest

from datacur.errors import ManifestError, OutputError
from datacur.manifest import (
    SCHEMA_VERSION,
    lineage_step,
    new_metadata,
    read_manifest,
    read_metadata,
    require_columns,
    scan_manifest,
    with_lineage,
    write_manifest,
)


def tiny_frame() -> pl.DataFrame:
    return pl.DataFrame(
        {
            "route": ["S/Town01_Rep0_a", "S/Town01_Rep0_a"],
            "scenario": ["S", "S"],
            "town": ["Town01", "Town01"],
            "repetition": [0, 0],
            "frame": [0, 1],
            "valid": [True, False],
            "error": [None, "bad JSON"],
            "speed": [1.0, None],
            "target_speed": [2.0, None],
            "brake": [False, None],
            "checkpoints": [[[1.0, 0.0], [2.0, 0.0]], None],
            "route_status": ["Perfect", "Perfect"],
            "route_score": [100.0, 100.0],
        },
        schema_overrides={"checkpoints": pl.List(pl.Array(pl.Float64, 2))},
    )


def metadata() -> dict:
    step = lineage_step("index", {"roots": ["x"]}, None, 2)
    return new_metadata("pdm-lite", ["x"], 4.0, [{"route": "S/Town01_Rep0_a", "frames": 2}], [step])


def test_round_trip_keeps_rows_types_and_metadata(tmp_path):
    path = write_manifest(tiny_frame(), tmp_path / "m.parquet", metadata())
    back = read_manifest(path)
    assert back.equals(
        tiny_frame().with_columns(pl.col("repetition", "frame").cast(pl.Int64)), null_equal=True
    )
    meta = read_metadata(path)
    assert meta["schema_version"] == SCHEMA_VERSION and meta["routes"][0]["frames"] == 2
    assert scan_manifest(path).filter(pl.col("valid")).collect().height == 1
    check_manifest(path)


def test_plain_readers_need_no_datacur(tmp_path):
    path = write_manifest(tiny_frame(), tmp_path / "m.parquet", metadata())
    table = pq.read_table(path)
    assert pa.types.is_string(table.schema.field("route").type)  # not large_string
    assert json.loads(table.schema.metadata[b"datacur"])["format"] == "pdm-lite"
    import pandas as pd

    assert len(pd.read_parquet(path)) == 2


def test_not_a_manifest_is_a_clear_error(tmp_path):
    text = tmp_path / "notes.parquet"
    text.write_text("hello")
    with pytest.raises(ManifestError, match="not a Parquet file"):
        read_manifest(text)
    plain = tmp_path / "plain.parquet"
    pq.write_table(pa.table({"a": [1]}), plain)
    with pytest.raises(ManifestError, match="without datacur metadata"):
        read_metadata(plain)
    with pytest.raises(ManifestError, match="no such manifest"):
        read_metadata(tmp_path / "absent.parquet")


def test_unknown_schema_version_is_refused(tmp_path):
    path = write_manifest(tiny_frame(), tmp_path / "m.parquet", {**metadata(), "schema_version": 99})
    with pytest.raises(ManifestError, match="schema version 99 is not supported"):
        read_manifest(path)


def test_failed_write_leaves_no_partial_file_and_keeps_the_old_one(tmp_path):
    path = write_manifest(tiny_frame(), tmp_path / "m.parquet", metadata())
    before = path.read_bytes()
    with pytest.raises(ValueError):  # NaN is not JSON: the write fails at the very end
        write_manifest(tiny_frame(), path, {**metadata(), "bad": float("nan")})
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["m.parquet"]


def test_unwritable_output_is_an_output_error(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(OutputError, match="cannot write"):
        write_manifest(tiny_frame(), blocker / "m.parquet", metadata())


def test_lineage_is_appended_not_mutated():
    meta = metadata()
    step = lineage_step("filter", {"seed": 0}, 2, 1)
    out = with_lineage(meta, step)
    assert len(meta["lineage"]) == 1 and out["lineage"][-1]["command"] == "filter"


def test_require_columns_names_every_missing_column():
    with pytest.raises(ManifestError, match="target_speed, brake"):
        require_columns(["route"], ["route", "target_speed", "brake"], "the label-change filter")


def test_written_files_get_ordinary_permissions(tmp_path):
    import os

    mask = os.umask(0o022)
    try:
        path = write_manifest(tiny_frame(), tmp_path / "m.parquet", metadata())
    finally:
        os.umask(mask)
    assert path.stat().st_mode & 0o777 == 0o644  # not mkstemp's 0600


def test_a_file_that_is_not_a_manifest_is_never_replaced(tmp_path):
    notes = tmp_path / "notes.parquet"
    notes.write_text("my notes")
    with pytest.raises(OutputError, match="exists and is not a datacur manifest"):
        write_manifest(tiny_frame(), notes, metadata())
    assert notes.read_text() == "my notes"
    plain = tmp_path / "plain.parquet"
    pq.write_table(pa.table({"a": [1]}), plain)
    with pytest.raises(OutputError, match="not a datacur manifest"):
        write_manifest(tiny_frame(), plain, metadata())
    path = write_manifest(tiny_frame(), tmp_path / "m.parquet", metadata())
    write_manifest(tiny_frame().head(1), path, metadata())  # a manifest is replaced
    assert read_manifest(path).height == 1


def test_path_expr_joins_the_root_of_each_row():
    from datacur.manifest import path_expr

    frame = pl.DataFrame(
        {"root": ["/data/a", "/data/b", "/data/b"], "rgb_path": ["r/rgb/0000.jpg", None, "s/rgb/0001.jpg"]}
    )
    one = new_metadata("pdm-lite", ["/data/a/"], 4.0, [], [])
    assert frame.select(path_expr("rgb_path", one))["rgb_path"].to_list() == [
        "/data/a/r/rgb/0000.jpg",
        None,
        "/data/a/s/rgb/0001.jpg",
    ]
    several = new_metadata("pdm-lite", ["/data/a", "/data/b"], 4.0, [], [])
    assert frame.select(path_expr("rgb_path", several))["rgb_path"].to_list() == [
        "/data/a/r/rgb/0000.jpg",
        None,
        "/data/b/s/rgb/0001.jpg",
    ]
    with pytest.raises(ManifestError, match="re-index it"):
        path_expr("rgb_path", new_metadata("pdm-lite", ["data"], 4.0, [], []))


def test_disk_path_is_exported():
    import datacur

    assert datacur.disk_path("a/\\xff") == "a/\udcff" and datacur.path_expr is not None
