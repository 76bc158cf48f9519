"""A FIFO (named pipe) where a data file should be: every scanner and `validate` report it and
go on, instead of waiting forever for a writer (os.open and HDF5 block on a FIFO). Each command runs
in a subprocess with a timeout, so that a regression fails here instead of hanging the suite."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest
from factories import docs_manifests, write_route
from roach_episodes import write_dataset

from datacur.manifest import read_manifest, read_metadata
from datacur.packs.writing import export_packs

pytestmark = pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="FIFOs are POSIX")

ROUTE = "Accident/Town12_Rep0_1044_0_route0_11_27_14_03_59"


def datacur(*args) -> subprocess.CompletedProcess[str]:
    command = [sys.executable, "-m", "datacur", *map(str, args)]
    return subprocess.run(command, capture_output=True, text=True, timeout=120)


def route_errors(manifest):
    return {r["route"]: r["error"] for r in read_metadata(manifest)["routes"] if r.get("error")}


def test_a_fifo_frame_file_is_an_empty_file_row(tmp_path):
    folder = write_route(tmp_path / "data", ROUTE, frames=4)
    (folder / "measurements" / "0002.json.gz").unlink()
    os.mkfifo(folder / "measurements" / "0002.json.gz")
    out = tmp_path / "m.parquet"
    done = datacur("index", tmp_path / "data", "-o", out, "--workers", "1", "-q")
    assert done.returncode == 0, done.stderr
    row = read_manifest(out).row(2, named=True)
    assert row["frame"] == 2 and not row["valid"] and row["error_kind"] == "empty_file"
    for deep in ([], ["--deep"]):
        checked = datacur("validate", tmp_path / "data", *deep)
        assert checked.returncode == 0, checked.stderr
        assert "empty_file" in checked.stdout and "0002.json.gz" in checked.stdout


def test_a_fifo_pack_is_a_route_error(tmp_path_factory, tmp_path):
    packs = tmp_path / "packs"
    export_packs(docs_manifests(tmp_path_factory, "fifo-packs")["RAW"], packs)
    fifo, *rest = sorted(packs.rglob("*.h5"))
    fifo.unlink()
    os.mkfifo(fifo)
    out = tmp_path / "m.parquet"
    done = datacur("index", packs, "-o", out, "--workers", "1", "-q")
    assert done.returncode == 0, done.stderr
    assert route_errors(out) == {fifo.relative_to(packs).as_posix(): f"{fifo}: not a regular file"}
    assert read_manifest(out)["route"].n_unique() == len(rest)


def test_a_fifo_roach_episode_is_not_an_episode(tmp_path):
    write_dataset(tmp_path / "data", episodes=2, steps=40)
    fifo = tmp_path / "data" / "expert" / "0001.h5"
    fifo.unlink()
    os.mkfifo(fifo)
    out = tmp_path / "m.parquet"
    done = datacur("index", tmp_path / "data", "-o", out, "--format", "roach", "--workers", "1", "-q")
    assert done.returncode == 0, done.stderr
    assert [r["route"] for r in read_metadata(out)["routes"]] == ["expert/0000.h5"]
    assert route_errors(out) == {}
