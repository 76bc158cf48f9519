"""Reading a PDM-Lite route folder into its manifest rows (PdmLiteScanner.scan_route).

Finding and fingerprinting routes is datacur.scanners.pdm_lite, the layout both use
datacur.scanners.pdm_lite_layout; neither imports pyarrow or msgspec.
"""

from __future__ import annotations

import itertools
import math
import operator
import os
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import msgspec
import pyarrow as pa

from datacur.route_records import json_integer, json_number, json_object, record_problems
from datacur.scanners import RouteScan, Scanner
from datacur.scanners.columns import build_table, frame_counts, points_array
from datacur.scanners.fingerprints import folder_fingerprint
from datacur.scanners.pdm_lite_layout import (
    RESULTS,
    ROUTE_NAME,
    SENSOR_FOLDERS,
    SUFFIXES,
    full_fingerprint,
    sensor_listing,
    size_and_mtime,
)
from datacur.scanners.pdm_lite_schema import (
    INFRACTION_KINDS,
    MEASUREMENT_COLUMNS,
    REACTION_FLAGS,
    REACTION_KEYS,
    REACTION_POINT_KINDS,
    REACTION_TYPE_FAMILIES,
)
from datacur.scanners.reading import Folder, FrameFileError, decode_gzip_json, read_gzip_json
from datacur.scanners.walk import (
    file_bytes,
    frames_by_folder,
    manifest_text,
    undecodable_names,
)

#: The measurement keys the manifest keeps. msgspec decodes only these and skips the rest
#: (route_original, ego_matrix, ...) without building Python objects for them. The label keys are
#: typed, so a frame whose labels have the wrong type fails to decode (kind bad_fields, with the
#: key named); the other keys take any JSON value (a value of the wrong type becomes null later).
#: The label keys are also the ones that must be finite numbers (kind non_finite otherwise); a NaN
#: or infinity in another key is kept as it is (docs/manifest.md).
LABEL_TYPES = {
    "speed": float | None,
    "target_speed": float | None,
    "brake": bool | None,
    "route": list[tuple[float, float]] | None,
}
KEPT_KEYS = (*LABEL_TYPES, "pos_global", *(key for key, _, _ in MEASUREMENT_COLUMNS), *REACTION_KEYS)
Measurements = msgspec.defstruct(
    "Measurements", [(key, LABEL_TYPES.get(key, Any), None) for key in KEPT_KEYS]
)
DECODE_MEASUREMENTS = msgspec.json.Decoder(Measurements).decode
NO_MEASUREMENTS = Measurements()  # stands in for an invalid frame: every value None


class BoxRef(msgspec.Struct):
    """What the reaction columns need of an object in a boxes file; msgspec skips its other keys."""

    id: Any = None
    num_points: Any = None
    distance: Any = None


DECODE_BOXES = msgspec.json.Decoder(list[BoxRef]).decode
_chain = itertools.chain.from_iterable
LABEL_KEYS = tuple(LABEL_TYPES)


def read_results(path: str) -> tuple[dict[str, Any], str | None]:
    """Route-level fields from results.json.gz, and the error if it is missing or unreadable."""
    try:
        results = read_gzip_json(path)
    except FrameFileError as error:
        what = "no results.json.gz" if error.kind == "missing_file" else f"results.json.gz: {error}"
        return {}, what
    if not isinstance(results, dict):
        return {}, "results.json.gz: not a JSON object"
    scores = json_object(results.get("scores"))
    infractions = json_object(results.get("infractions"))
    counts = {kind: _count(infractions.get(kind)) for kind in INFRACTION_KINDS}
    status = results.get("status")
    meta = json_object(results.get("meta"))
    fields = {
        "status": status if isinstance(status, str) else None,
        "score": json_number(scores.get("score_composed")),
        "score_route": json_number(scores.get("score_route")),
        "score_penalty": json_number(scores.get("score_penalty")),
        "num_infractions": json_integer(results.get("num_infractions")),
        "infractions": counts,
        "route_length": json_number(meta.get("route_length")),  # metres; `datacur metrics` needs it for km
    }
    problems = record_problems(results)
    return fields, f"results.json.gz: bad fields: {'; '.join(problems)}" if problems else None


def _count(messages: object) -> int | None:
    """Number of infraction messages; 0 when the list is absent, None when it is not a list."""
    if messages is None:
        return 0
    return len(messages) if isinstance(messages, list) else None


def _non_finite(value: object) -> bool:
    """A NaN or infinite float, or a list of points ([x, y] lists) holding one."""
    if isinstance(value, float):
        return not math.isfinite(value)
    if isinstance(value, list):
        return any(
            isinstance(c, float) and not math.isfinite(c) for p in value if isinstance(p, list) for c in p
        )
    return False


def _finite_labels(document: object) -> Any:
    """`decode_json`'s hook for a measurements document holding NaN or Infinity (parsed by Python's
    json): FrameFileError non_finite naming the label keys that are not finite, else the struct."""
    if isinstance(document, dict):
        bad = [key for key in LABEL_KEYS if _non_finite(document.get(key))]
        if bad:
            raise FrameFileError("non_finite", f"non-finite number in {', '.join(bad)}")
    return msgspec.convert(document, Measurements)


def _label_problem(measurements: msgspec.Struct) -> str | None:
    """Why decoded measurements cannot give labels (a label key is absent or null), or None."""
    missing = [key for key in LABEL_KEYS if getattr(measurements, key) is None]
    return f"missing key(s): {', '.join(missing)}" if missing else None


def _read(
    folder: Folder, file_name: str, stats: dict[str, tuple[int, int] | None], fresh: bool
) -> tuple[Any, tuple[str, str] | None]:
    """Decoded measurements of one frame (or NO_MEASUREMENTS) and its error; records its
    (size, mtime) in `stats`: from an fstat for a `fresh` route (its fingerprint needs the
    mtime), else the size read (mtime 0, unused) without the fstat."""
    try:
        if fresh:
            raw, size, mtime = folder.read_stat(file_name)
        else:
            raw = folder.read(file_name)
            size, mtime = len(raw), 0
    except OSError as error:
        stats[file_name] = None
        kind = "missing_file" if isinstance(error, FileNotFoundError) else "unreadable"
        return NO_MEASUREMENTS, (
            kind,
            f"measurements/{file_name}: cannot read: {error.strerror or error}",
        )
    stats[file_name] = (size, mtime)
    try:
        measurements = decode_gzip_json(raw, DECODE_MEASUREMENTS, _finite_labels)
    except FrameFileError as error:
        return NO_MEASUREMENTS, (error.kind, f"measurements/{file_name}: {error}")
    problem = _label_problem(measurements)
    if problem:
        return NO_MEASUREMENTS, ("bad_fields", f"measurements/{file_name}: {problem}")
    return measurements, None


@dataclass
class _RouteRows:
    """A route's rows as Python values, before they become Arrow columns (build_route_tables)."""

    frames: list[int]
    errors: list[tuple[str, str] | None]
    constants: dict[str, object]  # route-level columns (one value for every row)
    paths: dict[str, list[str | None]]
    columns: dict[str, list[Any]]
    checkpoints: list[Any]  # each frame's decoded `route`, None for an invalid frame


def scan_route(scanner: Scanner, root: Path, route_dir: Path) -> RouteScan:
    """Read one route folder (PdmLiteScanner.scan_route): its rows and its entry of the routes table."""
    rows, info = _read_route(root, route_dir)
    return RouteScan(build_route_tables(scanner.schema(), [rows])[0], info)


def scan_routes(scanner: Scanner, routes: Sequence[tuple[Path, Path]]) -> list[RouteScan]:
    """scan_route of each (root, route folder) (PdmLiteScanner.scan_routes), the tables of short
    routes built together and sliced per route: a route's ~70 Arrow arrays, its paths and its
    checkpoints cost ~0.65 ms to build however few its rows, a quarter of the 2.4 ms a 19-frame
    route takes in all (one process, 600 routes of the 5,000-route set)."""
    schema = scanner.schema()
    scans: list[RouteScan] = []
    group: list[tuple[_RouteRows, dict[str, Any]]] = []  # routes read, their table not yet built

    def build() -> None:
        tables = build_route_tables(schema, [rows for rows, _ in group])
        scans.extend(RouteScan(table, info) for table, (_, info) in zip(tables, group, strict=True))
        group.clear()

    for root, route_dir in routes:
        group.append(_read_route(root, route_dir))
        # built while the values are fresh in the CPU caches: a long route at once, short ones
        # together once they add up to TABLE_ROWS rows
        if sum(len(rows.frames) for rows, _ in group) >= TABLE_ROWS:
            build()
    if group:
        build()
    return scans


#: Rows from which scan_routes builds the table of the routes read so far. A table costs ~0.4 ms
#: whatever its length (its ~70 arrays), the rest grows with the rows, and a table of several
#: routes costs a little more per row (route constants as values, not pa.repeat): routes shorter
#: than this are built together, longer ones alone.
TABLE_ROWS = 128


def build_route_tables(schema: pa.Schema, routes: Sequence[_RouteRows]) -> list[pa.Table]:
    """The table of each route's rows, as slices of one table built for all of them."""
    if len(routes) == 1:  # the route constants as repeated scalars (build_table's route_values)
        (rows,) = routes
        constants, values = rows.constants, {}
    else:  # one value per row, over the routes
        constants = {}
        values = {
            name: list(_chain(itertools.repeat(r.constants[name], len(r.frames)) for r in routes))
            for name in routes[0].constants
        }
    columns = {name: _joined([r.columns[name] for r in routes]) for name in routes[0].columns}
    columns["checkpoints"] = points_array(_joined([r.checkpoints for r in routes]), validated=True)
    table = build_table(
        schema,
        _joined([r.frames for r in routes]),
        _joined([r.errors for r in routes]),
        constants,
        {name: _joined([r.paths[name] for r in routes]) for name in routes[0].paths},
        {**columns, **values},
    )
    if len(routes) == 1:
        return [table]
    offsets = itertools.accumulate((len(r.frames) for r in routes), initial=0)
    return [table.slice(offset, len(r.frames)) for offset, r in zip(offsets, routes, strict=False)]


def _joined(lists: list[list[Any]]) -> list[Any]:
    """The lists one after the other (the one list itself when there is one)."""
    return lists[0] if len(lists) == 1 else list(_chain(lists))


def _read_route(root: Path, route_dir: Path) -> tuple[_RouteRows, dict[str, Any]]:
    """A route folder's rows (as Python values) and its entry of the routes table."""
    relative = Path(route_dir).relative_to(root)
    route = manifest_text(relative.as_posix())  # names that are not UTF-8 escaped (walk.py)
    name = Path(route_dir).name
    scenario = manifest_text(relative.parent.name) if relative.parent.name else None
    match = ROUTE_NAME.match(name)
    town = match.group("town") if match else None
    repetition = int(match.group("repetition")) if match else None

    settled, fresh = folder_fingerprint(route_dir, SUFFIXES, (RESULTS,))  # before the listing
    listing = sensor_listing(route_dir)
    results_stat = size_and_mtime(f"{route_dir}/{RESULTS}")
    sensors = frames_by_folder(listing, SUFFIXES)
    frames = sorted(set().union(*sensors.values()))
    results, results_error = read_results(os.path.join(route_dir, RESULTS))

    measurement_files = sensors["measurements"]
    stats: dict[str, tuple[int, int] | None] = {}  # name -> (size, mtime) as read, for the fingerprint
    parsed: list[Any] = []  # NO_MEASUREMENTS for an invalid frame (a run-time struct type: Any)
    errors: list[tuple[str, str] | None] = []
    with Folder(f"{route_dir}/measurements") as folder:
        for frame in frames:
            file_name = measurement_files.get(frame)
            if file_name is None:
                seen = [name for name, found in sensors.items() if frame in found]
                parsed.append(NO_MEASUREMENTS)
                errors.append(("missing_file", f"no measurements file (frame seen in {', '.join(seen)})"))
                continue
            measurements, problem = _read(folder, file_name, stats, fresh)
            parsed.append(measurements)
            errors.append(problem)
    # A fresh route's from the stats taken as the files were read: a file changed meanwhile is
    # read again next time (as is a settled route whose folders changed after `settled`).
    fingerprint = full_fingerprint(listing, dict(sorted(stats.items())), results_stat) if fresh else settled
    disk_bytes = _disk_bytes(route_dir, sensors, stats, results_stat)

    frame_columns = _frame_columns(parsed)
    with Folder(f"{route_dir}/boxes") as boxes:
        frame_columns |= _reactions(frame_columns, boxes, sensors["boxes"], frames)
    constants = {
        "root": manifest_text(str(root)),
        "route": route,
        "scenario": scenario,
        "town": town,
        "repetition": repetition,
        "route_status": results.get("status"),
        "route_score": results.get("score"),
        "route_completion": results.get("score_route"),
        "route_penalty": results.get("score_penalty"),
        "num_infractions": results.get("num_infractions"),
        **{f"infractions_{kind}": (results.get("infractions") or {}).get(kind) for kind in INFRACTION_KINDS},
    }
    paths = {
        column: _paths(f"{route}/{folder}/", sensors[folder], frames) for folder, _, column in SENSOR_FOLDERS
    }
    rows = _RouteRows(frames, errors, constants, paths, frame_columns, [m.route for m in parsed])
    route_error = results_error
    if not frames:
        route_error = "empty route folder" if not os.listdir(route_dir) else "no frames found"
    info = {
        "route": route,
        "root": manifest_text(str(root)),
        "scenario": scenario,
        "town": town,
        "repetition": repetition,
        "failed_folder": name.startswith("FAILED_"),
        "has_results": results_error is None,
        **{
            k: results.get(k)
            for k in (
                "status",
                "score",
                "score_route",
                "score_penalty",
                "num_infractions",
                "route_length",
            )
        },
        "infractions": results.get("infractions", {}),
        **frame_counts(errors),
        "error": route_error,
        "fingerprint": fingerprint,
        "disk_bytes": disk_bytes,
        "undecodable_names": undecodable_names(list(relative.parts))
        + sum(undecodable_names(names) for names in listing.values()),
    }
    return rows, info


def _paths(prefix: str, names: dict[int, str], frames: list[int]) -> list[str | None]:
    """`prefix + name` of each frame's file, None where the folder lacks the frame."""
    if len(names) == len(frames):  # the folder has every frame (the frames are the union of folders)
        return [prefix + names[frame] for frame in frames]
    return [None if (name := names.get(frame)) is None else prefix + name for frame in frames]


def _disk_bytes(
    route_dir: str | Path,
    sensors: dict[str, dict[int, str]],
    stats: dict[str, tuple[int, int] | None],
    results: tuple[int, int] | None,
) -> int:
    """Bytes of the route's frame files (every file a `*_path` column names) and its results.json.gz.

    Measurements sizes come from the fstat taken as each file was read; the other folders' sizes
    are `file_bytes` (exact up to 16 files, estimated from a sample of 16 in a larger folder).
    """
    total = sum(stat[0] for stat in stats.values() if stat is not None) + (results[0] if results else 0)
    for folder, names in sensors.items():
        if folder != "measurements":
            total += file_bytes(f"{route_dir}/{folder}", names.values())
    return total


_KEPT_VALUES = operator.attrgetter(*KEPT_KEYS)


def _frame_columns(parsed: list[Any]) -> dict[str, list[Any]]:
    """Per-frame columns from decoded measurements (NO_MEASUREMENTS for invalid frames).

    One C-level attrgetter per frame and a zip to transpose: no Python loop per value.
    """
    values = (
        dict(zip(KEPT_KEYS, map(list, zip(*map(_KEPT_VALUES, parsed), strict=True)), strict=True))
        if parsed
        else {key: [] for key in KEPT_KEYS}
    )
    positions = [p if isinstance(p, list) and len(p) == 2 else (None, None) for p in values.pop("pos_global")]
    values.pop("route")  # the checkpoints column is built apart (points_array)
    columns = {"x": [p[0] for p in positions], "y": [p[1] for p in positions]}
    for key, name, _ in MEASUREMENT_COLUMNS:
        columns[name] = values.pop(key)
    return {**values, **columns}


@lru_cache(maxsize=1024)
def _type_kind(type_id: str) -> str | None:
    """The reaction kind of a CARLA type id (REACTION_TYPE_FAMILIES), None for another family."""
    return next((kind for prefix, kind in REACTION_TYPE_FAMILIES if type_id.startswith(prefix)), None)


def _object_id(value: object) -> int | None:
    """A CARLA actor id: an integer, or a string of digits (as Bench2Drive writes ids); else None."""
    if isinstance(value, int) and not isinstance(value, bool):
        return value
    return int(value) if isinstance(value, str) and value.isdigit() else None


def _reactions(
    columns: dict[str, list[Any]], boxes_folder: Folder, boxes: dict[int, str], frames: list[int]
) -> dict[str, list[Any]]:
    """The reaction columns of a route (docs/manifest.md): kind, object id and distance from each
    frame's measurements (popping the REACTION_KEYS only they use), and the object's LiDAR points
    from the frame's boxes file, which is read only for a frame that reacts to an object (an id)
    of a kind that has points (REACTION_POINT_KINDS).

    The loop is the per-frame reading pass: type ids map to kinds through a cache, and most frames
    (no reaction) cost a few comparisons.
    """
    inputs = {key: columns.pop(key) for key in REACTION_KEYS}
    flags = [(columns[flag], kind, inputs[key] if key else None) for flag, kind, key in REACTION_FLAGS]
    kinds: list[str | None] = []
    ids: list[int | None] = []
    distances: list[float | None] = []
    points: list[int | None] = []
    reacting = zip(
        columns["speed_reduced_by_obj_type"],
        inputs["speed_reduced_by_obj_id"],
        columns["speed_reduced_by_obj_distance"],
        strict=True,
    )
    for t, (type_id, object_id, distance) in enumerate(reacting):
        kind = _type_kind(type_id) if isinstance(type_id, str) else None
        if kind is None:  # no type id, or one of no known family: the hazard flags say
            object_id = distance = None
            for values, flag_kind, flag_ids in flags:
                if values[t] is True:
                    kind, object_id = flag_kind, flag_ids[t] if flag_ids is not None else None
                    break
        object_id = _object_id(object_id)
        distance = json_number(distance)
        seen = None
        if object_id is not None and kind in REACTION_POINT_KINDS and (name := boxes.get(frames[t])):
            seen, box_distance = _box_points(boxes_folder, name, object_id)
            distance = box_distance if distance is None else distance
        kinds.append(kind)
        ids.append(object_id)
        distances.append(distance)
        points.append(seen)
    return {
        "reaction_kind": kinds,
        "reaction_object_id": ids,
        "reaction_distance": distances,
        "reaction_points": points,
    }


def _box_points(folder: Folder, name: str, object_id: int) -> tuple[int | None, float | None]:
    """(num_points, distance) of object `object_id` in a boxes file; None for what is not there:
    the id is not in the file, the file is missing or broken, or a value is not a number."""
    try:
        found = decode_gzip_json(folder.read(name), DECODE_BOXES)
    except (OSError, FrameFileError):
        return None, None
    for box in found:
        if box.id == object_id or (isinstance(box.id, str) and _object_id(box.id) == object_id):
            points = json_integer(box.num_points)
            return (points if points is not None and points >= 0 else None), json_number(box.distance)
    return None, None
