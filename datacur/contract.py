"""Check a Parquet file against the manifest contract (docs/contract.md).

`check_manifest(path)` returns the problems it finds as sentences (an empty list means the file meets
the contract). It needs only pyarrow, reads the schema and metadata first and then just the few
columns the row checks need, so it is cheap on a 1M-row manifest. The tests run it on every manifest
a command writes; `datacur validate` builds on it.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable

import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from datacur.manifest import METADATA_KEY, REQUIRED_COLUMNS, SUPPORTED_SCHEMA_VERSIONS


def _is_points(kind: pa.DataType) -> bool:
    """A list of [x, y] points: list / large / fixed-size list whose items are pairs or floats."""
    if not (pa.types.is_list(kind) or pa.types.is_large_list(kind) or pa.types.is_fixed_size_list(kind)):
        return False
    inner = kind.value_type
    return bool(
        pa.types.is_list(inner)
        or pa.types.is_large_list(inner)
        or pa.types.is_fixed_size_list(inner)
        or pa.types.is_floating(inner)
    )


#: Required column -> the type test its Arrow type must pass (a null-typed column passes: all null).
COLUMN_TYPES: dict[str, Callable[[pa.DataType], bool]] = {
    "route": lambda t: pa.types.is_string(t) or pa.types.is_large_string(t),
    "scenario": lambda t: pa.types.is_string(t) or pa.types.is_large_string(t),
    "town": lambda t: pa.types.is_string(t) or pa.types.is_large_string(t),
    "repetition": pa.types.is_integer,
    "frame": pa.types.is_integer,
    "valid": pa.types.is_boolean,
    "error": lambda t: pa.types.is_string(t) or pa.types.is_large_string(t),
    "speed": pa.types.is_floating,
    "target_speed": pa.types.is_floating,
    "brake": pa.types.is_boolean,
    "checkpoints": _is_points,
    "route_status": lambda t: pa.types.is_string(t) or pa.types.is_large_string(t),
    "route_score": pa.types.is_floating,
}
assert set(COLUMN_TYPES) == set(REQUIRED_COLUMNS)

#: Keys the `datacur` metadata document must have.
METADATA_KEYS = ("schema_version", "datacur_version", "format", "root", "lineage", "routes")


def check_manifest(path: str | os.PathLike[str], filtered: bool = False, keep_all: bool = False) -> list[str]:
    """The ways the Parquet file at `path` breaks the manifest contract; empty when it meets it.

    `filtered` also requires `keep_reason` (a `datacur filter` output); `keep_all` requires `kept`
    and `drop_reason` (a `datacur filter --keep-all` output) and that they agree row by row.
    """
    try:
        schema = pq.read_schema(path)
    except (pa.ArrowException, OSError) as error:
        return [f"cannot read as Parquet: {error}"]
    problems = _column_problems(schema, filtered, keep_all)
    problems += _metadata_problems(schema)
    problems += _row_problems(path, schema, keep_all)
    return problems


def _column_problems(schema: pa.Schema, filtered: bool, keep_all: bool) -> list[str]:
    problems = []
    for name, type_ok in COLUMN_TYPES.items():
        if name not in schema.names:
            problems.append(f"missing column {name!r}")
            continue
        kind = schema.field(name).type
        if not (type_ok(kind) or pa.types.is_null(kind)):
            problems.append(f"column {name!r} has type {kind}")
    wanted = (["keep_reason"] if filtered else []) + (["kept", "drop_reason"] if keep_all else [])
    problems += [f"filtered manifest lacks column {name!r}" for name in wanted if name not in schema.names]
    if len(set(schema.names)) != len(schema.names):
        problems.append("duplicate column names")
    return problems


def _metadata_problems(schema: pa.Schema) -> list[str]:
    raw = (schema.metadata or {}).get(METADATA_KEY)
    if raw is None:
        return ["no 'datacur' key in the Parquet key-value metadata"]
    try:
        meta = json.loads(raw)
    except ValueError as error:
        return [f"'datacur' metadata is not JSON: {error}"]
    if not isinstance(meta, dict):
        return ["'datacur' metadata is not a JSON object"]
    problems = [f"metadata lacks {key!r}" for key in METADATA_KEYS if key not in meta]
    version = meta.get("schema_version")
    if not isinstance(version, int) or isinstance(version, bool):
        problems.append("schema_version should be an integer")
    elif version not in SUPPORTED_SCHEMA_VERSIONS:
        problems.append(
            f"schema_version {version} is not one this datacur reads {sorted(SUPPORTED_SCHEMA_VERSIONS)}"
        )
    lineage = meta.get("lineage")
    if not isinstance(lineage, list) or not lineage or not all(isinstance(s, dict) for s in lineage):
        problems.append("lineage should be a non-empty list of steps")
    else:
        for number, step in enumerate(lineage):
            missing = [key for key in ("command", "parameters", "rows_out") if key not in step]
            if missing:
                problems.append(f"lineage step {number} lacks {', '.join(map(repr, missing))}")
    routes = meta.get("routes", [])
    if not isinstance(routes, list) or not all(isinstance(r, dict) and "route" in r for r in routes):
        problems.append("routes should be a list of objects, each with a 'route' key")
    return problems


def _row_problems(path: str | os.PathLike[str], schema: pa.Schema, keep_all: bool) -> list[str]:
    columns = [c for c in ("route", "frame", "valid", "error", "kept", "drop_reason") if c in schema.names]
    if not columns:
        return []
    try:
        table = pq.read_table(path, columns=columns)
    except (pa.ArrowException, OSError) as error:
        return [f"cannot read the rows: {error}"]
    problems = []
    if {"route", "frame"} <= set(columns) and table.num_rows:
        keys = table.group_by(["route", "frame"]).aggregate([])
        if keys.num_rows != table.num_rows:
            problems.append(f"{table.num_rows - keys.num_rows} duplicate (route, frame) rows")
        for name in ("route", "frame"):
            nulls = table[name].null_count
            if nulls:
                problems.append(f"{nulls} rows with a null {name!r}")
    if {"valid", "error"} <= set(columns):
        unexplained = pc.sum(
            pc.and_(pc.invert(pc.fill_null(table["valid"], False)), pc.is_null(table["error"]))
        )
        if unexplained.as_py():
            problems.append(f"{unexplained.as_py()} invalid rows without an error message")
    if keep_all and {"kept", "drop_reason"} <= set(columns):
        kept = pc.fill_null(table["kept"], False)
        disagree = pc.sum(pc.equal(kept, pc.is_valid(table["drop_reason"]))).as_py()
        if disagree:
            problems.append(
                f"{disagree} rows where kept and drop_reason disagree (drop_reason is null iff kept)"
            )
    return problems
