"""The index of a synthetic dataset accounts for every frame and every fault the generator wrote;
and of a hand-made one with any names on disk and non-finite numbers, for every frame too."""

import gzip
import json
import math
import os
import re

import polars as pl
from conftest import check_manifest
from factories import sample_measurements
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from datacur.indexing import index_dataset
from datacur.manifest import disk_path, read_manifest, read_metadata
from datacur.synth import synthesize

FAULT_ERROR_KIND = {
    "truncated_gzip": "truncated_gzip",
    "empty_file": "empty_file",
    "bad_json": "bad_json",
    "missing_measurements": "missing_file",
}


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    routes=st.integers(1, 6),
    seed=st.integers(0, 10_000),
    faults=st.booleans(),
    nested=st.sampled_from([0.0, 0.5]),
)
def test_rows_equal_frames_on_disk(tmp_path_factory, routes, seed, faults, nested):
    root = tmp_path_factory.mktemp("synthetic") / "data"
    summary = synthesize(
        root,
        routes=routes,
        seed=seed,
        faults=faults,
        frames=(12, 40),
        nested=nested,
        sensors=("rgb", "lidar"),
    )
    out = root.parent / "m.parquet"
    result = index_dataset([root], out, workers=1)
    frame = read_manifest(out)

    expected = {(r.route, f) for r in summary.routes for f in r.frame_indices}
    assert set(zip(frame["route"], frame["frame"], strict=True)) == expected
    assert frame.height == summary.frames == result.frames
    invalid = {
        (row["route"], row["frame"]): row["error_kind"]
        for row in frame.filter(~pl.col("valid")).iter_rows(named=True)
    }
    injected = {(f.route, f.frame): FAULT_ERROR_KIND[f.kind] for f in summary.faults if f.frame is not None}
    assert invalid == injected
    meta_routes = {r["route"] for r in read_metadata(out)["routes"]}
    assert meta_routes == {r.route for r in summary.routes}  # empty route folders included


def test_two_workers_write_the_same_manifest_as_one(make_dataset, tmp_path):
    root = make_dataset(routes=6, seed=3, faults=True, frames=(20, 60))
    index_dataset([root], tmp_path / "one.parquet", workers=1)
    index_dataset([root], tmp_path / "two.parquet", workers=2)
    assert read_manifest(tmp_path / "one.parquet").equals(
        read_manifest(tmp_path / "two.parquet"), null_equal=True
    )
    check_manifest(tmp_path / "two.parquet")


def test_the_manifest_holds_the_rows_each_route_scanned_alone_gives(make_dataset, tmp_path):
    """Workers read short routes in batches (one table for several, sliced, sent as one message):
    the manifest is still each route's own scan, in order, with one worker or two."""
    import pyarrow as pa

    from datacur.manifest import upgrade_schema
    from datacur.scanners.pdm_lite import SCANNER

    root = make_dataset(routes=40, seed=4, faults=True, frames=(1, 40))
    routes = SCANNER.find_routes(root)
    alone = pa.concat_tables([SCANNER.scan_route(root, route).table for route in routes])
    expected = alone.cast(upgrade_schema(alone.schema))
    infos = [SCANNER.scan_route(root, route).info for route in routes]
    for workers in (1, 2):
        out = tmp_path / f"m{workers}.parquet"
        index_dataset([root], out, workers=workers)
        assert read_manifest(out).to_arrow().cast(expected.schema).equals(expected)
        indexed = {info["route"]: info for info in read_metadata(out)["routes"]}
        for info in infos:
            assert indexed[info["route"]]["frames"] == info["frames"]
            assert indexed[info["route"]]["disk_bytes"] == info["disk_bytes"]


# --- any names on disk and non-finite numbers: every frame on disk is still a row ---------------

FRAME_FILE = {b"measurements": re.compile(rb"([0-9]+)\.json\.gz"), b"rgb": re.compile(rb"([0-9]+)\.jpg")}
LABELS = ("speed", "target_speed", "brake", "route")
a_name = st.binary(min_size=1, max_size=16).filter(
    lambda b: (
        b"/" not in b
        and b"\0" not in b
        and not b.startswith(b".")  # hidden folders are skipped
        and b not in (b"measurements", b"results.json.gz")
    )  # these would make the parent a route folder
)
a_value = st.sampled_from([math.nan, math.inf, -math.inf, 1.5])
a_frame = st.tuples(
    st.integers(0, 30),
    st.sampled_from([*LABELS, "steer", "theta", "target_point"]),
    a_value,
)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    routes=st.lists(
        st.tuples(
            a_name,
            st.lists(a_frame, max_size=4),
            st.lists(st.tuples(a_name, st.booleans()), max_size=3, unique=True),
        ),
        min_size=1,
        max_size=3,
        unique_by=lambda route: route[0],
    )
)
def test_any_names_and_non_finite_numbers_every_frame_on_disk_is_a_row(tmp_path_factory, routes):
    root = tmp_path_factory.mktemp("names") / "data"
    expected: dict[tuple[bytes, int], str | None] = {}  # (route bytes, frame) -> the non-finite label
    undecodable = 0
    for name, frames, strays in routes:
        route = b"Scenario/" + name
        folder = os.fsencode(root) + b"/" + route
        for sensor in FRAME_FILE:
            os.makedirs(folder + b"/" + sensor)
        undecodable += not _is_utf8(name)
        for frame, key, value in frames:
            document = {**sample_measurements(), key: _value_for(key, value)}
            _write(
                folder + b"/measurements/%04d.json.gz" % frame, gzip.compress(json.dumps(document).encode())
            )
            _write(folder + b"/rgb/%04d.jpg" % frame, b"\xff\xd8\xff")
            finite = not isinstance(value, float) or math.isfinite(value)
            expected[(route, frame)] = None if finite or key not in LABELS else key
        for stray, in_rgb in strays:  # any name in a sensor folder; one may even look like a frame
            sensor = b"rgb" if in_rgb else b"measurements"
            _write(folder + b"/" + sensor + b"/" + stray, b"stray")
            undecodable += not _is_utf8(stray)
            if match := FRAME_FILE[sensor].fullmatch(stray):
                expected[(route, int(match.group(1)))] = "any"  # a row, valid or not

    out = root.parent / "m.parquet"
    summary = index_dataset([root], out, workers=1)
    frame = read_manifest(out)  # written: every string is valid UTF-8
    check_manifest(out)
    rows = {(os.fsencode(disk_path(row["route"])), row["frame"]): row for row in frame.iter_rows(named=True)}
    assert set(rows) == set(expected)  # every frame index on disk is a row, under its own route
    for key, bad_label in expected.items():
        row = rows[key]
        if bad_label is None:
            assert row["valid"], row["error"]
        elif bad_label != "any":
            assert not row["valid"] and row["error_kind"] == "non_finite" and bad_label in row["error"]
    assert summary.undecodable_names == undecodable and summary.route_errors == len(routes)  # no results
    for row in frame.filter(pl.col("rgb_path").is_not_null()).iter_rows(named=True):
        assert os.path.isfile(disk_path(os.path.join(row["root"], row["rgb_path"])))


def _is_utf8(name: bytes) -> bool:
    try:
        name.decode("utf-8")
    except UnicodeDecodeError:
        return False
    return True


def _value_for(key: str, value: float):
    if key == "brake" and math.isfinite(value):
        return True
    if key in ("route", "target_point"):
        return [[1.0, value]] * 3 if key == "route" else [value, 0.0]
    return value


def _write(path: bytes, content: bytes) -> None:
    with open(path, "wb") as handle:
        handle.write(content)
