"""ManifestDataset: every item matches its manifest row; the dataset holds no per-row Python objects."""

from pathlib import Path

import numpy as np
import polars as pl
import pytest

from datacur.errors import ManifestError
from datacur.indexing import index_dataset
from datacur.labels import two_hot_encode
from datacur.training import ManifestDataset


@pytest.fixture(scope="module")
def manifest(tmp_path_factory):
    from datacur.synth import synthesize

    root = tmp_path_factory.mktemp("training") / "data"
    synthesize(root, routes=5, seed=3, faults=True, frames=(20, 40), sensors=("rgb", "lidar"))
    path = root.parent / "raw.parquet"
    index_dataset([root], path, workers=1)
    return path


def same(a, b) -> bool:
    if a is None or b is None:
        return a is None and b is None
    return bool(
        np.all(
            (np.asarray(a) == np.asarray(b))
            | (np.isnan(np.asarray(a, float)) & np.isnan(np.asarray(b, float)))
        )
    )


def test_items_match_the_manifest_rows(manifest):
    rows = pl.read_parquet(manifest)
    ds = ManifestDataset(manifest)
    assert len(ds) == rows.height
    labels = two_hot_encode(rows["target_speed"], rows["brake"])
    assert rows["valid"].sum() < rows.height  # the faults give invalid rows (null labels) to check too
    for i, row in enumerate(rows.iter_rows(named=True)):
        item = ds[i]
        assert item["index"] == i and item["route"] == row["route"] and item["frame"] == row["frame"]
        for name in ("speed", "target_speed", "steer", "throttle", "theta"):
            expected = np.nan if row[name] is None else row[name]
            assert same(item[name], expected), (i, name)
        assert same(item["brake"], np.nan if row["brake"] is None else row["brake"])
        points = item["checkpoints"]
        assert points.dtype == np.float32 and points.shape == (len(row["checkpoints"] or []), 2)
        assert np.allclose(points, np.asarray(row["checkpoints"] or np.zeros((0, 2)), dtype=np.float32))
        if row["target_point"] is not None:
            assert np.allclose(item["target_point"], row["target_point"])
        assert item["speed_label"].dtype == np.float32
        assert np.allclose(item["speed_label"], labels[i], equal_nan=True)
        for name in ("measurements_path", "rgb_path", "lidar_path"):
            if row[name] is None:
                assert item[name] is None
            else:
                assert item[name] == str(Path(row["root"]) / row[name])
                assert Path(item[name]).is_absolute() and Path(item[name]).is_file()


def test_columns_load_fn_and_dataframe_input(manifest, tmp_path):
    frame = pl.read_parquet(manifest)
    ds = ManifestDataset(
        frame, columns=["town", "rgb_path", "command"], load_fn=lambda item: {**item, "x": 1}
    )
    item = ds[-1]
    assert set(item) == {"index", "route", "frame", "town", "rgb_path", "command", "speed_label", "x"}
    assert item["town"] == frame["town"][-1] and item["index"] == frame.height - 1
    assert item["rgb_path"] is None or item["rgb_path"].startswith(frame["root"][-1])
    with pytest.raises(ManifestError, match="nope"):
        ManifestDataset(manifest, columns=["nope"])
    with pytest.raises(IndexError):
        ds[len(ds)]
    with pytest.raises(TypeError):
        ds[1.5]


def test_paths_come_from_the_recorded_roots_and_a_relative_root_is_refused(manifest):
    frame = pl.read_parquet(manifest)
    item = ManifestDataset(frame, columns=["lidar_path"])[0]
    assert item["lidar_path"] == str(Path(frame["root"][0]) / frame["lidar_path"][0])
    relative = frame.with_columns(root=pl.lit("data"))
    with pytest.raises(ManifestError, match="re-index"):
        ManifestDataset(relative, columns=["lidar_path"])
    ManifestDataset(relative, columns=["speed"])  # no path column asked for: no root needed
    with pytest.raises(ManifestError, match="root column"):
        ManifestDataset(frame.drop("root"), columns=["lidar_path"])


def test_a_path_that_is_not_valid_utf8_opens(tmp_path):
    """The manifest stores its undecodable bytes as \\xHH; the item holds the path on disk."""
    import os

    from factories import results, write_route

    root = tmp_path / "data"
    folder = write_route(root, "Accident/Town12_Rep0_1_0_route0_01_01_00_00_00", frames=2, results=results())
    odd = os.fsencode(folder) + b"\xff"  # the route folder renamed with a Latin-1 byte
    os.rename(os.fsencode(folder), odd)
    out = index_dataset([root], tmp_path / "m.parquet", workers=1).output
    stored = pl.read_parquet(out)["measurements_path"][0]
    assert "\\xff" in stored  # the text the manifest holds
    path = ManifestDataset(out, columns=["measurements_path"])[0]["measurements_path"]
    assert os.fsencode(path).startswith(odd) and os.path.isfile(path)
    with open(path, "rb") as handle:
        assert handle.read(2) == b"\x1f\x8b"


def test_no_python_object_per_row(manifest):
    """The fork-friendly layout: only numpy arrays (no object dtype) and tables shorter than the rows."""
    ds = ManifestDataset(manifest)
    seen = []

    def walk(value, depth=0):
        if isinstance(value, np.ndarray):
            assert value.dtype != object
            seen.append(value)
        elif isinstance(value, list | tuple):
            assert len(value) < len(ds) or depth == 0 and value is ds.columns
            for element in value:
                walk(element, depth + 1)
        elif isinstance(value, dict):
            for element in value.values():
                walk(element, depth + 1)
        elif hasattr(value, "__dict__"):
            walk(vars(value), depth + 1)

    walk(vars(ds))
    assert sum(a.size for a in seen) > len(ds)  # the data is there, in arrays
    routes = ds._route.values
    assert len(routes) == pl.read_parquet(manifest)["route"].n_unique() + 1  # one entry per route (+ null)
