"""`datacur export`: exit codes and messages."""

from __future__ import annotations

from click.testing import CliRunner
from factories import docs_manifests

from datacur.cli import cli


def run(*args):
    return CliRunner().invoke(cli, list(map(str, args)))


def test_export_writes_packs_and_prints_the_summary(tmp_path_factory, tmp_path):
    manifests = docs_manifests(tmp_path_factory, "cli-export")
    result = run("export", manifests["FILTERED"], "--format", "hdf5", "-o", tmp_path / "packs")
    assert result.exit_code == 0, result.output
    import polars as pl

    frame = pl.read_parquet(manifests["FILTERED"])
    routes, frames = frame["route"].n_unique(), frame.height
    assert result.output.startswith(f"packed {routes} routes, {frames} frames, ")
    assert (tmp_path / "packs" / "index.json").is_file()
    result = run("index", tmp_path / "packs", "-o", tmp_path / "back.parquet", "--workers", "1")
    assert result.exit_code == 0 and "0 with route errors" in result.output


def test_export_errors(tmp_path_factory, tmp_path):
    manifests = docs_manifests(tmp_path_factory, "cli-export-errors")
    result = run("export", manifests["RAW"])
    assert result.exit_code == 2 and "give the output folder with -o/--output" in result.output
    result = run("export", manifests["RAW"], "--format", "zarr", "-o", tmp_path / "p")
    assert result.exit_code == 2 and "'zarr' is not 'hdf5'" in result.output
    (tmp_path / "notes.txt").write_text("x")
    result = run("export", manifests["RAW"], "-o", tmp_path)
    assert (
        result.exit_code == 1
        and result.output.startswith("error: ")
        and "holds no index.json" in result.output
    )
    (tmp_path / "m.parquet").write_bytes(b"not parquet")
    result = run("export", tmp_path / "m.parquet", "-o", tmp_path / "q")
    assert result.exit_code == 1 and "not a Parquet file" in result.output


def test_a_damaged_manifest_exits_1_with_one_line(tmp_path_factory, tmp_path):
    """export reads with pyarrow, whose error for a damaged page is an OSError without an errno."""
    from factories import damage

    manifests = docs_manifests(tmp_path_factory, "cli-export-damaged")
    bad = damage(manifests["RAW"], tmp_path / "bad.parquet")
    result = run("export", bad, "-o", tmp_path / "packs")
    assert result.exit_code == 1, result.output
    assert result.output.startswith("error: a Parquet file cannot be read (")
    assert result.output.count("\n") == 1 and "the file is damaged" in result.output
