"""Reading route records from the inputs `datacur metrics` accepts (docs/metrics.md).

- a dataset root: the `results.json.gz` of each route folder below it (PDM-Lite layout);
- a manifest: its metadata's `routes` table (counts and route length, no messages);
- a CARLA leaderboard checkpoint JSON (`{"_checkpoint": {"records": [...]}, "entry_status": ...}`),
  a Bench2Drive `merged.json` (the same records plus `scenario_name`, `town_name`, `weather_id`),
  or a single route record (a results.json.gz, gzipped or not).

Every reader yields plain dicts with the keys of RECORD_SCHEMA; `records_frame` makes the table.
"""

from __future__ import annotations

import os
from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import orjson
import polars as pl

from datacur.metrics.scoring import MetricsError
from datacur.route_records import json_number, json_object, record_problems
from datacur.scanners.reading import GZIP_MAGIC, FrameFileError, gunzip, read_gzip_json
from datacur.schema import INFRACTION_KINDS

RESULTS = "results.json.gz"
RECORD_SCHEMA: dict[str, pl.DataType | type[pl.DataType]] = {
    "source": pl.String,
    "source_kind": pl.String,
    "route": pl.String,
    "scenario": pl.String,
    "town": pl.String,
    "status": pl.String,
    "score_route": pl.Float64,
    "score_penalty": pl.Float64,
    "score_composed": pl.Float64,
    "route_length": pl.Float64,
    **{f"n_{kind}": pl.Int64 for kind in INFRACTION_KINDS},
    "min_speed_messages": pl.List(pl.String),
    "outside_lanes_messages": pl.List(pl.String),
    "min_speed_used": pl.Boolean,
}
#: Top-level keys of Bench2Drive's merged.json (tools/merge_route_json.py).
BENCH2DRIVE_KEYS = ("driving score", "success rate", "eval num")


@dataclass
class Inputs:
    """The records read, one entry per input (path, kind, records), and what the reader noticed."""

    rows: list[dict[str, Any]] = field(default_factory=list)
    sources: list[dict[str, Any]] = field(default_factory=list)
    counts: Counter[str] = field(default_factory=Counter)


def records_frame(rows: Sequence[Mapping[str, Any]]) -> pl.DataFrame:
    """The table of route records (RECORD_SCHEMA columns, in that order)."""
    return pl.DataFrame(
        {name: [row.get(name) for row in rows] for name in RECORD_SCHEMA}, schema=RECORD_SCHEMA
    )


def _text(value: object) -> str | None:
    return None if value is None else str(value)


def record_row(
    record: Mapping[str, Any], source: str, kind: str, route: str | None = None, **names: str | None
) -> dict[str, Any]:
    """One leaderboard route record as a row; `names` may set scenario and town."""
    scores = json_object(record.get("scores"))
    meta = json_object(record.get("meta"))
    infractions = json_object(record.get("infractions"))
    row: dict[str, Any] = {
        "source": source,
        "source_kind": kind,
        "route": route if route is not None else _text(record.get("route_id")),
        "scenario": names.get("scenario") or _text(record.get("scenario_name")),
        "town": names.get("town") or _text(record.get("town_name")),
        "status": _text(record.get("status")),
        **{key: json_number(scores.get(key)) for key in ("score_route", "score_penalty", "score_composed")},
        "route_length": json_number(meta.get("route_length")),
        "min_speed_used": kind != "bench2drive",
    }
    for name in INFRACTION_KINDS:
        messages = infractions.get(name, [])
        row[f"n_{name}"] = len(messages) if isinstance(messages, list) else None
    for column, name in (("min_speed_messages", "min_speed_infractions"), ("outside_lanes_messages", "outside_route_lanes")):  # fmt: skip
        messages = infractions.get(name, [])
        row[column] = [str(m) for m in messages] if isinstance(messages, list) else None
    return row


def manifest_route_row(entry: Mapping[str, Any], source: str = "manifest") -> dict[str, Any] | None:
    """A route entry of a manifest's metadata `routes` as a row; None when it has no results record.

    The entry holds counts, not messages: a min-speed or outside-lanes infraction, whose penalty
    depends on the percentage in its message, leaves the recomputed IS null. `route_length` (metres)
    comes from the scanner's copy of `meta.route_length` (null in manifests indexed before it was kept).
    """
    if not entry.get("has_results", entry.get("status") is not None):
        return None
    counts = json_object(entry.get("infractions"))
    row: dict[str, Any] = {
        "source": source,
        "source_kind": "manifest",
        "route": _text(entry.get("route")),
        "scenario": _text(entry.get("scenario")),
        "town": _text(entry.get("town")),
        "status": _text(entry.get("status")),
        "score_route": json_number(entry.get("score_route")),
        "score_penalty": json_number(entry.get("score_penalty")),
        "score_composed": json_number(entry.get("score")),
        "route_length": json_number(entry.get("route_length")),
        "min_speed_used": True,
    }
    for name in INFRACTION_KINDS:
        count = counts.get(name, 0)
        row[f"n_{name}"] = count if isinstance(count, int) and not isinstance(count, bool) else None
    row["min_speed_messages"] = [] if row["n_min_speed_infractions"] == 0 else None
    row["outside_lanes_messages"] = [] if row["n_outside_route_lanes"] == 0 else None
    return row


def manifest_rows(
    routes: Iterable[Mapping[str, Any]], source: str = "manifest"
) -> tuple[list[dict[str, Any]], int]:
    """Rows of the routes that have a results record, and how many had none."""
    rows, skipped = [], 0
    for entry in routes:
        row = manifest_route_row(entry, source) if isinstance(entry, Mapping) else None
        if row is None:
            skipped += 1
        else:
            rows.append(row)
    return rows, skipped


def _route_names(root: Path, folder: Path) -> dict[str, str | None]:
    from datacur.scanners.pdm_lite_layout import ROUTE_NAME

    relative = folder.relative_to(root).as_posix() if folder != root else folder.name
    parent = Path(relative).parent.name
    match = ROUTE_NAME.match(folder.name)
    return {"route": relative, "scenario": parent or None, "town": match.group("town") if match else None}


def _read_root(root: Path, found: Inputs) -> None:
    from datacur.scanners.pdm_lite import SCANNER

    # a route folder itself when it holds no routes (a stray results file beside route folders is not one)
    folders = SCANNER.find_routes(root) or ([root] if (root / RESULTS).is_file() else [])
    rows = []
    for folder in folders:
        try:
            record = read_gzip_json(folder / RESULTS)
        except FrameFileError as error:
            found.counts["no_results" if error.kind == "missing_file" else "unreadable_results"] += 1
            continue
        if not isinstance(record, dict):
            found.counts["unreadable_results"] += 1
            continue
        if record_problems(record):  # as `datacur index` makes it a route error
            found.counts["bad_results"] += 1
            continue
        names = _route_names(root, folder)
        rows.append(record_row(record, str(root), "dataset", names.pop("route"), **names))
    if not rows:
        raise MetricsError(f"{root}: no readable {RESULTS} in its route folders")
    found.rows += rows
    found.sources.append({"input": str(root), "kind": "dataset", "records": len(rows)})


def _read_manifest(path: Path, found: Inputs) -> None:
    from datacur.manifest import read_metadata

    routes = read_metadata(path).get("routes") or []
    rows, skipped = manifest_rows(routes, str(path))
    found.counts["no_results"] += skipped
    found.counts["manifest_no_length"] += sum(row["route_length"] is None for row in rows)
    found.rows += rows
    found.sources.append({"input": str(path), "kind": "manifest", "records": len(rows)})


def _load_json(path: Path) -> Any:
    try:
        raw = path.read_bytes()
    except OSError as error:
        raise MetricsError(f"{path}: cannot read: {error.strerror or error}") from None
    try:
        return orjson.loads(gunzip(raw) if raw[:2] == GZIP_MAGIC else raw)
    except (orjson.JSONDecodeError, FrameFileError) as error:
        raise MetricsError(f"{path}: not a leaderboard checkpoint (not JSON: {error})") from None


def _read_json(path: Path, found: Inputs) -> None:
    document = _load_json(path)
    checkpoint = document.get("_checkpoint") if isinstance(document, dict) else None
    if isinstance(checkpoint, dict) and isinstance(checkpoint.get("records"), list):
        records = checkpoint["records"]
        bench2drive = any(key in document for key in BENCH2DRIVE_KEYS) or any(
            isinstance(r, dict) and "town_name" in r for r in records
        )
        kind = "bench2drive" if bench2drive else "leaderboard"
        info = {"entry_status": document.get("entry_status"), "progress": checkpoint.get("progress")}
    elif isinstance(document, dict) and isinstance(document.get("scores"), dict):
        records, kind, info = [document], "record", {}
    else:
        raise MetricsError(
            f'{path}: not a leaderboard checkpoint: expected {{"_checkpoint": {{"records": [...]}}}} '
            "(a CARLA leaderboard output, Bench2Drive merged.json) or a route record"
        )
    for index, record in enumerate(records):
        if not isinstance(record, dict):
            raise MetricsError(f"{path}: record {index} of _checkpoint.records is not a JSON object")
    found.rows += [record_row(record, str(path), kind) for record in records]
    if not records:
        found.counts["empty_checkpoints"] += 1
    found.sources.append({"input": str(path), "kind": kind, "records": len(records), **info})


def _starts_with(path: Path, magic: bytes) -> bool:
    try:
        with path.open("rb") as file:
            return file.read(len(magic)) == magic
    except OSError:
        return False


def read_inputs(inputs: Sequence[str | os.PathLike[str]]) -> Inputs:
    """The route records of every input, in order; MetricsError naming the input that is unusable."""
    if not inputs:
        raise MetricsError("give at least one input: a dataset root, a manifest or a leaderboard JSON")
    found = Inputs()
    for item in inputs:
        path = Path(item)
        if path.is_dir():
            _read_root(path, found)
        elif not path.is_file():
            raise MetricsError(f"{path}: no such file or folder")
        elif path.suffix == ".parquet" or _starts_with(path, b"PAR1"):
            _read_manifest(path, found)
        else:
            _read_json(path, found)
    return found
