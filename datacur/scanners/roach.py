"""The Roach scanner (docs/roach.md, layout in docs/formats/roach-hdf5.md): `expert/NNNN.h5` episodes,
one `step_N` group per saved 10 Hz tick.

One row per step group. Only the small datasets are read (a few numbers per step); the images are
listed as paths inside the file (`expert/0000.h5#/step_N/obs/central_rgb/data`) and never read.
Roach stores no target speed and no route points, so, as for Bench2Drive (the same
`bench2drive_scan.derive_labels`), they are derived from the episode's own future and flagged in the
`derived_labels` column: the GNSS track is projected to metres (local equirectangular around the
episode's first valid fix) into CARLA-like world coordinates, checkpoints are points on the future
track in each step's ego frame (heading = the IMU compass), the target speed is the forward speed
1 s later (0 while braking).
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from datacur.errors import PluginError
from datacur.params import Param
from datacur.scanners import RouteScan, Scanner
from datacur.scanners.bench2drive_scan import derive_labels
from datacur.scanners.columns import build_table, frame_counts
from datacur.scanners.walk import manifest_text, undecodable_names
from datacur.schema import POINTS, base_fields

EARTH_RADIUS = 6378137.0  # CARLA's equatorial radius (its geo-reference transform uses it)
EPISODE_FOLDER = "expert"
DERIVED = "target_speed,checkpoints"
CAMERAS = ("central_rgb", "left_rgb", "right_rgb")
#: The per-step datasets read: (path in the step group, dtype kind "f"/"i", element count, required).
DATASETS = (
    ("obs/central_rgb/frame", "i", 1, True),
    ("obs/gnss/gnss", "f", 3, True),
    ("obs/gnss/imu", "f", 7, True),
    ("obs/gnss/command", "i", 1, True),
    ("obs/speed/speed", "f", 1, True),
    ("obs/speed/speed_xy", "f", 1, False),
    ("obs/speed/forward_speed", "f", 1, True),
    ("supervision/action", "f", 3, True),
)
#: Roach's episode statistics counted as infractions (stored per km completed): stat key -> column.
INFRACTIONS = (
    "collisions_layout",
    "collisions_vehicle",
    "collisions_pedestrian",
    "collisions_others",
    "red_light",
    "stop_infraction",
    "route_dev",
    "vehicle_blocked",
)
ROUTE_FIELDS = [
    pa.field("route_completion", pa.float64()),
    pa.field("route_penalty", pa.float64()),
    pa.field("num_infractions", pa.int32()),
    pa.field("infractions_min_speed_infractions", pa.int32()),
    *[pa.field(f"infractions_{key}", pa.int32()) for key in INFRACTIONS],
]
STEP_FIELDS = [
    pa.field("carla_frame", pa.int64()),
    pa.field("critical", pa.bool_()),
    pa.field("throttle", pa.float64()),
    pa.field("steer", pa.float64()),
    pa.field("control_brake_value", pa.float64()),
    pa.field("command", pa.int32()),
    pa.field("forward_speed", pa.float64()),
    pa.field("speed_xy", pa.float64()),
    pa.field("compass", pa.float64()),
    pa.field("latitude", pa.float64()),
    pa.field("longitude", pa.float64()),
    pa.field("altitude", pa.float64()),
    pa.field("x", pa.float64()),
    pa.field("y", pa.float64()),
    pa.field("theta", pa.float64()),
    pa.field("derived_labels", pa.string()),
]
PARAMS = (
    Param("stats", "str", "", "Roach's outputs/ep_stat_buffer_<env_idx>.json: route status and score"),
    Param(
        "first_episode",
        "int",
        0,
        "episode number of the stats file's first entry (env_idx x episodes per env)",
        minimum=0,
    ),
    Param("brake_threshold", "float", 0.5, "brake action above which `brake` is true", minimum=0.0),
    Param("town", "str", "", "town of every episode (not stored in the files)"),
)


def roach_schema() -> pa.Schema:
    fields = base_fields() + ROUTE_FIELDS + STEP_FIELDS
    fields += [pa.field(f"{camera}_path", pa.string()) for camera in CAMERAS]
    return pa.schema(fields)


def _episode_files(folder: Path) -> list[Path]:
    try:
        return sorted(p for p in folder.iterdir() if p.suffix == ".h5" and p.is_file())
    except OSError:
        return []


def _is_pack_folder(root: Path) -> bool:
    from datacur.packs.layout import INDEX_NAME

    return (root / INDEX_NAME).is_file()


def project(latitude: np.ndarray, longitude: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """GNSS degrees -> CARLA-like world metres (x east, y south), local equirectangular around the
    first fix: x = R cos(lat0) dlon, y = -R dlat (angles in radians)."""
    if len(latitude) == 0:
        return np.zeros(0), np.zeros(0)
    lat0, lon0 = math.radians(latitude[0]), math.radians(longitude[0])
    x = EARTH_RADIUS * math.cos(lat0) * (np.radians(longitude) - lon0)
    y = -EARTH_RADIUS * (np.radians(latitude) - lat0)
    return x, y


def route_fields(stat: dict[str, Any] | None) -> dict[str, Any]:
    """Route-level values from one episode's statistics (docs/roach.md: status, score in percent,
    infraction counts = rate per km x km completed); every value null without statistics."""
    if stat is None:
        return {"route_status": None, "route_score": None}

    def number(key: str) -> float:
        value = stat.get(key)
        return float(value) if isinstance(value, int | float) and math.isfinite(value) else 0.0

    km = number("route_completed_in_km")
    counts = {f"infractions_{key}": round(number(key) * km) for key in INFRACTIONS}
    completed = number("is_route_completed") >= 1.0
    if completed:
        status = "Perfect" if number("score_composed") >= 1.0 and not any(counts.values()) else "Completed"
    elif number("timeout") > 0:
        status = "Failed - Agent timed out"
    elif counts["infractions_vehicle_blocked"]:
        status = "Failed - Agent got blocked"
    elif counts["infractions_route_dev"]:
        status = "Failed - Route deviation"
    else:
        status = "Failed"
    return {
        "route_status": status,
        "route_score": 100.0 * number("score_composed"),
        "route_completion": 100.0 * number("score_route"),
        "route_penalty": number("score_penalty"),
        "num_infractions": sum(counts.values()),
        "infractions_min_speed_infractions": 0,
        **counts,
    }


def read_stats(path: str) -> list[dict[str, Any]]:
    """The episode list of an ep_stat_buffer JSON ({actor: [stat, ...]}, actor `hero` or the only one)."""
    where = f"scanner 'roach' parameter stats: {path}"
    try:
        document = json.loads(Path(path).read_text())
    except OSError as error:
        raise PluginError(f"{where}: cannot read it ({error.strerror or error})") from None
    except ValueError as error:
        raise PluginError(f"{where}: not JSON ({error})") from None
    if isinstance(document, dict) and len(document) == 1:
        episodes = next(iter(document.values()))
    else:
        episodes = document.get("hero") if isinstance(document, dict) else None
    if not isinstance(episodes, list) or not all(isinstance(e, dict) for e in episodes):
        raise PluginError(
            f'{where}: expected {{"hero": [episode statistics, ...]}} as Roach\'s data_collect.py writes'
        )
    return episodes


def _read_step(group: Any) -> tuple[dict[str, Any], tuple[str, str] | None]:
    """The small datasets of one step group, or why they cannot be used (error kind, message)."""
    values: dict[str, Any] = {}
    for path, kind, size, required in DATASETS:
        dataset = group.get(path)
        if dataset is None or not hasattr(dataset, "dtype"):
            if required:
                return {}, ("missing_dataset", f"no {path}")
            continue
        if dataset.dtype.kind not in ("iu" if kind == "i" else kind):
            return {}, (
                "bad_dtype",
                f"{path} has dtype {dataset.dtype}, expected {'int' if kind == 'i' else 'float'}",
            )
        if dataset.size != size:
            return {}, ("bad_shape", f"{path} has shape {dataset.shape}, expected {size} value(s)")
        values[path] = np.asarray(dataset[()], dtype=np.float64 if kind == "f" else np.int64).reshape(-1)
    numbers = np.concatenate([v for p, v in values.items() if p != "obs/central_rgb/frame"])
    if not np.isfinite(numbers.astype(np.float64)).all():
        bad = [p for p, v in values.items() if not np.isfinite(v.astype(np.float64)).all()]
        return {}, ("non_finite", f"non-finite number in {', '.join(bad)}")
    values["critical"] = group.attrs.get("critical")
    values["cameras"] = [camera for camera in CAMERAS if f"obs/{camera}/data" in group]
    return values, None


class RoachScanner(Scanner):
    """Scanner for Roach (zhejz/carla-roach) HDF5 episodes, 10 Hz."""

    name = "roach"
    fps = 10.0
    params = PARAMS

    def __init__(self) -> None:
        self.options: dict[str, Any] = {param.name: param.default for param in PARAMS}
        self.stats: list[dict[str, Any]] | None = None

    def configure(self, params: dict[str, Any], roots: list[Path]) -> RoachScanner:
        """A copy with `params` (datacur.params-parsed); reads the statistics file once, here."""
        configured = copy.copy(self)
        configured.options = dict(params)
        configured.stats = read_stats(params["stats"]) if params["stats"] else None
        return configured

    def schema(self) -> pa.Schema:
        return roach_schema()

    def detect(self, root: Path) -> bool:
        if _is_pack_folder(root):
            return False
        folders = [root] if root.name == EPISODE_FOLDER else [root / EPISODE_FOLDER]
        folders += list(root.glob(f"*/{EPISODE_FOLDER}"))
        return any(_episode_files(folder) for folder in folders)

    def find_routes(self, root: Path) -> list[Path]:
        if root.name == EPISODE_FOLDER:
            return _episode_files(root)
        found: list[Path] = []
        for folder, subfolders, _ in os.walk(root):
            subfolders[:] = sorted(name for name in subfolders if not name.startswith("."))
            if os.path.basename(folder) == EPISODE_FOLDER:
                found += _episode_files(Path(folder))
        return sorted(found, key=lambda p: p.parts)

    def _stat(self, episode_file: Path) -> tuple[dict[str, Any] | None, str | None]:
        """The episode's statistics entry (by the number in its file name) and why there is none."""
        if self.stats is None:
            return None, None
        if not episode_file.stem.isdigit():
            return None, f"no episode number in {episode_file.name} to look up its statistics"
        position = int(episode_file.stem) - self.options["first_episode"]
        if not 0 <= position < len(self.stats):
            return None, f"no statistics for episode {episode_file.stem} in {self.options['stats']}"
        return self.stats[position], None

    def fingerprint(self, route_dir: Path) -> str:
        stat = os.stat(route_dir)
        digest = hashlib.blake2b(digest_size=16)
        digest.update(f"{stat.st_size}:{stat.st_mtime_ns}:{sorted(self.options.items())}".encode())
        digest.update(json.dumps(self._stat(route_dir)[0], sort_keys=True, default=str).encode())
        return digest.hexdigest()

    def scan_route(self, root: Path, route_dir: Path) -> RouteScan:
        import h5py

        relative = Path(route_dir).relative_to(root)
        route = manifest_text(relative.as_posix())
        stat, stats_problem = self._stat(Path(route_dir))
        route_values: dict[str, Any] = {
            "root": manifest_text(str(root)),
            "route": route,
            "scenario": None,
            "town": self.options["town"] or None,
            **route_fields(stat),
        }
        info: dict[str, Any] = {
            **{key: route_values[key] for key in ("route", "root", "scenario", "town")},
            "status": route_values["route_status"],
            "score_composed": route_values["route_score"],
            "stats_problem": stats_problem,
            "disk_bytes": os.stat(route_dir).st_size,
            "undecodable_names": undecodable_names(list(relative.parts)),
        }
        frames: list[int] = []
        steps: list[dict[str, Any]] = []
        errors: list[tuple[str, str] | None] = []
        try:
            with h5py.File(route_dir, "r") as file:
                names = {int(n[5:]): n for n in file if n.startswith("step_") and n[5:].isdigit()}
                for frame in sorted(names):
                    frames.append(frame)
                    try:
                        values, error = _read_step(file[names[frame]])
                    except (OSError, KeyError, RuntimeError, ValueError, TypeError) as problem:
                        values, error = {}, ("unreadable", f"cannot read: {problem}")
                    steps.append(values)
                    errors.append(None if error is None else (error[0], f"{names[frame]}: {error[1]}"))
        except (OSError, RuntimeError, ValueError) as problem:
            info.update(
                frames=0, error=manifest_text(f"{relative.as_posix()}: not a readable HDF5 file ({problem})")
            )
            return RouteScan(pa.Table.from_pylist([], schema=self.schema()), info)
        columns = self._columns(frames, steps, errors)
        paths = {
            f"{camera}_path": [
                f"{route}#/step_{frame}/obs/{camera}/data" if camera in step.get("cameras", ()) else None
                for frame, step in zip(frames, steps, strict=True)
            ]
            for camera in CAMERAS
        }
        table = build_table(self.schema(), frames, errors, route_values, paths, columns)
        info.update(frame_counts(errors), error=None if frames else "no step groups in the episode file")
        return RouteScan(table, info)

    def _columns(
        self, frames: list[int], steps: list[dict[str, Any]], errors: list[tuple[str, str] | None]
    ) -> dict[str, list[Any] | pa.Array]:
        """Per-step columns; the derived labels from the valid steps, in step order."""
        valid = [i for i, error in enumerate(errors) if error is None]

        def stacked(path: str, width: int) -> np.ndarray:
            return np.array([steps[i][path] for i in valid], dtype=np.float64).reshape(len(valid), width)

        gnss, imu, action = (
            stacked("obs/gnss/gnss", 3),
            stacked("obs/gnss/imu", 7),
            stacked("supervision/action", 3),
        )
        forward = stacked("obs/speed/forward_speed", 1)[:, 0]
        brake = action[:, 2] > self.options["brake_threshold"]
        x, y = project(gnss[:, 0], gnss[:, 1])
        compass = imu[:, 6]
        checkpoints, target_speed = derive_labels(
            np.array([frames[i] for i in valid], dtype=np.int64), x, y, compass, forward, brake, self.fps
        )
        count = len(frames)
        per_valid: dict[str, Any] = {
            "speed": stacked("obs/speed/speed", 1)[:, 0],
            "target_speed": target_speed,
            "brake": brake,
            "throttle": action[:, 0],
            "steer": action[:, 1],
            "control_brake_value": action[:, 2],
            "forward_speed": forward,
            "compass": compass,
            "theta": compass,
            "latitude": gnss[:, 0],
            "longitude": gnss[:, 1],
            "altitude": gnss[:, 2],
            "x": x,
            "y": y,
        }
        columns: dict[str, list[Any] | pa.Array] = {}
        for name, values in per_valid.items():
            column: list[Any] = [None] * count
            for position, i in enumerate(valid):
                column[i] = values[position].item()
            columns[name] = column
        points: list[Any] = [None] * count
        for position, i in enumerate(valid):
            points[i] = checkpoints[position].tolist()
        columns["checkpoints"] = pa.array(points, type=POINTS)
        columns["derived_labels"] = [DERIVED if error is None else None for error in errors]
        columns["carla_frame"] = [
            int(step["obs/central_rgb/frame"][0]) if "obs/central_rgb/frame" in step else None
            for step in steps
        ]
        columns["command"] = [int(step["obs/gnss/command"][0]) if step else None for step in steps]
        columns["speed_xy"] = [
            float(step["obs/speed/speed_xy"][0]) if "obs/speed/speed_xy" in step else None for step in steps
        ]
        columns["critical"] = [
            bool(step["critical"]) if step.get("critical") is not None else None for step in steps
        ]
        return columns


SCANNER = RoachScanner()
