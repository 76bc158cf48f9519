"""The PDM-Lite / CARLA-garage scanner (docs/formats/pdm-lite.md).

A route folder is any folder holding a `measurements/` folder or a `results.json.gz`, or named like
one (`<Town>_Rep<r>_...`, possibly `FAILED_`-prefixed), found at any depth below the root.
"""

from __future__ import annotations

import hashlib
import os
import re
from pathlib import Path

import pyarrow as pa

from datacur.scanners import RouteScan
from datacur.scanners.columns import build_table, points_array
from datacur.scanners.pdm_lite_schema import (
    INFRACTION_KINDS,
    MEASUREMENT_COLUMNS,
    SENSOR_FOLDERS,
    pdm_lite_schema,
)
from datacur.scanners.reading import FrameFileError, read_gzip_json
from datacur.scanners.walk import DETECT_DEPTH, find_folders, frames_from_names, list_names

ROUTE_NAME = re.compile(r"^(?:FAILED_)?(?P<town>Town\d+(?:HD)?)_Rep(?P<repetition>\d+)_")
LABEL_KEYS = ("speed", "target_speed", "brake", "route")
SENSOR_NAMES = {folder for folder, _, _ in SENSOR_FOLDERS}
RESULTS = "results.json.gz"


def _is_route_folder(path: str, names: set[str]) -> bool:
    return "measurements" in names or RESULTS in names or bool(ROUTE_NAME.match(os.path.basename(path)))


def read_results(path: str) -> tuple[dict, str | None]:
    """Route-level fields from results.json.gz, and the error if it is missing or unreadable."""
    try:
        results = read_gzip_json(path)
    except FrameFileError as error:
        what = "no results.json.gz" if error.kind == "missing_file" else f"results.json.gz: {error}"
        return {}, what
    if not isinstance(results, dict):
        return {}, "results.json.gz: not a JSON object"
    scores = results.get("scores") if isinstance(results.get("scores"), dict) else {}
    infractions = results.get("infractions") if isinstance(results.get("infractions"), dict) else {}
    counts = {kind: len(infractions.get(kind) or []) for kind in INFRACTION_KINDS}
    status = results.get("status")
    return {
        "status": status if isinstance(status, str) else None,
        "score": _number(scores.get("score_composed")),
        "score_route": _number(scores.get("score_route")),
        "score_penalty": _number(scores.get("score_penalty")),
        "num_infractions": _integer(results.get("num_infractions")),
        "infractions": counts,
    }, None


def _number(value) -> float | None:
    return float(value) if isinstance(value, int | float) and not isinstance(value, bool) else None


def _integer(value) -> int | None:
    return int(value) if isinstance(value, int) and not isinstance(value, bool) else None


def _label_problem(measurements) -> str | None:
    """Why a parsed measurements document cannot give labels, or None. Cheap: the `route` points are
    checked in bulk when the route's table is built (`_bad_route_points`)."""
    if not isinstance(measurements, dict):
        return f"measurements is a JSON {type(measurements).__name__}, not an object"
    missing = [key for key in LABEL_KEYS if measurements.get(key) is None]
    if missing:
        return f"missing key(s): {', '.join(missing)}"
    if not isinstance(measurements["speed"], int | float) or not isinstance(
        measurements["target_speed"], int | float
    ):
        return "'speed' / 'target_speed' are not numbers"
    return None


def _is_point_list(route) -> bool:
    return isinstance(route, list) and all(
        isinstance(point, list) and len(point) == 2 and all(isinstance(c, int | float) for c in point)
        for point in route
    )


def _checkpoints(parsed: list[dict], errors: list, frames: list[int], files: dict[int, str]) -> pa.Array:
    """The `checkpoints` column; frames whose `route` is not a list of [x, y] points are marked invalid
    (in place). One bulk conversion when all frames are fine, the common case."""
    try:
        return points_array([m.get("route") for m in parsed])
    except (pa.ArrowInvalid, pa.ArrowTypeError, TypeError, ValueError):
        pass
    for position, measurements in enumerate(parsed):
        if errors[position] is None and not _is_point_list(measurements["route"]):
            file_name = files[frames[position]]
            errors[position] = (
                "bad_fields",
                f"measurements/{file_name}: 'route' is not a list of [x, y] points",
            )
            parsed[position] = {}
    return points_array([m.get("route") for m in parsed])


class PdmLiteScanner:
    """Scanner for the PDM-Lite layout written by the CARLA-garage expert (4 Hz)."""

    name = "pdm-lite"
    fps = 4.0

    def schema(self) -> pa.Schema:
        return pdm_lite_schema()

    def detect(self, root: Path) -> bool:
        return bool(find_folders(root, _is_route_folder, limit=1, max_depth=DETECT_DEPTH))

    def find_routes(self, root: Path) -> list[Path]:
        return [Path(path) for path in find_folders(root, _is_route_folder)]

    def fingerprint(self, route_dir: Path) -> str:
        return _fingerprint(route_dir, _listing(route_dir))

    def scan_route(self, root: Path, route_dir: Path) -> RouteScan:
        route = Path(route_dir).relative_to(root).as_posix()
        name = Path(route_dir).name
        parent = Path(route).parent
        scenario = parent.name if parent.name else None
        match = ROUTE_NAME.match(name)
        town = match.group("town") if match else None
        repetition = int(match.group("repetition")) if match else None

        listing = _listing(route_dir)
        # Taken before reading, so that a file changed meanwhile is read again next time.
        fingerprint = _fingerprint(route_dir, listing)
        sensors = {folder: frames_from_names(listing[folder], suffix) for folder, suffix, _ in SENSOR_FOLDERS}
        frames = sorted(set().union(*sensors.values()))
        results, results_error = read_results(os.path.join(route_dir, RESULTS))

        measurement_files = sensors["measurements"]
        parsed: list[dict] = []  # {} for an invalid frame
        errors: list[tuple[str, str] | None] = []
        for frame in frames:
            file_name = measurement_files.get(frame)
            if file_name is None:
                seen = [folder for folder, found in sensors.items() if frame in found]
                parsed.append({})
                errors.append(("missing_file", f"no measurements file (frame seen in {', '.join(seen)})"))
                continue
            try:
                measurements = read_gzip_json(f"{route_dir}/measurements/{file_name}")
            except FrameFileError as error:
                parsed.append({})
                errors.append((error.kind, f"measurements/{file_name}: {error}"))
                continue
            problem = _label_problem(measurements)
            if problem:
                parsed.append({})
                errors.append(("bad_fields", f"measurements/{file_name}: {problem}"))
            else:
                parsed.append(measurements)
                errors.append(None)

        checkpoints = _checkpoints(parsed, errors, frames, measurement_files)
        route_values = {
            "root": str(root),
            "route": route,
            "scenario": scenario,
            "town": town,
            "repetition": repetition,
            "route_status": results.get("status"),
            "route_score": results.get("score"),
            "route_completion": results.get("score_route"),
            "route_penalty": results.get("score_penalty"),
            "num_infractions": results.get("num_infractions"),
            **{
                f"infractions_{kind}": (results.get("infractions") or {}).get(kind)
                for kind in INFRACTION_KINDS
            },
        }
        paths = {
            column: [
                f"{route}/{folder}/{sensors[folder][frame]}" if frame in sensors[folder] else None
                for frame in frames
            ]
            for folder, _, column in SENSOR_FOLDERS
        }
        table = build_table(
            self.schema(),
            frames,
            errors,
            route_values,
            paths,
            {**_frame_columns(parsed), "checkpoints": checkpoints},
        )
        invalid = sum(1 for e in errors if e is not None)
        error_kinds: dict[str, int] = {}
        for e in errors:
            if e is not None:
                error_kinds[e[0]] = error_kinds.get(e[0], 0) + 1
        route_error = results_error
        if not frames:
            route_error = "empty route folder" if not os.listdir(route_dir) else "no frames found"
        info = {
            "route": route,
            "root": str(root),
            "scenario": scenario,
            "town": town,
            "repetition": repetition,
            "failed_folder": name.startswith("FAILED_"),
            "has_results": results_error is None,
            **{
                k: results.get(k)
                for k in ("status", "score", "score_route", "score_penalty", "num_infractions")
            },
            "infractions": results.get("infractions", {}),
            "frames": len(frames),
            "valid_frames": len(frames) - invalid,
            "invalid_frames": invalid,
            "error_kinds": error_kinds,
            "error": route_error,
            "fingerprint": fingerprint,
        }
        return RouteScan(table, info)


def _listing(route_dir) -> dict[str, list[str]]:
    """The file names in each sensor folder of the route, sorted."""
    return {folder: sorted(list_names(f"{route_dir}/{folder}")) for folder, _, _ in SENSOR_FOLDERS}


def _fingerprint(route_dir, listing: dict[str, list[str]]) -> str:
    """Changes when a frame file appears or disappears, or a measurements or results file changes."""
    digest = hashlib.blake2b(digest_size=16)
    for folder, names in listing.items():
        digest.update(f"{folder}:{','.join(names)}\n".encode())
    for name in [*(f"measurements/{n}" for n in listing["measurements"]), RESULTS]:
        try:
            stat = os.stat(f"{route_dir}/{name}")
            digest.update(f"{name}:{stat.st_size}:{stat.st_mtime_ns}\n".encode())
        except OSError:
            digest.update(f"{name}:absent\n".encode())
    return digest.hexdigest()


def _frame_columns(parsed: list[dict]) -> dict[str, list]:
    """Per-frame label columns from parsed measurements ({} for invalid frames)."""
    positions = [m.get("pos_global") for m in parsed]
    positions = [p if isinstance(p, list) and len(p) == 2 else (None, None) for p in positions]
    columns = {
        "speed": [m.get("speed") for m in parsed],
        "target_speed": [m.get("target_speed") for m in parsed],
        "brake": [m.get("brake") for m in parsed],
        "x": [p[0] for p in positions],
        "y": [p[1] for p in positions],
    }
    for key, name, _ in MEASUREMENT_COLUMNS:
        columns[name] = [m.get(key) for m in parsed]
    return columns


SCANNER = PdmLiteScanner()
