"""The PDM-Lite / CARLA-garage scanner (docs/formats/pdm-lite.md).

A route folder is any folder holding a `measurements/` folder or a `results.json.gz`, or named like
one (`<Town>_Rep<r>_...`, possibly `FAILED_`-prefixed), found at any depth below the root.

This module is the layout: finding routes, fingerprinting them, and the sensor folders. It imports
neither pyarrow nor msgspec, so a re-index that finds nothing changed runs without them; reading a
route is datacur.scanners.pdm_lite_scan.
"""

from __future__ import annotations

import hashlib
import os
import re
from collections.abc import Set
from pathlib import Path
from typing import TYPE_CHECKING

from datacur.scanners import RouteScan, Scanner
from datacur.scanners.fingerprints import folder_fingerprint
from datacur.scanners.walk import DETECT_DEPTH, find_folders, frames_from_names, list_names

if TYPE_CHECKING:
    import pyarrow as pa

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


def _is_route_folder(path: str, names: Set[str]) -> bool:
    # the name first: a folder named like a route is one without listing it (find_folders)
    return bool(ROUTE_NAME.match(os.path.basename(path))) or "measurements" in names or RESULTS in names


class PdmLiteScanner(Scanner):
    """Scanner for the PDM-Lite layout written by the CARLA-garage expert (4 Hz)."""

    name = "pdm-lite"
    fps = 4.0

    def schema(self) -> pa.Schema:
        from datacur.scanners.pdm_lite_schema import pdm_lite_schema

        return pdm_lite_schema()

    def detect(self, root: Path) -> bool:
        return bool(find_folders(root, _is_route_folder, limit=1, max_depth=DETECT_DEPTH))

    def find_routes(self, root: Path) -> list[Path]:
        return [Path(path) for path in find_folders(root, _is_route_folder)]

    def fingerprint(self, route_dir: Path) -> str:
        """The folder stats of a settled route (datacur.scanners.fingerprints); of a fresh one, the
        names in every sensor folder and the size and mtime of each measurements file."""
        settled, fresh = folder_fingerprint(route_dir, SUFFIXES, (RESULTS,))
        if not fresh:
            return settled
        listing = sensor_listing(route_dir)
        files = sorted(frames_from_names(listing["measurements"], ".json.gz").values())
        stats = {name: size_and_mtime(f"{route_dir}/measurements/{name}") for name in files}
        return full_fingerprint(listing, stats, size_and_mtime(f"{route_dir}/{RESULTS}"))

    def scan_route(self, root: Path, route_dir: Path) -> RouteScan:
        from datacur.scanners.pdm_lite_scan import scan_route

        return scan_route(self, root, route_dir)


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


SCANNER = PdmLiteScanner()
