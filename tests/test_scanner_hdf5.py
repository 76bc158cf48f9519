"""The `hdf5` scanner on bad input: foreign .h5 files, other pack versions, truncated packs."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest
from conftest import check_manifest
from factories import docs_manifests

from datacur.errors import ScanError
from datacur.indexing import index_dataset
from datacur.manifest import read_manifest, read_metadata
from datacur.packs import PackError, PackReader, export_packs, read_pack


@pytest.fixture
def packs(tmp_path_factory, tmp_path):
    manifests = docs_manifests(tmp_path_factory, "bad-packs")
    export_packs(manifests["RAW"], tmp_path / "packs")
    return tmp_path / "packs"


def some_packs(folder):
    return sorted(folder.rglob("*.h5"))


def route_errors(manifest):
    return {r["route"]: r["error"] for r in read_metadata(manifest)["routes"] if r.get("error")}


def test_foreign_h5_other_version_and_truncated_pack_are_route_errors(packs, tmp_path):
    first, second, *rest = some_packs(packs)
    with h5py.File(packs / "stray.h5", "w") as file:
        file["data"] = np.zeros(3)
    with h5py.File(first, "a") as file:
        file.attrs["datacur_pack"] = 99
    with open(second, "r+b") as handle:
        handle.truncate(second.stat().st_size // 3)
    out = tmp_path / "m.parquet"
    summary = index_dataset([packs], out, workers=1)
    assert summary.route_errors == 3 and summary.routes == len(rest) + 3
    check_manifest(out)
    errors = route_errors(out)
    assert "stray.h5: not a datacur label pack (no 'datacur_pack' attribute)" in errors["stray.h5"]
    assert (
        "label pack schema version 99 is not supported (supported: 2)"
        in errors[first.relative_to(packs).as_posix()]
    )
    assert str(second) in errors[second.relative_to(packs).as_posix()]
    indexed = read_manifest(out)["route"].unique().to_list()
    assert len(indexed) == len(rest)


def test_a_pack_of_the_per_column_layout_is_another_schema_version(tmp_path):
    # Schema version 1 (one dataset per column under columns/, one null mask each under nulls/).
    with h5py.File(tmp_path / "old.h5", "w") as file:
        file.attrs["datacur_pack"] = 1
        file["columns/frame"] = np.arange(3)
        file["columns/speed"] = np.zeros(3, dtype=np.float32)
        file["nulls/speed"] = np.zeros(3, dtype=bool)
    message = r"old\.h5: label pack schema version 1 is not supported \(supported: 2\); re-export it"
    with pytest.raises(PackError, match=message):
        read_pack(tmp_path / "old.h5")


def test_reading_a_foreign_file_names_it(tmp_path):
    with h5py.File(tmp_path / "other.h5", "w") as file:
        file["x"] = np.zeros(2)
    with pytest.raises(PackError, match=r"other\.h5: not a datacur label pack"):
        read_pack(tmp_path / "other.h5")
    (tmp_path / "junk.h5").write_bytes(b"\x89HDF\r\n\x1a\nrest")
    with pytest.raises(PackError, match=r"junk\.h5: cannot be read as HDF5"):
        read_pack(tmp_path / "junk.h5")
    with pytest.raises(PackError, match=r"missing\.h5: no such pack file$"):
        read_pack(tmp_path / "missing.h5")


def test_reader_errors_name_the_pack_and_the_frame(packs):
    reader = PackReader(packs)
    route = next(iter(reader.files))
    with pytest.raises(PackError, match="no frame 999999 in route"):
        reader.labels(route, 999_999)
    with pytest.raises(PackError, match="no pack for route 'nope'"):
        reader.labels("nope", 0)
    with pytest.raises(PackError, match="not a datacur pack index"):
        PackReader(packs / "missing")


def test_a_folder_without_index_is_refused_with_what_to_do(tmp_path):
    (tmp_path / "x").mkdir()
    (tmp_path / "x" / "a.h5").write_bytes(b"")
    with pytest.raises(ScanError, match="no datacur index.json; not a folder of label packs"):
        index_dataset([tmp_path / "x"], tmp_path / "m.parquet", fmt="hdf5", workers=1)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda index: b"", "index.json: not JSON (empty or truncated?)"),
        (lambda index: b"[1]", "index.json: not a datacur pack index (no 'datacur_packs' key)"),
        (lambda index: json.dumps({"datacur_packs": 2}).encode(), "index.json: no 'arrow_schema' text"),
        (
            lambda index: json.dumps(index | {"arrow_schema": "!!"}).encode(),
            "index.json: 'arrow_schema' cannot be decoded (",
        ),
        (
            lambda index: json.dumps(index | {"arrow_schema": "aGVsbG8="}).encode(),
            "index.json: 'arrow_schema' cannot be decoded (",
        ),
        (lambda index: json.dumps(index | {"fps": "4"}).encode(), "index.json: 'fps' is '4', not a number"),
    ],
)
def test_a_damaged_index_json_is_one_error_naming_it(packs, tmp_path, change, message):
    """Not a KeyError or binascii.Error traceback: what is wrong, in which file, and what to do."""
    index_path = packs / "index.json"
    index_path.write_bytes(change(json.loads(index_path.read_text())))
    with pytest.raises(ScanError) as raised:
        index_dataset([packs], tmp_path / "m.parquet", fmt="hdf5", workers=1)
    text = str(raised.value)
    assert text.startswith(str(index_path)) and message in text and "\n" not in text
    assert "re-export the packs with `datacur export MANIFEST --format hdf5 -o FOLDER`" in text
    assert not (tmp_path / "m.parquet").exists()
