"""A settled route's fingerprint keeps its exact form: manifests record it, and a re-index by a
newer datacur must find the routes of an older one unchanged (same stats, same string)."""

import hashlib
import os
import time

from datacur.scanners.fingerprints import SETTLED, folder_fingerprint


def test_the_settled_fingerprint_is_the_digest_of_its_stat_lines(tmp_path):
    route = tmp_path / "Town12_Rep0_route"
    (route / "rgb").mkdir(parents=True)
    (route / "lidar").mkdir()
    (route / "results.json.gz").write_bytes(b"x" * 17)
    old = time.time() - 3600
    for path in (route / "rgb", route / "lidar", route / "results.json.gz", route):
        os.utime(path, (old, old))
    folders, files = ("rgb", "boxes", "lidar"), ("results.json.gz", "missing.json")
    lines = []
    for name in ("", *folders):
        path = route / name if name else route
        value = (path.stat().st_ino, path.stat().st_mtime_ns) if path.exists() else None
        lines.append(f"{name}:{value}\n")
    for name in files:
        path = route / name
        value = (path.stat().st_size, path.stat().st_mtime_ns) if path.exists() else None
        lines.append(f"{name}:{value}\n")
    expected = SETTLED + hashlib.blake2b("".join(lines).encode(), digest_size=16).hexdigest()
    assert folder_fingerprint(route, folders, files) == (expected, False)
    os.utime(route / "rgb")  # a file added now: the folder is fresh
    assert folder_fingerprint(route, folders, files)[1] is True
