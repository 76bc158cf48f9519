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


def test_a_write_that_fails_exits_1_with_one_line_and_leaves_the_folder_empty(tmp_path_factory, tmp_path):
    """A real failed write (RLIMIT_FSIZE, SIGXFSZ ignored: EFBIG, as on a full disk) after the first
    pack was written. HDF5 writing its own file crashed the interpreter at exit (SIGSEGV) after such
    an error; packs are built in memory and written by Python, so it is one line and exit 1, and
    the new folder is left empty, so that the same command can be run again."""
    import json
    import resource
    import signal
    import subprocess
    import sys

    manifests = docs_manifests(tmp_path_factory, "cli-export-full")
    reference = tmp_path / "reference"
    assert run("export", manifests["RAW"], "-o", reference).exit_code == 0
    sizes = [
        (reference / pack["file"]).stat().st_size
        for pack in json.loads((reference / "index.json").read_text())["packs"]
    ]
    limit = sizes[0] + 1  # the first pack fits, a later one does not
    assert max(sizes[1:]) > limit

    def small_files() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    packs = tmp_path / "packs"
    command = [
        sys.executable,
        "-m",
        "datacur",
        "export",
        str(manifests["RAW"]),
        "--format",
        "hdf5",
        "-o",
        str(packs),
    ]
    failed = subprocess.run(command, capture_output=True, text=True, preexec_fn=small_files)
    assert failed.returncode == 1, failed.stderr
    assert failed.stderr.startswith("error: cannot write ") and failed.stderr.endswith(": File too large\n")
    assert failed.stderr.count("\n") == 1, failed.stderr
    assert list(packs.iterdir()) == []  # the pack written first removed, and the folders made
    done = subprocess.run(command, capture_output=True, text=True)  # the same command, without the limit
    assert done.returncode == 0, done.stderr
    assert sorted(p.relative_to(packs) for p in packs.rglob("*")) == sorted(
        p.relative_to(reference) for p in reference.rglob("*")
    )
