"""The manifest contract checker: passes real manifests, and names every kind of breach."""

from __future__ import annotations

import json

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from datacur.contract import check_manifest
from datacur.indexing import index_dataset


@pytest.fixture(scope="module")
def manifest(tmp_path_factory):
    from datacur.synth import synthesize

    root = tmp_path_factory.mktemp("contract") / "data"
    synthesize(root, routes=3, seed=0, faults=True, frames=(20, 30), sensors=())
    out = root.parent / "m.parquet"
    index_dataset([root], out, workers=1)
    return out


def _rewrite(source, target, table=None, metadata=None):
    """Write `source`'s table (or `table`) to `target` with `metadata` as the datacur document."""
    table = pq.read_table(source) if table is None else table
    document = json.loads(pq.read_schema(source).metadata[b"datacur"]) if metadata is None else metadata
    raw = document if isinstance(document, bytes) else json.dumps(document).encode()
    pq.write_table(table.replace_schema_metadata({b"datacur": raw}), target)
    return target


def test_an_indexed_manifest_meets_the_contract(manifest):
    assert check_manifest(manifest) == []


def test_not_parquet(tmp_path):
    path = tmp_path / "x.parquet"
    path.write_text("hello")
    assert check_manifest(path)[0].startswith("cannot read as Parquet")


def test_missing_and_mistyped_columns(manifest, tmp_path):
    table = pq.read_table(manifest).drop_columns(["town"])
    table = table.set_column(table.schema.get_field_index("frame"), "frame", table["frame"].cast(pa.string()))
    problems = check_manifest(_rewrite(manifest, tmp_path / "m.parquet", table=table))
    assert "missing column 'town'" in problems
    assert "column 'frame' has type string" in problems


def test_filtered_and_keep_all_columns(manifest):
    problems = check_manifest(manifest, filtered=True, keep_all=True)
    assert problems == [
        "filtered manifest lacks column 'keep_reason'",
        "filtered manifest lacks column 'kept'",
        "filtered manifest lacks column 'drop_reason'",
    ]


def test_kept_and_drop_reason_must_agree(manifest, tmp_path):
    table = pq.read_table(manifest)
    n = table.num_rows
    table = table.append_column("keep_reason", pa.array([None] * n, pa.string()))
    table = table.append_column("kept", pa.array([True] * n))
    table = table.append_column("drop_reason", pa.array(["skip-first"] + [None] * (n - 1), pa.string()))
    problems = check_manifest(_rewrite(manifest, tmp_path / "k.parquet", table=table), keep_all=True)
    assert problems == ["1 rows where kept and drop_reason disagree (drop_reason is null iff kept)"]


@pytest.mark.parametrize(
    ("change", "expected"),
    [
        (lambda m: m.pop("routes"), "metadata lacks 'routes'"),
        (lambda m: m.update(schema_version="1"), "schema_version should be an integer"),
        (lambda m: m.update(schema_version=99), "schema_version 99 is not one this datacur reads [1, 2]"),
        (lambda m: m.update(lineage=[]), "lineage should be a non-empty list of steps"),
        (lambda m: m.update(lineage=[{"command": "index"}]), "lineage step 0 lacks 'parameters', 'rows_out'"),
        (
            lambda m: m.update(routes=[{"status": "x"}]),
            "routes should be a list of objects, each with a 'route' key",
        ),
    ],
)
def test_metadata_problems(manifest, tmp_path, change, expected):
    document = json.loads(pq.read_schema(manifest).metadata[b"datacur"])
    change(document)
    assert check_manifest(_rewrite(manifest, tmp_path / "m.parquet", metadata=document)) == [expected]


def test_metadata_missing_or_not_json(manifest, tmp_path):
    plain = tmp_path / "plain.parquet"
    pq.write_table(pq.read_table(manifest).replace_schema_metadata({}), plain)
    assert check_manifest(plain) == ["no 'datacur' key in the Parquet key-value metadata"]
    broken = _rewrite(manifest, tmp_path / "b.parquet", metadata=b"{not json")
    assert check_manifest(broken)[0].startswith("'datacur' metadata is not JSON")


def test_duplicate_rows_and_unexplained_invalid_rows(manifest, tmp_path):
    table = pq.read_table(manifest)
    doubled = pa.concat_tables([table, table.slice(0, 2)])
    assert check_manifest(_rewrite(manifest, tmp_path / "d.parquet", table=doubled)) == [
        "2 duplicate (route, frame) rows"
    ]
    valid = pa.array([False] * table.num_rows)
    errors = pa.array([None] * table.num_rows, pa.string())
    table = table.set_column(table.schema.get_field_index("valid"), "valid", valid)
    table = table.set_column(table.schema.get_field_index("error"), "error", errors)
    problems = check_manifest(_rewrite(manifest, tmp_path / "e.parquet", table=table))
    assert problems == [f"{table.num_rows} invalid rows without an error message"]
