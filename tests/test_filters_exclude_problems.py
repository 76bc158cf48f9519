"""The `exclude-problems` filter: the frames a `datacur validate -o` run names are dropped, why recorded."""

from __future__ import annotations

import polars as pl
import pytest
from factories import results, write_route

from datacur.errors import PluginError
from datacur.filtering import filter_manifest
from datacur.indexing import index_dataset
from datacur.manifest import read_manifest
from datacur.validation.run import validate

ROUTE = "Accident/Town12_Rep0_1_route0_01_01_00_00_00"
OTHER = "Accident/Town12_Rep0_2_route1_01_01_00_00_00"


@pytest.fixture
def broken(tmp_path):
    """A manifest of two routes and the problems file of a validate run on it: frame 1 of ROUTE has
    an empty rgb file and a wrong-magic lidar file, frame 3 of ROUTE lacks its rgb file (so the
    route has a frame-count mismatch too), frame 2 of OTHER has a wrong-magic lidar file."""
    root = tmp_path / "data"
    for route in (ROUTE, OTHER):
        write_route(root, route, frames=5, results=results())
    (root / ROUTE / "rgb" / "0001.jpg").write_bytes(b"")
    (root / ROUTE / "lidar" / "0001.laz").write_bytes(b"LAS?")
    (root / ROUTE / "rgb" / "0003.jpg").unlink()
    (root / OTHER / "lidar" / "0002.laz").write_bytes(b"PK\x03\x04")
    path = tmp_path / "m.parquet"
    index_dataset([root], path, workers=1)
    problems = tmp_path / "problems.parquet"
    validate(path, output=problems, workers=1)
    return read_manifest(path), problems


def decisions(frame, spec):
    kept, report = filter_manifest(frame, [spec], keep_all=True)
    dropped = kept.filter(~pl.col("kept"))
    return sorted(dropped.select("route", "frame", "drop_reason", "drop_rule").rows()), report


def test_drops_exactly_the_problem_frames_with_their_kind(broken):
    frame, problems = broken
    dropped, report = decisions(frame, f"exclude-problems:file={problems}")
    assert dropped == [
        (ROUTE, 1, "exclude-problems", "empty_file"),  # empty_file comes before bad_magic
        (ROUTE, 3, "exclude-problems", "missing_sensor"),
        (OTHER, 2, "exclude-problems", "bad_magic"),
    ]
    assert report.rows_out == frame.height - 3


def test_kinds_limit_what_counts(broken):
    frame, problems = broken
    dropped, _ = decisions(frame, f"exclude-problems:file={problems},kinds=bad_magic")
    assert dropped == [
        (ROUTE, 1, "exclude-problems", "bad_magic"),
        (OTHER, 2, "exclude-problems", "bad_magic"),
    ]


def test_routes_drops_every_frame_of_a_route_with_a_problem(broken):
    frame, problems = broken
    dropped, _ = decisions(frame, f"exclude-problems:file={problems},routes=true,kinds=frame_count_mismatch")
    assert dropped == [(ROUTE, n, "exclude-problems", "frame_count_mismatch") for n in range(5)]
    dropped, _ = decisions(frame, f"exclude-problems:file={problems},routes=true")
    assert {row[0] for row in dropped} == {ROUTE, OTHER} and len(dropped) == frame.height


def test_a_problem_file_without_frame_problems_drops_nothing(broken, tmp_path):
    frame, _ = broken
    empty = tmp_path / "empty.parquet"
    pl.DataFrame(
        schema={
            "kind": pl.String,
            "route": pl.String,
            "frame": pl.Int64,
            "file": pl.String,
            "message": pl.String,
        }
    ).write_parquet(empty)
    dropped, _ = decisions(frame, f"exclude-problems:file={empty}")
    assert dropped == []


def test_bad_parameters(broken, tmp_path):
    frame, _ = broken
    with pytest.raises(PluginError, match="needs file="):
        filter_manifest(frame, ["exclude-problems"])
    with pytest.raises(PluginError, match="no such file"):
        filter_manifest(frame, [f"exclude-problems:file={tmp_path / 'nope.parquet'}"])
    with pytest.raises(PluginError, match="expected one of contract, "):
        filter_manifest(frame, [f"exclude-problems:file={tmp_path / 'm.parquet'},kinds=broken"])
    other = tmp_path / "other.parquet"
    pl.DataFrame({"route": [ROUTE]}).write_parquet(other)
    with pytest.raises(PluginError, match="lacks column"):
        filter_manifest(frame, [f"exclude-problems:file={other}"])
    text = tmp_path / "notes.txt"
    text.write_text("x")
    with pytest.raises(PluginError, match="cannot read"):
        filter_manifest(frame, [f"exclude-problems:file={text}"])
