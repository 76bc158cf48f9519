"""HDF5 label packs: export, the round trip through the `hdf5` scanner, and the frame reader."""

from __future__ import annotations

import json
import math

import h5py
import numpy as np
import polars as pl
import pytest
from conftest import check_manifest
from factories import docs_manifests
from roach_episodes import write_dataset

from datacur.errors import OutputError
from datacur.indexing import detect_format, index_dataset
from datacur.manifest import read_manifest, read_metadata
from datacur.packs import PackReader, export_packs, pack_name, read_labels, read_pack


@pytest.fixture(scope="module")
def manifests(tmp_path_factory):
    return docs_manifests(tmp_path_factory, "packs")


def same(a: pl.Series, b: pl.Series) -> bool:
    """Equal values, nulls in the same places, NaN equal to NaN."""
    return a.dtype == b.dtype and a.to_list() == b.to_list() or _nan_equal(a.to_list(), b.to_list())


def _nan_equal(a, b) -> bool:
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_nan_equal(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


def round_trip(manifest, tmp_path):
    summary = export_packs(manifest, tmp_path / "packs")
    assert detect_format(tmp_path / "packs") == "hdf5"
    back = tmp_path / "back.parquet"
    index_dataset([tmp_path / "packs"], back, workers=1)
    check_manifest(back)
    original = read_manifest(manifest).sort("route", "frame")
    indexed = read_manifest(back).sort("route", "frame")
    return summary, original, indexed


def test_pdm_lite_round_trip_is_identical_column_by_column(manifests, tmp_path):
    summary, original, indexed = round_trip(manifests["RAW"], tmp_path)
    assert indexed.height == original.height == summary.frames
    assert {"speed", "target_speed", "brake", "checkpoints", "valid", "target_point", "junction"} <= set(
        summary.columns
    )
    assert "rgb_path" not in summary.columns and "route" not in summary.columns
    for column in summary.columns:
        assert original[column].dtype == indexed[column].dtype, column
        assert same(original[column], indexed[column]), column
    assert indexed["route"].to_list() == original["route"].to_list()
    assert indexed["route_status"].to_list() == original["route_status"].to_list()  # from the route info
    # the packs' routes table counts the invalid frames (by kind) as the index of the raw folders did
    counts = ("invalid_frames", "error_kinds")
    routes = {r["route"]: [r[k] for k in counts] for r in read_metadata(manifests["RAW"])["routes"]}
    back = {r["route"]: [r[k] for k in counts] for r in read_metadata(tmp_path / "back.parquet")["routes"]}
    assert back == {route: routes[route] for route in back} and sum(c[0] for c in back.values()) > 0


def test_roach_round_trip_is_identical_column_by_column(tmp_path):
    write_dataset(tmp_path / "roach", episodes=2, steps=150)
    raw = tmp_path / "roach.parquet"
    index_dataset([tmp_path / "roach"], raw, workers=1)
    summary, original, indexed = round_trip(raw, tmp_path)
    assert {"carla_frame", "compass", "x", "checkpoints"} <= set(summary.columns)
    for column in summary.columns:
        assert same(original[column], indexed[column]), column
    assert (tmp_path / "packs" / "expert" / "0000.h5.h5").is_file()  # the route path, mirrored


def test_a_filtered_manifest_makes_a_filtered_pack(manifests, tmp_path):
    summary = export_packs(manifests["FILTERED"], tmp_path / "packs")
    filtered = read_manifest(manifests["FILTERED"])
    assert summary.frames == filtered.height
    assert "keep_reason" not in summary.columns  # a string: not packed
    route = filtered["route"][0]
    with h5py.File(tmp_path / "packs" / pack_name(route)) as file:
        frames = file["labels"]["frame"]
        assert frames.tolist() == filtered.filter(pl.col("route") == route)["frame"].sort().to_list()
        # One compound dataset of the per-frame columns (each keeps its manifest dtype), the padded
        # checkpoints, and the null masks: a pack's labels are one read, not one per column.
        assert set(file) <= {"labels", "checkpoints", "nulls"} and {"labels", "checkpoints"} <= set(file)
        assert file["labels"].dtype["frame"] == filtered["frame"].to_numpy().dtype
        assert file["labels"].dtype["speed"] == filtered["speed"].to_numpy().dtype
        assert file["labels"].chunks is not None and file["labels"].compression == "gzip"
        # the manifest's float type (float32 since manifest schema version 2), so the round trip is exact
        assert file["checkpoints"].dtype == np.float32 and file["checkpoints"].compression == "gzip"
        lineage = json.loads(file.attrs["lineage"])
    assert [step["command"] for step in lineage] == ["index", "filter", "export"]


def test_checkpoints_are_padded_with_the_last_point_and_counted(manifests, tmp_path):
    export_packs(manifests["RAW"], tmp_path / "packs")
    frame = read_manifest(manifests["RAW"]).filter(pl.col("valid"))
    longest = int(frame["checkpoints"].list.len().max())
    lengths = frame["checkpoints"].list.len()
    row = frame.filter((lengths > 0) & (lengths < longest)).row(0, named=True)
    with h5py.File(tmp_path / "packs" / pack_name(row["route"])) as file:
        padded, counts, frames = (
            file["checkpoints"][()],
            file["labels"]["checkpoints_count"],
            file["labels"]["frame"],
        )
        assert file.attrs["checkpoints_length"] == longest
    position = int(np.flatnonzero(frames == row["frame"])[0])
    count = len(row["checkpoints"])
    assert padded.shape[1:] == (longest, 2) and counts[position] == count
    np.testing.assert_array_equal(padded[position, :count], row["checkpoints"])
    assert 0 < count < longest
    np.testing.assert_array_equal(padded[position, count:], [row["checkpoints"][-1]] * (longest - count))


def test_read_labels_gives_the_manifest_row(manifests, tmp_path):
    export_packs(manifests["RAW"], tmp_path / "packs")
    frame = read_manifest(manifests["RAW"])
    reader = PackReader(tmp_path / "packs", max_open=2, cached_chunks=1)
    for row in frame.sample(40, seed=0).iter_rows(named=True):
        labels = reader.labels(row["route"], row["frame"])
        for key in ("speed", "target_speed", "brake", "valid", "error", "steer", "target_point"):
            value = labels[key]
            expected = row[key]
            if expected is None:
                assert value is None, key
            elif isinstance(expected, list):
                np.testing.assert_array_equal(value, expected)
            elif isinstance(expected, float) and math.isnan(expected):
                assert math.isnan(value)
            else:
                assert value == expected, key
        expected = row["checkpoints"]
        if expected is None:
            assert labels["checkpoints"] is None
        else:
            np.testing.assert_array_equal(labels["checkpoints"], np.array(expected).reshape(-1, 2))
    assert len(reader._open) <= 2
    row = frame.row(0, named=True)
    assert read_labels(tmp_path / "packs", row["route"], row["frame"])["frame"] == row["frame"]


def test_packs_carry_the_manifest_metadata(manifests, tmp_path):
    export_packs(manifests["RAW"], tmp_path / "packs")
    index = json.loads((tmp_path / "packs" / "index.json").read_text())
    assert index["datacur_packs"] == 2 and index["format"] == "pdm-lite"
    assert {p["file"] for p in index["packs"]} == {pack_name(p["route"]) for p in index["packs"]}
    table, attributes = read_pack(tmp_path / "packs" / index["packs"][0]["file"])
    assert attributes["manifest"]["roots"] == read_metadata(manifests["RAW"])["roots"]
    assert attributes["route_info"]["route"] == attributes["route"] == index["packs"][0]["route"]
    assert table.num_rows == index["packs"][0]["frames"]


def test_pack_names_mirror_the_route_and_escape_the_unsafe_parts():
    assert pack_name("Accident/Town12_Rep0_x") == "Accident/Town12_Rep0_x.h5"
    assert pack_name("../a/./b%c") == "%2E%2E/a/%2E/b%25c.h5"


def test_export_refuses_a_folder_that_is_not_a_pack_folder_and_cleans_up_stale_packs(manifests, tmp_path):
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / "thesis.tex").write_text("keep me")
    with pytest.raises(OutputError, match="is not empty and holds no index.json"):
        export_packs(manifests["RAW"], tmp_path / "busy")
    export_packs(manifests["RAW"], tmp_path / "packs")
    before = sorted(p.relative_to(tmp_path / "packs") for p in (tmp_path / "packs").rglob("*.h5"))
    export_packs(manifests["FILTERED"], tmp_path / "packs")  # fewer routes: the others disappear
    after = sorted(p.relative_to(tmp_path / "packs") for p in (tmp_path / "packs").rglob("*.h5"))
    routes = read_manifest(manifests["FILTERED"])["route"].unique().to_list()
    assert len(after) == len(routes) <= len(before)


def test_an_export_that_fails_at_its_index_leaves_a_new_folder_empty_and_a_previous_export_readable(
    manifests, tmp_path, monkeypatch
):
    from datacur.packs import writing

    write = writing.write_bytes_atomically

    def full_disk(data, path):
        if path.name == "index.json":
            raise OutputError(f"cannot write {path}: No space left on device")
        return write(data, path)

    monkeypatch.setattr(writing, "write_bytes_atomically", full_disk)
    with pytest.raises(OutputError, match="No space left on device"):
        export_packs(manifests["RAW"], tmp_path / "new")
    assert list((tmp_path / "new").iterdir()) == []  # every pack and scenario folder removed
    monkeypatch.setattr(writing, "write_bytes_atomically", write)
    export_packs(manifests["RAW"], tmp_path / "old")
    before = json.loads((tmp_path / "old" / "index.json").read_text())
    monkeypatch.setattr(writing, "write_bytes_atomically", full_disk)
    with pytest.raises(OutputError):
        export_packs(manifests["FILTERED"], tmp_path / "old")
    assert json.loads((tmp_path / "old" / "index.json").read_text()) == before  # still an export
    assert all((tmp_path / "old" / pack["file"]).is_file() for pack in before["packs"])
