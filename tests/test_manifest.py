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


def many_row_groups(path, groups: int = 5):
    """Writes `groups` row groups of tiny_frame()'s two rows through a ManifestWriter."""
    from datacur.manifest import ManifestWriter

    table = tiny_frame().to_arrow()
    with ManifestWriter(path, table.schema, row_group_size=2) as writer:
        for _ in range(groups):
            writer.write(table)
        writer.metadata = metadata()


def test_row_groups_written_behind_the_caller_keep_their_order(tmp_path):
    from datacur.manifest import ManifestWriter

    table = tiny_frame().to_arrow()
    with ManifestWriter(tmp_path / "m.parquet", table.schema, row_group_size=2) as writer:
        for frame in range(7):  # each table a row group of its own, in flight while the next comes
            writer.write(
                table.set_column(
                    table.schema.get_field_index("frame"), "frame", pa.array([frame] * 2, pa.int32())
                )
            )
        writer.metadata = metadata()
    file = pq.ParquetFile(tmp_path / "m.parquet")
    assert file.metadata.num_row_groups == 7
    assert read_manifest(tmp_path / "m.parquet")["frame"].to_list() == [f for f in range(7) for _ in range(2)]
    assert not writer_threads()


@pytest.mark.parametrize("failing_call", [1, 3])
def test_a_row_group_that_fails_to_write_fails_the_whole_write(tmp_path, monkeypatch, failing_call):
    """A write error in the writer's thread is raised (by a later write, or at the end), nothing
    is left at the output and an existing manifest there is kept."""
    path = write_manifest(tiny_frame(), tmp_path / "m.parquet", metadata())
    before = path.read_bytes()
    calls = []
    original = pq.ParquetWriter.write_table

    def flaky(self, table, *args, **kwargs):
        calls.append(table.num_rows)
        if len(calls) == failing_call:
            raise OSError(28, "No space left on device")
        return original(self, table, *args, **kwargs)

    monkeypatch.setattr(pq.ParquetWriter, "write_table", flaky)
    with pytest.raises(OutputError, match="No space left"):
        many_row_groups(path)
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["m.parquet"]
    assert not writer_threads()


def writer_threads() -> list:
    import threading

    return [thread for thread in threading.enumerate() if thread.name.startswith("manifest-writer")]


def test_an_error_of_the_caller_waits_for_the_row_group_in_flight(tmp_path, monkeypatch):
    """The caller fails while a row group is being written: the write finishes, then the temp file
    is removed (not removed under the writer's feet), and the error is the caller's."""
    import threading

    from datacur.manifest import ManifestWriter

    started, release = threading.Event(), threading.Event()
    original = pq.ParquetWriter.write_table

    def slow(self, table, *args, **kwargs):
        started.set()
        release.wait(5)
        return original(self, table, *args, **kwargs)

    monkeypatch.setattr(pq.ParquetWriter, "write_table", slow)
    table = tiny_frame().to_arrow()
    output = ManifestWriter(tmp_path / "m.parquet", table.schema, row_group_size=2)
    with pytest.raises(KeyError, match="the caller"), output as writer:
        writer.write(table)  # a full row group: handed to the thread
        assert started.wait(5)
        threading.Timer(0.2, release.set).start()
        raise KeyError("the caller")
    assert list(tmp_path.iterdir()) == []
    assert not writer_threads()
