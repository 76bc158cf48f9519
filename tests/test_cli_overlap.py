"""`datacur overlap A B`: exit 0 when no route is in both, 1 when any (like diff), 2 on usage errors."""

import polars as pl
import pytest
from click.testing import CliRunner

from datacur.cli import cli
from datacur.manifest import write_manifest


def manifest(tmp_path, name, routes, kept=None):
    frame = pl.DataFrame(
        {
            "route": [r for r, n in routes for _ in range(n)],
            "frame": [f for _, n in routes for f in range(n)],
        },
        schema={"route": pl.String, "frame": pl.Int32},
    )
    if kept is not None:
        frame = frame.with_columns(kept=pl.Series(kept))
    return write_manifest(frame, tmp_path / name, {"schema_version": 1, "lineage": []})


def run(*args):
    return CliRunner().invoke(cli, ["overlap", *map(str, args)])


def test_exit_0_without_overlap(tmp_path):
    result = run(manifest(tmp_path, "a.parquet", [("r1", 2)]), manifest(tmp_path, "b.parquet", [("r2", 3)]))
    assert result.exit_code == 0, result.output
    assert "no overlap" in result.output


def test_exit_1_with_overlap_lists_routes_and_frames(tmp_path):
    a = manifest(tmp_path, "a.parquet", [("r1", 2), ("Town13/r9", 4)])
    b = manifest(tmp_path, "b.parquet", [("Town13/r9", 3), ("r3", 1)])
    result = run(a, b)
    assert result.exit_code == 1, result.output
    assert "1 route and 3 frames in both" in result.output and "Town13/r9" in result.output
    assert "error" not in result.output


def test_a_keep_all_manifest_counts_only_its_kept_rows(tmp_path):
    a = manifest(tmp_path, "a.parquet", [("r1", 2), ("r2", 2)], kept=[True, True, False, False])
    b = manifest(tmp_path, "b.parquet", [("r2", 2)])
    assert run(a, b).exit_code == 0


def test_a_split_of_one_manifest_does_not_overlap_and_the_manifest_overlaps_itself(tmp_path):
    a = manifest(tmp_path, "a.parquet", [("r1", 2), ("r2", 2), ("r3", 1)])
    assert run(a, a).exit_code == 1
    split = CliRunner().invoke(cli, ["split", str(a), "--val", "r2", "-o", str(tmp_path / "s.parquet")])
    assert split.exit_code == 0, split.output
    rows = pl.read_parquet(tmp_path / "s.parquet")
    meta = {"schema_version": 1, "lineage": []}
    train = write_manifest(rows.filter(pl.col("split") == "train"), tmp_path / "train.parquet", meta)
    val = write_manifest(rows.filter(pl.col("split") == "val"), tmp_path / "val.parquet", meta)
    assert run(train, val).exit_code == 0


@pytest.mark.parametrize("problem", ["missing", "not a manifest"])
def test_bad_inputs(tmp_path, problem):
    a = manifest(tmp_path, "a.parquet", [("r1", 1)])
    if problem == "missing":
        result = run(a, tmp_path / "nope.parquet")
        assert result.exit_code == 2
    else:
        bad = tmp_path / "bad.parquet"
        bad.write_text("x")
        result = run(a, bad)
        assert result.exit_code == 1 and result.output.startswith("error: ")
