"""The task a worker process runs for one route. Imports only what scanners need (no polars), so that
spawned workers start fast."""

from __future__ import annotations

import gc
from pathlib import Path

from datacur.scanners import RouteScan, Scanner


def scan_task(task: tuple[Scanner, str, str, str | None]) -> tuple[str, RouteScan | None, dict]:
    """Worker: read one route, unless its fingerprint matches the one in the previous manifest.

    A scanner may put the fingerprint in `info` itself (taken from the listing it reads anyway, before
    reading the files); otherwise it is asked for one.
    """
    scanner, root, route_dir, old_fingerprint = task
    gc.disable()  # parsed frames are plain trees of many small objects: collecting them is wasted time
    try:
        fingerprint = scanner.fingerprint(Path(route_dir)) if old_fingerprint is not None else None
        if fingerprint is not None and fingerprint == old_fingerprint:
            return "reused", None, {"fingerprint": fingerprint}
        scan = scanner.scan_route(Path(root), Path(route_dir))
        if "fingerprint" not in scan.info:
            scan.info["fingerprint"] = fingerprint or scanner.fingerprint(Path(route_dir))
    except Exception as error:  # a route that cannot be read at all is recorded, never fatal
        route = Path(route_dir).relative_to(root).as_posix()
        info = {"route": route, "root": root, "frames": 0, "error": f"route could not be read: {error}"}
        return "failed", None, info
    finally:
        gc.enable()
    return "scanned", scan, scan.info
