"""`datacur validate`: check a dataset's files and route folders before training on them.

- `files`: the per-file checks (exists, not empty, magic bytes; deep: decodes), run in worker
  processes; it imports no polars, so the workers start fast.
- `routes`: the per-route checks on the manifest's rows (vectorised polars): sensor files missing
  beside the measurements and the reverse, frame counts that differ between sensor folders, gaps
  in the frame indices, invalid frames, route errors.
- `run`: `validate(source)`, the verb: a manifest (its contract first) or a dataset root (indexed
  into a temporary manifest first), then every check; a `ValidationResult`.

This module only names the vocabulary (light, so the workers and the `exclude-problems` filter
import it cheaply).
"""

from __future__ import annotations

#: Every problem kind, in the order summaries list them and `exclude-problems` names a frame's
#: first one; with what it means.
PROBLEM_KINDS: dict[str, str] = {
    "contract": "the manifest breaks the manifest contract (docs/contract.md)",
    "route_error": "the route folder could not be read, has no frames or no results.json.gz",
    "missing_file": "a file the manifest names does not exist",
    "unreadable": "a file cannot be opened or read (permissions, a folder)",
    "empty_file": "a file of 0 bytes",
    "bad_magic": "a file does not start with the magic bytes of its type",
    "bad_gzip": "--deep: not gzip data, or corrupt",
    "truncated_gzip": "--deep: a gzip stream cut short",
    "bad_json": "--deep: a .json.gz file whose content is not JSON",
    "bad_image": "--deep: a PNG or JPEG whose header or chunks are broken or cut short",
    "bad_lidar": "--deep: a LAS/LAZ file whose public header is broken or cut short",
    "missing_sensor": "a frame with measurements lacks a sensor file its route has for other frames",
    "missing_measurements": "a frame with sensor files has no measurements file",
    "invalid_frame": "the index could not read the frame's measurements (the manifest's error)",
    "frame_count_mismatch": "a sensor folder of the route holds a different number of frames than the measurements",
    "frame_gap": "frame indices missing from every folder of the route",
}

#: The columns of the problem table, in order (`-o PROBLEMS.parquet` writes these).
PROBLEM_COLUMNS = ("kind", "route", "frame", "file", "message")
