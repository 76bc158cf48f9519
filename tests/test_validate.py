"""datacur.validation: every problem kind on hand-built route folders, manifest and root input."""

from __future__ import annotations

import gzip
import json
import shutil

import polars as pl
import pyarrow.parquet as pq
import pytest
from factories import manifest, results, route_rows, write, write_json_gz, write_route

from datacur.errors import ManifestError, OutputError
from datacur.indexing import index_dataset
from datacur.synth.writing import PLACEHOLDER
from datacur.validation import PROBLEM_COLUMNS, PROBLEM_KINDS
from datacur.validation import run as validation_run
from datacur.validation.files import check_file
from datacur.validation.run import validate

ROUTE = "Accident/Town12_Rep0_1_route0_01_01_00_00_00"
OTHER = "Accident/Town12_Rep0_2_route1_01_01_00_00_00"


def dataset(tmp_path, frames=5, placeholders=False):
    """Two clean routes with rgb and lidar; with `placeholders`, sensor files that decode (--deep)."""
    root = tmp_path / "data"
    for route in (ROUTE, OTHER):
        folder = write_route(root, route, frames=frames, results=results())
        if placeholders:
            for index in range(frames):
                (folder / "rgb" / f"{index:04d}.jpg").write_bytes(PLACEHOLDER[".jpg"])
                (folder / "lidar" / f"{index:04d}.laz").write_bytes(PLACEHOLDER[".laz"])
    return root


def rows(result, kind=None):
    table = result.problems if kind is None else result.problems.filter(pl.col("kind") == kind)
    return table.select("kind", "route", "frame").rows()


def test_a_clean_dataset_has_no_problems(tmp_path):
    root = dataset(tmp_path, placeholders=True)
    for deep in (False, True):
        result = validate(root, deep=deep, workers=1)
        assert result.problems.is_empty()
        assert (result.routes, result.frames, result.files) == (2, 10, 30)
        assert "no problems found" in result.format()


def test_zero_byte_png_wrong_magic_and_unreadable_files(tmp_path):
    root = dataset(tmp_path)
    folder = root / ROUTE
    (folder / "bev_semantics_augmented").mkdir()
    for index in range(5):
        (folder / "bev_semantics_augmented" / f"{index:04d}.png").write_bytes(PLACEHOLDER[".png"])
    (folder / "bev_semantics_augmented" / "0003.png").write_bytes(b"")  # carla_garage#28
    (folder / "rgb" / "0001.jpg").write_bytes(b"GIF89a..")
    (folder / "lidar" / "0004.laz").unlink()
    (folder / "lidar" / "0004.laz").mkdir()  # a folder where the file should be
    result = validate(root, workers=1)
    assert rows(result) == [
        (
            "bad_magic",
            ROUTE,
            1,
        ),
        ("empty_file", ROUTE, 3),
        ("unreadable", ROUTE, 4),
    ]
    by_kind = {row["kind"]: row for row in result.problems.to_dicts()}
    assert by_kind["empty_file"]["file"] == str(folder / "bev_semantics_augmented" / "0003.png")
    assert by_kind["empty_file"]["message"] == "empty file (0 bytes)"
    assert by_kind["bad_magic"]["message"] == "starts with 47 49 46 38 39 61 2E 2E, not FF D8 FF (.jpg)"


def test_missing_file_after_indexing_on_a_manifest(tmp_path):
    root = dataset(tmp_path)
    path = tmp_path / "m.parquet"
    index_dataset([root], path, workers=1)
    (root / OTHER / "rgb" / "0002.jpg").unlink()
    result = validate(path, workers=1)
    assert rows(result) == [("missing_file", OTHER, 2)]
    assert result.problems["file"][0] == str(root / OTHER / "rgb" / "0002.jpg")


def test_sensor_folders_that_disagree(tmp_path):
    root = dataset(tmp_path)
    (root / ROUTE / "rgb" / "0003.jpg").unlink()  # measurements without rgb
    (root / OTHER / "measurements" / "0001.json.gz").unlink()  # rgb and lidar without measurements
    result = validate(root, workers=1)
    assert rows(result) == [
        ("frame_count_mismatch", ROUTE, None),
        ("missing_sensor", ROUTE, 3),
        ("frame_count_mismatch", OTHER, None),
        ("frame_count_mismatch", OTHER, None),
        ("missing_measurements", OTHER, 1),
    ]
    messages = result.problems["message"].to_list()
    assert messages[0] == "rgb has 4 frames, measurements 5"
    assert messages[1] == "no rgb file (rgb has 4 of the route's 5 frames)"
    assert messages[2:4] == ["rgb has 5 frames, measurements 4", "lidar has 5 frames, measurements 4"]
    assert messages[4] == "no measurements file (frame seen in rgb, lidar)"


def test_a_sensor_the_route_never_recorded_is_no_problem(tmp_path):
    root = dataset(tmp_path)
    shutil.rmtree(root / OTHER / "rgb")
    assert validate(root, workers=1).problems.is_empty()


def test_gaps_in_the_frame_indices(tmp_path):
    root = dataset(tmp_path, frames=8)
    for folder, suffix in (("measurements", ".json.gz"), ("rgb", ".jpg"), ("lidar", ".laz")):
        for index in (0, 3, 4, 6):
            (root / ROUTE / folder / f"{index:04d}{suffix}").unlink()
    result = validate(root, workers=1)
    assert rows(result) == [("frame_gap", ROUTE, 0), ("frame_gap", ROUTE, 3), ("frame_gap", ROUTE, 6)]
    assert result.problems["message"].to_list() == [
        "frame 0 missing from every folder",
        "frames 3-4 missing from every folder (2 frames)",
        "frame 6 missing from every folder",
    ]


def test_invalid_frames_and_route_errors(tmp_path):
    root = dataset(tmp_path, placeholders=True)
    measurements = root / ROUTE / "measurements" / "0002.json.gz"
    measurements.write_bytes(measurements.read_bytes()[:30])  # gzip magic, stream cut short
    (root / OTHER / "results.json.gz").unlink()
    result = validate(root, workers=1)
    assert rows(result) == [("invalid_frame", ROUTE, 2), ("route_error", OTHER, None)]
    assert "truncated gzip" in result.problems["message"][0]
    assert result.problems["message"][1] == "no results.json.gz"
    # --deep finds the file itself broken: the frame is listed once, with the file check's kind
    deep = validate(root, deep=True, workers=1)
    assert rows(deep) == [("truncated_gzip", ROUTE, 2), ("route_error", OTHER, None)]


def test_deep_decodes_gzip_json_and_image_headers(tmp_path):
    root = dataset(tmp_path, placeholders=True)
    folder = root / ROUTE
    (folder / "boxes").mkdir()
    for index in range(5):
        write_json_gz(folder / "boxes" / f"{index:04d}.json.gz", [])
    (folder / "boxes" / "0000.json.gz").write_bytes(gzip.compress(b"[{'not': json"))
    (folder / "boxes" / "0001.json.gz").write_bytes(gzip.compress(b"[]")[:-6])
    (folder / "boxes" / "0002.json.gz").write_bytes(b"\x1f\x8b" + b"\x00" * 20)
    (folder / "rgb" / "0003.jpg").write_bytes(PLACEHOLDER[".jpg"][:-2])  # no end-of-image marker
    (folder / "lidar" / "0004.laz").write_bytes(PLACEHOLDER[".laz"][:100])
    assert validate(root, workers=1).problems.is_empty()  # the first bytes are all right
    result = validate(root, deep=True, workers=1)
    assert rows(result) == [
        ("bad_json", ROUTE, 0),
        ("truncated_gzip", ROUTE, 1),
        ("bad_gzip", ROUTE, 2),
        ("bad_image", ROUTE, 3),
        ("bad_lidar", ROUTE, 4),
    ]
    assert result.deep and "deep check" in result.format()


def test_deep_image_checks(tmp_path):
    png, jpeg = PLACEHOLDER[".png"], PLACEHOLDER[".jpg"]
    cases = {
        "ok.png": (png, None),
        "cut.png": (png[:-12], "bad_image"),  # no IEND
        "crc.png": (png[:29] + b"\x00" + png[30:], "bad_image"),
        "ok.jpg": (jpeg, None),
        "segment.jpg": (jpeg[:8] + b"\xff\xd9", "bad_image"),  # the APP0 segment runs past the end
        "empty.png": (b"", "empty_file"),
    }
    for name, (data, kind) in cases.items():
        (tmp_path / name).write_bytes(data)
        problem = check_file(str(tmp_path / name), deep=True)
        assert (problem[0] if problem else None) == kind, name
    assert check_file(str(tmp_path / "absent.png")) == ("missing_file", "file not found")


def test_a_manifest_is_checked_against_the_contract_first(tmp_path):
    frame = manifest(route_rows(ROUTE, frames=3)).drop("brake")
    path = write(frame, tmp_path / "m.parquet")
    result = validate(path, workers=1)
    assert rows(result) == [("contract", None, None)]
    assert result.problems["message"][0] == "missing column 'brake'"


def test_not_a_manifest(tmp_path):
    text = tmp_path / "notes.txt"
    text.write_text("hello")
    with pytest.raises(ManifestError, match="not a Parquet file"):
        validate(text)
    plain = tmp_path / "plain.parquet"
    pl.DataFrame({"a": [1]}).write_parquet(plain)
    with pytest.raises(ManifestError, match="without datacur metadata"):
        validate(plain)


def test_output_is_parquet_readable_with_pyarrow(tmp_path):
    root = dataset(tmp_path)
    (root / ROUTE / "rgb" / "0001.jpg").write_bytes(b"")
    out = tmp_path / "out" / "problems.parquet"
    result = validate(root, output=out, workers=1)
    table = pq.read_table(out)
    assert table.column_names == list(PROBLEM_COLUMNS)
    assert table.to_pylist() == result.problems.to_dicts()
    metadata = json.loads(table.schema.metadata[b"datacur_validate"])
    assert metadata["counts"] == {"empty_file": 1} and metadata["deep"] is False
    assert result.output == out


def test_the_output_never_replaces_the_manifest(tmp_path):
    path = tmp_path / "m.parquet"
    index_dataset([dataset(tmp_path)], path, workers=1)
    with pytest.raises(OutputError, match="exists and is not a datacur problem table"):
        validate(path, output=path)


def test_worker_processes_find_the_same_problems(tmp_path, monkeypatch):
    root = dataset(tmp_path, frames=12)
    (root / ROUTE / "rgb" / "0001.jpg").write_bytes(b"")
    (root / OTHER / "lidar" / "0011.laz").write_bytes(b"XXXX")
    alone = validate(root, workers=1)
    monkeypatch.setattr(validation_run, "FILES_PER_TASK", 7)  # 72 files: 11 tasks for 2 workers
    together = validate(root, workers=2)
    assert together.problems.equals(alone.problems)
    assert rows(together) == [("empty_file", ROUTE, 1), ("bad_magic", OTHER, 11)]


def test_counts_follow_the_kind_order():
    assert list(PROBLEM_KINDS)[:2] == ["contract", "route_error"]
    assert len(set(PROBLEM_KINDS)) == len(PROBLEM_KINDS)


def test_a_bench2drive_clip_uses_anno_as_its_measurements(tmp_path):
    from test_scanner_bench2drive import CLIP, write_clip

    folder = write_clip(tmp_path / "b2d", [(float(i), 0.0, 0.0, 5.0) for i in range(6)])
    (folder / "camera" / "rgb_front" / "00004.jpg").unlink()
    (folder / "anno" / "00005.json.gz").unlink()
    (folder / "camera" / "rgb_front" / "00002.jpg").write_bytes(b"\x89PNG\r\n\x1a\n")
    result = validate(tmp_path / "b2d", workers=1)
    assert rows(result) == [  # 5 anno and 5 rgb_front files: no frame-count mismatch
        ("bad_magic", CLIP, 2),
        ("missing_sensor", CLIP, 4),
        ("missing_measurements", CLIP, 5),
    ]
    assert result.problems["message"][1] == "no rgb_front file (rgb_front has 5 of the route's 6 frames)"
    assert result.problems["message"][2] == "no anno file (frame seen in rgb_front)"


def test_progress_follows_the_routes_indexed_then_the_files_checked(tmp_path, monkeypatch):
    root = dataset(tmp_path, frames=12)
    monkeypatch.setattr(validation_run, "FILES_PER_TASK", 7)  # 72 files: 11 tasks
    calls: list[tuple[str, int, int]] = []
    result = validate(root, workers=2, progress=lambda *call: calls.append(call))
    units = [unit for unit, _, _ in calls]
    assert units == sorted(units, key=["route", "file"].index)  # every route call before any file call
    routes = [(done, total) for unit, done, total in calls if unit == "route"]
    files = [(done, total) for unit, done, total in calls if unit == "file"]
    assert routes[-1] == (2, 2) and files[-1] == (result.files, result.files)
    assert [done for done, _ in files] == sorted(done for done, _ in files) and len(files) > 1
    manifest_calls: list[tuple[str, int, int]] = []
    index_dataset([root], tmp_path / "m.parquet", workers=1)
    validate(tmp_path / "m.parquet", workers=1, progress=lambda *call: manifest_calls.append(call))
    assert {unit for unit, _, _ in manifest_calls} == {"file"}  # a manifest is not indexed


def test_the_step_bars_follow_each_other():
    from datacur.cli.progress import StepProgress

    with StepProgress(quiet=True) as progress:
        progress("route", 1, 2)
        first = progress.bar
        progress("route", 2, 2)
        assert progress.bar is first and first is not None and first.unit == "route"
        progress("file", 5, 10)
        assert progress.bar is not first and progress.bar is not None and progress.bar.unit == "file"
        assert not progress.bar.frames and not progress.bar.enabled  # quiet: nothing is drawn
