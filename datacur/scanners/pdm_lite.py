"""The PDM-Lite / CARLA-garage scanner (docs/formats/pdm-lite.md).

A route folder is any folder holding a `measurements/` folder or a `results.json.gz`, or named like
one (`<Town>_Rep<r>_...`, possibly `FAILED_`-prefixed), found at any depth below the root.

This module finds and fingerprints routes, with the layout of datacur.scanners.pdm_lite_layout; it
imports neither pyarrow nor msgspec, so a re-index that finds nothing changed runs without them.
Reading a route is datacur.scanners.pdm_lite_scan.
"""

from __future__ import annotations

import os
from collections.abc import Sequence, Set
from pathlib import Path
from typing import TYPE_CHECKING

from datacur.scanners import RouteScan, Scanner
from datacur.scanners.fingerprints import folder_fingerprint
from datacur.scanners.pdm_lite_layout import (
    RESULTS,
    ROUTE_NAME,
    SUFFIXES,
    full_fingerprint,
    sensor_listing,
    size_and_mtime,
)
from datacur.scanners.walk import DETECT_DEPTH, find_folders, frames_from_names

if TYPE_CHECKING:
    import pyarrow as pa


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

    def scan_routes(self, routes: Sequence[tuple[Path, Path]]) -> list[RouteScan]:
        """scan_route of each (root, route folder), their tables built as one (docs/plugins.md)."""
        from datacur.scanners.pdm_lite_scan import scan_routes

        return scan_routes(self, routes)


SCANNER = PdmLiteScanner()
