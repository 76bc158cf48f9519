"""The Bench2Drive scanner (docs/formats/bench2drive.md): clips of 10 Hz `anno/NNNNN.json.gz` frames.

Bench2Drive has no expert target speed and no route checkpoints, so the scanner derives them from
the clip's own future ego poses (vectorised over the clip, docs/bench2drive.md):
- checkpoints: points on the future driven path at arc length 2.5, 3.5, ... m ahead (20 points),
  in the ego frame of the frame (x forward, y right); past the end of the clip the last point repeats;
- target speed: the ego speed 1 s later (10 frames; the last valid frame's speed near the end of a
  clip), 0 when `should_brake`; `brake` is `should_brake`.

This module finds and fingerprints clips, with the layout of datacur.scanners.bench2drive_layout,
and imports neither numpy nor pyarrow; reading a clip is datacur.scanners.bench2drive_scan.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Set
from pathlib import Path
from typing import TYPE_CHECKING

from datacur.scanners import RouteScan, Scanner
from datacur.scanners.bench2drive_layout import CLIP_NAME, FINGERPRINT_FOLDERS, SENSOR_FOLDERS
from datacur.scanners.fingerprints import folder_fingerprint
from datacur.scanners.walk import find_folders, list_frames

if TYPE_CHECKING:
    import pyarrow as pa


def _is_clip(path: str, names: Set[str]) -> bool:
    # the name first: a folder named like a clip is one without listing it (find_folders)
    return bool(CLIP_NAME.match(os.path.basename(path))) or "anno" in names


class Bench2DriveScanner(Scanner):
    """Scanner for Bench2Drive clips (Think2Drive expert, 10 Hz)."""

    name = "bench2drive"
    fps = 10.0

    def schema(self) -> pa.Schema:
        from datacur.scanners.bench2drive_scan import bench2drive_schema

        return bench2drive_schema()

    def detect(self, root: Path) -> bool:
        # Clips sit at <root>/<clip> or <root>/<set>/<clip>; looking no deeper keeps this cheap on other layouts.
        return bool(find_folders(root, lambda path, names: "anno" in names, limit=1, max_depth=2))

    def find_routes(self, root: Path) -> list[Path]:
        return [Path(path) for path in find_folders(root, _is_clip)]

    def fingerprint(self, route_dir: Path) -> str:
        """The folder stats of a settled clip (datacur.scanners.fingerprints); of a fresh one, the
        names in every sensor folder and the size and mtime of each anno file."""
        settled, fresh = folder_fingerprint(route_dir, FINGERPRINT_FOLDERS, ())
        if not fresh:
            return settled
        digest = hashlib.blake2b(digest_size=16)
        for folder, suffix, _ in SENSOR_FOLDERS:
            names = sorted(list_frames(os.path.join(route_dir, folder), suffix).values())
            digest.update(f"{folder}:{','.join(names)}\n".encode())  # frame names: ASCII
            if folder == "anno":
                for name in names:
                    stat = os.stat(os.path.join(route_dir, folder, name))
                    digest.update(f"{name}:{stat.st_size}:{stat.st_mtime_ns}\n".encode())
        return digest.hexdigest()

    def scan_route(self, root: Path, route_dir: Path) -> RouteScan:
        from datacur.scanners.bench2drive_scan import scan_route

        return scan_route(self, root, route_dir)


SCANNER = Bench2DriveScanner()
