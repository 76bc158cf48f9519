"""The test data builders of tests/factories.py meet the manifest contract."""

from __future__ import annotations

import polars as pl
from conftest import check_manifest
from factories import STRAIGHT, manifest, route_rows, synthetic, write

from datacur.manifest import read_manifest


def test_hand_built_manifest_meets_the_contract(tmp_path):
    frame = manifest(
        route_rows(frames=3), route_rows("Accident/Town13_Rep1_7_route1", frames=2, valid=[True, False])
    )
    path = write(frame, tmp_path / "m.parquet")
    check_manifest(path)
    back = read_manifest(path)
    assert back["checkpoints"][0].to_list() == STRAIGHT
    assert back.filter(~pl.col("valid"))["error"].to_list() == ["measurements/0000.json.gz: bad gzip"]
    assert back["town"].unique().sort().to_list() == ["Town12", "Town13"]


def test_synthetic_manifest_meets_the_contract(tmp_path):
    frame = synthetic(routes=5, frames=50)
    check_manifest(write(frame, tmp_path / "s.parquet"))
    lengths = frame["checkpoints"].list.len()
    assert lengths.min() < 10 < lengths.max()
    assert frame["valid"].sum() < frame.height
