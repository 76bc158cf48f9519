"""The yardsticks of bench/run.py's issue-13 rows, each a whole command in a fresh process, as
`datacur` is timed. Nothing here imports datacur: a yardstick is what a user could write without it.

    python bench/yardsticks.py read-floor ROOT
        Walk ROOT; in a ProcessPoolExecutor with os.cpu_count() workers (one task per route
        folder, chunksize 4) read and gunzip (zlib.decompress(data, 31)) every
        measurements/*.json.gz file, nothing else. Prints the routes and files read.
    python bench/yardsticks.py read-floor ROOT BOXES.json
        The same, and in each route's task also read and gunzip the boxes files BOXES.json lists
        for that route ({measurements folder: [boxes file, ...]}): the files the index reads.
    python bench/yardsticks.py io-floor INPUT OUTPUT ROWS
        pyarrow.parquet.read_table(INPUT), then pq.write_table of its first ROWS rows (the
        defaults + zstd). Prints the seconds of both parts as JSON.
    python bench/yardsticks.py loop INPUT OUTPUT
        The default `datacur filter` chain (valid, route-policy tfpp, skip-first 10, label change
        at 0.1 m/s / 0.5 deg on 10 checkpoints with brake as 0, keep 14% of the rest by the
        seed-0 hash) decided per row in plain Python; writes the kept rows plus keep_reason.

The module imports only the standard library at the top, so the read floor's workers start
with nothing else loaded.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import sys
import time
import zlib
from concurrent.futures import ProcessPoolExecutor
from fractions import Fraction


def gunzip_files(paths: list[str]) -> int:
    """Read and gunzip each file; returns how many gunzipped (a corrupt one is read, not counted)."""
    count = 0
    for path in paths:
        with open(path, "rb") as handle:
            data = handle.read()
        try:
            zlib.decompress(data, 31)
        except zlib.error:  # a corrupt file (a synth with faults)
            continue
        count += 1
    return count


def read_route(job: tuple[str, list[str]]) -> int:
    """Read and gunzip every file of one route's measurements folder, then the boxes files listed
    for it; returns the files gunzipped."""
    measurements, boxes = job
    names = [name for name in os.listdir(measurements) if name.endswith(".json.gz")]
    return gunzip_files([os.path.join(measurements, name) for name in names]) + gunzip_files(boxes)


def read_floor(root: str, boxes_listing: str | None = None) -> None:
    folders = []
    for folder, subfolders, _ in os.walk(root):
        subfolders[:] = [name for name in subfolders if not name.startswith(".")]
        if "measurements" in subfolders:  # a route folder: read its measurements, look no deeper
            folders.append(os.path.join(folder, "measurements"))
            subfolders[:] = []
    boxes: dict[str, list[str]] = {}
    if boxes_listing is not None:
        with open(boxes_listing, encoding="utf-8") as handle:
            boxes = json.load(handle)
    jobs = [(folder, boxes.get(os.path.abspath(folder), [])) for folder in folders]
    with ProcessPoolExecutor(os.cpu_count()) as pool:
        files = sum(pool.map(read_route, jobs, chunksize=4))
    print(json.dumps({"routes": len(folders), "files": files}))


def io_floor(source: str, target: str, rows: int) -> None:
    import pyarrow.parquet as pq

    started = time.perf_counter()
    table = pq.read_table(source)
    read = time.perf_counter()
    pq.write_table(table.slice(0, rows), target, compression="zstd")
    written = time.perf_counter()
    print(json.dumps({"read": read - started, "write": written - read, "rows": min(rows, table.num_rows)}))


# --- the per-row loop: the default chain's rules (docs/curation-rules.md, datacur/filters/*.py) ---

SKIP_FIRST = 10
SPEED_THRESHOLD = 0.1
ANGLE_THRESHOLD = 0.5
CHECKPOINTS = 10
KEEP_RANDOM = 0.14
SEED = 0
FAILED_STATUSES = {
    "Failed - Agent couldn't be set up",
    "Failed",
    "Failed - Simulation crashed",
    "Failed - Agent crashed",
}
MASK64 = (1 << 64) - 1
#: Rows converted to Python objects at a time (the whole 1M rows at once would take gigabytes).
BATCH_ROWS = 65_536


def splitmix64(value: int) -> int:
    z = (value + 0x9E3779B97F4A7C15) & MASK64
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & MASK64
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & MASK64
    return z ^ (z >> 31)


def retained(route: str, frame: int, threshold: int) -> bool:
    """The random draw: splitmix64(splitmix64(seed) ^ blake2b-8(route) ^ splitmix64(frame)) < p * 2**64."""
    key = int.from_bytes(hashlib.blake2b(route.encode("utf-8"), digest_size=8).digest(), "little")
    return splitmix64(splitmix64(SEED) ^ key ^ splitmix64(frame & MASK64)) < threshold


def route_dropped(route: str, status: str | None, score: float | None, infractions, min_speed) -> bool:
    """TF++'s route rule (route-policy tfpp)."""
    if route.rsplit("/", 1)[-1].startswith("FAILED_"):
        return True
    if status is None or score is None:
        return True
    only_min_speed = infractions is not None and min_speed is not None and infractions == min_speed
    if score < 100.0 and not only_min_speed:
        return True
    return status in FAILED_STATUSES


def label(brake: bool | None, target_speed: float | None, points, count: int | None):
    """(speed label, checkpoint angles) of a valid frame; None stands for an unknown part."""
    speed = None if brake is None else 0.0 if brake else target_speed
    if points is not None and count is not None:
        points = points[:count]
    if not points:
        return speed, None
    points = list(points[:CHECKPOINTS])
    points += [points[-1]] * (CHECKPOINTS - len(points))
    angles = []
    for point in points:
        if point is None or point[0] is None or point[1] is None:
            return speed, None
        angles.append(math.degrees(math.atan2(point[1], point[0])))
    return speed, angles


def wrap180(degrees: float) -> float:
    return degrees - 360.0 if degrees >= 180.0 else degrees + 360.0 if degrees < -180.0 else degrees


def is_label_change(now, before) -> bool:
    if before is None:
        return True
    (speed, angles), (speed_before, angles_before) = now, before
    if speed is None or speed_before is None or not abs(speed - speed_before) <= SPEED_THRESHOLD:
        return True  # `not <=`: an unknown or NaN label counts as a change
    if angles is None or angles_before is None:
        return True
    return any(not abs(wrap180(a - b)) <= ANGLE_THRESHOLD for a, b in zip(angles, angles_before, strict=True))


def loop(source: str, target: str) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pq.read_table(source)
    names = table.schema.names
    count_column = "checkpoints_count" if "checkpoints_count" in names else None
    route_columns = ["route_status", "route_score", "num_infractions", "infractions_min_speed_infractions"]
    keys, routes_ok, labels = [], [], {}
    for offset in range(0, table.num_rows, BATCH_ROWS):  # pass 1: every row's key, route rule and label
        part = table.slice(offset, BATCH_ROWS)
        columns = {
            name: part.column(name).to_pylist()
            for name in ["route", "frame", "valid", "brake", "target_speed", "checkpoints", *route_columns]
        }
        counts = part.column(count_column).to_pylist() if count_column else [None] * part.num_rows
        for route, frame, valid, brake, speed, points, count, status, score, infractions, min_speed in zip(
            *(columns[name] for name in ["route", "frame", "valid", "brake", "target_speed", "checkpoints"]),
            counts,
            *(columns[name] for name in route_columns),
            strict=True,
        ):
            keys.append((route, frame, bool(valid)))
            routes_ok.append(not route_dropped(route, status, score, infractions, min_speed))
            if valid:
                labels[(route, frame)] = label(brake, speed, points, count)
    threshold = math.ceil(Fraction(KEEP_RANDOM) * (1 << 64))
    kept, reasons = [], []
    for (route, frame, valid), route_ok in zip(keys, routes_ok, strict=True):  # pass 2: decide
        reason = None
        if valid and route_ok and frame is not None and frame >= SKIP_FIRST:
            if is_label_change(labels[(route, frame)], labels.get((route, frame - 1))):
                reason = "label_change"
            elif retained(route, frame, threshold):
                reason = "random"
        kept.append(reason is not None)
        if reason is not None:
            reasons.append(reason)
    result = table.filter(pa.array(kept, pa.bool_())).append_column(
        "keep_reason", pa.array(reasons, pa.string())
    )
    pq.write_table(result, target, compression="zstd")
    print(json.dumps({"rows_in": table.num_rows, "rows_out": result.num_rows}))


def main() -> None:
    command, *args = sys.argv[1:]
    if command == "read-floor":
        read_floor(*args)
    elif command == "io-floor":
        io_floor(args[0], args[1], int(args[2]))
    elif command == "loop":
        loop(*args)
    else:
        raise SystemExit(f"unknown yardstick {command!r}")


if __name__ == "__main__":
    main()
