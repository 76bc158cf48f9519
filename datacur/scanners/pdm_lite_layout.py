"""The PDM-Lite layout (docs/formats/pdm-lite.md): the sensor folders of a route, the route folder
name, and the full fingerprint of a route that is still being written.

Standard library only: format detection, route discovery and the fingerprints of a re-index
(datacur.scanners.pdm_lite) and the reading of a route (datacur.scanners.pdm_lite_scan) share it.
"""

from __future__ import annotations

import hashlib
import os
import re
from pathlib import Path

from datacur.scanners.walk import list_names

#: Sensor folders of a route and the file suffix in each: (folder, suffix, path column).
SENSOR_FOLDERS = (
    ("measurements", ".json.gz", "measurements_path"),
    ("boxes", ".json.gz", "boxes_path"),
    ("rgb", ".jpg", "rgb_path"),
    ("rgb_augmented", ".jpg", "rgb_augmented_path"),
    ("semantics", ".png", "semantics_path"),
    ("semantics_augmented", ".png", "semantics_augmented_path"),
    ("depth", ".png", "depth_path"),
    ("depth_augmented", ".png", "depth_augmented_path"),
    ("bev_semantics", ".png", "bev_semantics_path"),
    ("bev_semantics_augmented", ".png", "bev_semantics_augmented_path"),
    ("lidar", ".laz", "lidar_path"),
)
SUFFIXES = {folder: suffix for folder, suffix, _ in SENSOR_FOLDERS}
ROUTE_NAME = re.compile(r"^(?:FAILED_)?(?P<town>Town\d+(?:HD)?)_Rep(?P<repetition>\d+)_")
RESULTS = "results.json.gz"


def sensor_listing(route_dir: str | Path) -> dict[str, list[str]]:
    """The file names in each sensor folder of the route, sorted."""
    return {folder: sorted(list_names(f"{route_dir}/{folder}")) for folder, _, _ in SENSOR_FOLDERS}


def size_and_mtime(path: str) -> tuple[int, int] | None:
    """(st_size, st_mtime_ns) of the file at `path`, None if it cannot be stat-ed."""
    try:
        stat = os.stat(path)
    except OSError:
        return None
    return stat.st_size, stat.st_mtime_ns


def full_fingerprint(
    listing: dict[str, list[str]], stats: dict[str, tuple[int, int] | None], results: tuple[int, int] | None
) -> str:
    """Changes when a frame file appears or disappears, or a measurements or the results file changes.

    `stats`: (size, mtime_ns) of each measurements frame file, by name in sorted order (None: unreadable).
    """
    digest = hashlib.blake2b(digest_size=16)
    for folder, names in listing.items():
        # surrogateescape: a stray name that is not UTF-8 is hashed as its bytes (UTF-8 names as before)
        digest.update(f"{folder}:{','.join(names)}\n".encode("utf-8", "surrogateescape"))
    for name, stat in [*stats.items(), (RESULTS, results)]:
        digest.update(f"{name}:{stat}\n".encode())
    return digest.hexdigest()
