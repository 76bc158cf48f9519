"""Reading a Bench2Drive clip into its manifest rows, with the labels derived from its future ego
poses (Bench2DriveScanner.scan_route; the derivation is in datacur.scanners.bench2drive's docstring).
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pyarrow as pa

from datacur.scanners import RouteScan, Scanner
from datacur.scanners.bench2drive_layout import CLIP_NAME, SENSOR_FOLDERS
from datacur.scanners.columns import build_table, frame_counts
from datacur.scanners.reading import FrameFileError, read_gzip_json
from datacur.scanners.walk import file_bytes, frames_from_names, list_names, manifest_text, undecodable_names
from datacur.schema import POINTS, base_fields

CHECKPOINTS = 20
FIRST_CHECKPOINT = 2.5  # metres ahead along the path, as in PDM-Lite
SPACING = 1.0
HORIZON_SECONDS = 1.0
#: anno keys copied as they are: (key, column, type).
ANNO_COLUMNS = (
    ("x", "x", pa.float64()),
    ("y", "y", pa.float64()),
    ("theta", "theta", pa.float64()),
    ("throttle", "throttle", pa.float64()),
    ("steer", "steer", pa.float64()),
    ("brake", "control_brake_value", pa.float64()),
    ("should_brake", "should_brake", pa.bool_()),
    ("only_ap_brake", "only_ap_brake", pa.bool_()),
    ("reverse", "reverse", pa.bool_()),
    ("command_near", "command", pa.int32()),
    ("command_far", "command_far", pa.int32()),
    ("next_command", "next_command", pa.int32()),
)
LABEL_KEYS = ("x", "y", "theta", "speed")


def bench2drive_schema() -> pa.Schema:
    fields = base_fields()
    fields += [pa.field("route_id", pa.int32()), pa.field("weather_id", pa.int32())]
    fields += [pa.field(column, arrow_type) for _, column, arrow_type in ANNO_COLUMNS]
    fields += [pa.field(column, pa.string()) for _, _, column in SENSOR_FOLDERS if column]
    return pa.schema(fields)


def _finite(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def derive_labels(
    frames: npt.NDArray[np.int64],
    x: npt.NDArray[np.float64],
    y: npt.NDArray[np.float64],
    theta: npt.NDArray[np.float64],
    speed: npt.NDArray[np.float64],
    should_brake: npt.NDArray[np.bool_],
    fps: float,
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Checkpoints (n, 20, 2) in each frame's ego frame and target speeds (n,), from the clip's poses.

    Inputs are the valid frames of one clip in frame order; world frame is CARLA's (yaw = theta - pi/2).
    """
    count = len(frames)
    if count == 0:
        return np.zeros((0, CHECKPOINTS, 2)), np.zeros(0)
    step = np.hypot(np.diff(x), np.diff(y))
    arc = np.concatenate([[0.0], np.cumsum(step)])
    wanted = arc[:, None] + FIRST_CHECKPOINT + SPACING * np.arange(CHECKPOINTS)[None, :]
    wanted = np.minimum(wanted, arc[-1])  # past the end of the clip: the last point repeats
    upper = np.clip(np.searchsorted(arc, wanted, side="left"), 1, max(count - 1, 1))
    lower = upper - 1
    if count == 1:
        world_x, world_y = np.full_like(wanted, x[0]), np.full_like(wanted, y[0])
    else:
        span = arc[upper] - arc[lower]
        fraction = np.divide(wanted - arc[lower], span, out=np.ones_like(wanted), where=span > 0)
        world_x = x[lower] + fraction * (x[upper] - x[lower])
        world_y = y[lower] + fraction * (y[upper] - y[lower])
    yaw = (theta - np.pi / 2)[:, None]
    dx, dy = world_x - x[:, None], world_y - y[:, None]
    forward = np.cos(yaw) * dx + np.sin(yaw) * dy
    right = -np.sin(yaw) * dx + np.cos(yaw) * dy
    checkpoints = np.stack([forward, right], axis=-1)

    later = np.searchsorted(frames, frames + round(HORIZON_SECONDS * fps), side="right") - 1
    target_speed = np.where(should_brake, 0.0, speed[np.clip(later, 0, count - 1)])
    return checkpoints, target_speed


def _anno_problem(anno: object) -> tuple[str, str] | None:
    """Why a decoded anno document gives no labels, as (error kind, what is wrong), or None."""
    if not isinstance(anno, dict):
        return "bad_fields", "not a JSON object"
    bad = [key for key in LABEL_KEYS if not _finite(anno.get(key))]
    if not bad:
        return None
    if all(isinstance(anno.get(key), float) for key in bad):
        return "non_finite", f"non-finite number in {', '.join(bad)}"
    return "bad_fields", f"missing or non-numeric {', '.join(bad)}"


def scan_route(scanner: Scanner, root: Path, route_dir: Path) -> RouteScan:
    """Read one clip (Bench2DriveScanner.scan_route): its rows and its entry of the routes table."""
    relative = Path(route_dir).relative_to(root)
    route = manifest_text(relative.as_posix())  # names that are not UTF-8 escaped (walk.py)
    match = CLIP_NAME.match(Path(route_dir).name)
    fingerprint = scanner.fingerprint(route_dir)  # before the listing: a change meanwhile shows next time
    listing = {folder: list_names(os.path.join(route_dir, folder)) for folder, _, _ in SENSOR_FOLDERS}
    sensors = {folder: frames_from_names(listing[folder], suffix) for folder, suffix, _ in SENSOR_FOLDERS}
    frames = sorted(set().union(*sensors.values()))
    parsed: list[dict[str, Any]] = []  # {} for an invalid frame
    errors: list[tuple[str, str] | None] = []
    for frame in frames:
        name = sensors["anno"].get(frame)
        if name is None:
            seen = [folder for folder, found in sensors.items() if frame in found]
            parsed.append({})
            errors.append(("missing_file", f"no anno file (frame seen in {', '.join(seen)})"))
            continue
        try:
            anno = read_gzip_json(os.path.join(route_dir, "anno", name))
        except FrameFileError as error:
            parsed.append({})
            errors.append((error.kind, f"anno/{name}: {error}"))
            continue
        problem = _anno_problem(anno)
        if problem is None:
            parsed.append(anno)
            errors.append(None)
        else:
            kind, what = problem
            parsed.append({})
            errors.append((kind, f"anno/{name}: {what}"))

    columns = _label_columns(frames, parsed, errors, scanner.fps)
    for key, column, _ in ANNO_COLUMNS:
        columns[column] = [m.get(key) for m in parsed]
    paths = {
        column: [f"{route}/{folder}/{sensors[folder][f]}" if f in sensors[folder] else None for f in frames]
        for folder, _, column in SENSOR_FOLDERS
        if column
    }
    route_values = {
        "root": manifest_text(str(root)),
        "route": route,
        "scenario": manifest_text(match.group("scenario") if match else relative.parent.name) or None,
        "town": match.group("town") if match else None,
        "route_id": int(match.group("route_id")) if match else None,
        "weather_id": int(match.group("weather")) if match else None,
    }
    table = build_table(scanner.schema(), frames, errors, route_values, paths, columns)
    info = {
        **{k: route_values[k] for k in ("route", "root", "scenario", "town", "route_id", "weather_id")},
        "status": None,
        **frame_counts(errors),
        "error": None if frames else "no frames found",
        "fingerprint": fingerprint,
        "disk_bytes": sum(
            file_bytes(os.path.join(route_dir, folder), sensors[folder].values())
            for folder, _, _ in SENSOR_FOLDERS
        ),
        "undecodable_names": undecodable_names(list(relative.parts))
        + sum(undecodable_names(names) for names in listing.values()),
    }
    return RouteScan(table, info)


def _label_columns(
    frames: list[int], parsed: list[dict[str, Any]], errors: list[tuple[str, str] | None], fps: float
) -> dict[str, list[Any] | pa.Array]:
    valid = [i for i, error in enumerate(errors) if error is None]
    values = {key: np.array([parsed[i][key] for i in valid], dtype=np.float64) for key in LABEL_KEYS}
    should_brake = np.array([bool(parsed[i].get("should_brake")) for i in valid], dtype=bool)
    checkpoints, target_speed = derive_labels(
        np.array([frames[i] for i in valid], dtype=np.int64),
        values["x"],
        values["y"],
        values["theta"],
        values["speed"],
        should_brake,
        fps,
    )
    count = len(frames)
    speed: list[float | None] = [None] * count
    target: list[float | None] = [None] * count
    brake: list[bool | None] = [None] * count
    points: list[Any] = [None] * count  # a valid frame's checkpoints as nested lists
    for position, i in enumerate(valid):
        speed[i] = float(values["speed"][position])
        target[i] = float(target_speed[position])
        brake[i] = bool(should_brake[position])
        points[i] = checkpoints[position].tolist()
    return {
        "speed": speed,
        "target_speed": target,
        "brake": brake,
        "checkpoints": pa.array(points, type=POINTS),
    }
