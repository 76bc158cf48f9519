"""The index of a synthetic dataset accounts for every frame and every fault the generator wrote."""

import polars as pl
from conftest import check_manifest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from datacur.indexing import index_dataset
from datacur.manifest import read_manifest, read_metadata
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
