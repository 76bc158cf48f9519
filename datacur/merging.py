"""`merge_manifests`: join the shard manifests of `datacur index --shard I/N` into one manifest.

The result is the manifest one `datacur index` of the whole dataset writes: the same rows in the same
route order, the same routes table. Rows are streamed route by route from the shards' row groups
(`datacur.route_rows`), never concatenated in memory. Before anything is written, the shards are
checked to be of one dataset and one scanner: schema version, format, roots, fps, scanner version
and parameters, columns; each route is in one shard only; and, when the shards record their count
N, every shard 0..N-1 is there (a missing one is an error unless `allow_missing`).
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import Any

import pyarrow.parquet as pq

from datacur.errors import ManifestError
from datacur.indexing import default_output
from datacur.manifest import ManifestWriter, check_replaceable, lineage_step, new_metadata, read_metadata
from datacur.route_rows import RouteKey, RouteRows
from datacur.scanners.walk import disk_path, manifest_text
from datacur.sharding import Shard
from datacur.wording import plural

#: Metadata keys every shard must share, with how a mismatch is described.
SAME = (
    ("schema_version", "schema versions"),
    ("format", "formats"),
    ("roots", "dataset roots"),
    ("fps", "frame rates"),
    ("scanner_version", "scanner versions"),
    ("scanner_params", "scanner parameters"),
)


@dataclass(frozen=True)
class MergeSummary:
    """What `merge_manifests` did: `format()` is the summary line, `warning` the missing shards."""

    output: Path
    inputs: int
    routes: int
    frames: int
    #: the shard count the inputs record (None for manifests indexed without --shard)
    shard_count: int | None = None
    #: shards of that count that were not given (merged anyway with allow_missing)
    missing: tuple[int, ...] = ()
    seconds: float = 0.0

    @property
    def warning(self) -> str | None:
        if not self.missing:
            return None
        return (
            f"merged without {_shards(self.missing, self.shard_count)}: their routes are not in {self.output}"
        )

    def format(self) -> str:
        of = f" (shards of {self.shard_count})" if self.shard_count else ""
        return (
            f"merged {plural(self.inputs, 'manifest')}{of}: {plural(self.routes, 'route')}, {plural(self.frames, 'frame')}; "
            f"{self.seconds:.1f} s -> {self.output}"
        )


def _shards(indices: tuple[int, ...] | list[int], count: int | None) -> str:
    return "shard(s) " + ", ".join(f"{index}/{count}" for index in indices)


def route_order(roots: list[str], key: RouteKey) -> tuple[int, tuple[str, ...]]:
    """Where a route comes in a one-process index: by root, then by the parts of its path (as the
    scanners' `find_routes` sort route folders)."""
    root, route = key
    return roots.index(root) if root in roots else len(roots), PurePosixPath(disk_path(route)).parts


def merge_manifests(
    inputs: Sequence[str | os.PathLike[str]],
    output: str | os.PathLike[str] | None = None,
    allow_missing: bool = False,
) -> MergeSummary:
    """Merge shard manifests into `output` (atomically; ManifestError naming the problem otherwise).

    `output` defaults to `manifests/<root folder name>.parquet`, as `datacur index` does.
    """
    started = time.perf_counter()
    paths = [Path(path) for path in inputs]
    if not paths:
        raise ManifestError("give the shard manifests to merge")
    metadata = [read_metadata(path) for path in paths]
    _check_alike(paths, metadata)
    count, missing = _check_shards(paths, metadata, allow_missing)
    owner: dict[RouteKey, Path] = {}
    infos: dict[RouteKey, dict[str, Any]] = {}
    for path, meta in zip(paths, metadata, strict=True):
        for info in meta.get("routes", []):
            key = (info.get("root") or meta["roots"][0], info["route"])
            if key in owner:
                raise ManifestError(
                    f"route {key[1]} is in both {owner[key]} and {path}; merge each shard once "
                    "(shards of one --shard count never share a route)"
                )
            owner[key], infos[key] = path, info
    roots = list(metadata[0]["roots"])
    output = Path(output) if output is not None else default_output(roots)
    order = sorted(infos, key=lambda key: route_order(roots, key))
    schema = pq.read_schema(paths[0]).remove_metadata()
    check_replaceable(output)
    with ExitStack() as stack:
        rows = {path: stack.enter_context(RouteRows(path)) for path in paths}
        with ManifestWriter(output, schema) as writer:
            for key in order:
                for piece in rows[owner[key]].take(key):
                    writer.write(piece)
            first = metadata[0]
            lineage = [step for meta in metadata for step in meta.get("lineage", [])]
            parameters = {
                "inputs": [manifest_text(str(path)) for path in paths],
                "shards": count,
                **({"missing_shards": list(missing)} if missing else {}),
                "output": manifest_text(str(output)),
            }
            rows_in = sum(shard.num_rows for shard in rows.values())
            step = lineage_step(
                "merge", parameters, rows_in, writer.rows, seconds=round(time.perf_counter() - started, 3)
            )
            merged = new_metadata(
                first["format"], roots, first["fps"], [infos[k] for k in order], [*lineage, step]
            )
            extra = {key: first[key] for key in ("scanner_version", "scanner_params") if first.get(key)}
            writer.metadata = {**merged, **extra}
    frames = sum(int(infos[key].get("frames") or 0) for key in order)
    return MergeSummary(output, len(paths), len(order), frames, count, missing, time.perf_counter() - started)


def _check_alike(paths: list[Path], metadata: list[dict[str, Any]]) -> None:
    """ManifestError unless every input is an index manifest of the same dataset, scanner and columns."""
    resolved: dict[Path, Path] = {}
    for path in paths:
        if path.resolve() in resolved:
            raise ManifestError(f"{path} is given twice; give each shard manifest once")
        resolved[path.resolve()] = path
    for path, meta in zip(paths, metadata, strict=True):
        last = (meta.get("lineage") or [{}])[-1].get("command")
        if last != "index":
            raise ManifestError(
                f"{path}: not a manifest written by datacur index (its last step is {last!r}); "
                "merge the shard manifests of `datacur index --shard I/N`, before filtering"
            )
    first_path, first = paths[0], metadata[0]
    first_schema = pq.read_schema(first_path).remove_metadata()
    for path, meta in zip(paths[1:], metadata[1:], strict=True):
        for key, what in SAME:
            if meta.get(key) != first.get(key):
                raise ManifestError(
                    f"{first_path} and {path} differ in {key} ({first.get(key)!r} vs {meta.get(key)!r}): "
                    f"shards of different {what} cannot be merged; index them the same way"
                )
        if pq.read_schema(path).remove_metadata() != first_schema:
            raise ManifestError(f"{first_path} and {path} have different columns; index them the same way")


def _check_shards(
    paths: list[Path], metadata: list[dict[str, Any]], allow_missing: bool
) -> tuple[int | None, tuple[int, ...]]:
    """The shard count the inputs record and the missing shards; ManifestError for a mix of shard
    counts, a shard given twice, or missing shards (unless `allow_missing`)."""
    shards = [Shard.from_json(meta.get("shard")) for meta in metadata]
    if all(shard is None for shard in shards):
        return None, ()
    counts = {shard.count for shard in shards if shard is not None}
    if None in shards or len(counts) > 1:
        described = ", ".join(
            f"{path} ({shard.format() if shard else 'not a shard'})"
            for path, shard in zip(paths, shards, strict=True)
        )
        raise ManifestError(f"the manifests are not shards of one --shard count: {described}")
    count = counts.pop()
    given: dict[int, Path] = {}
    for path, shard in zip(paths, shards, strict=True):
        assert shard is not None
        if shard.index in given:
            raise ManifestError(f"shard {shard.format()} is given twice: {given[shard.index]} and {path}")
        given[shard.index] = path
    missing = tuple(index for index in range(count) if index not in given)
    if missing and not allow_missing:
        raise ManifestError(
            f"missing {_shards(missing, count)} (the shards record {count}); give every shard "
            "manifest, re-run the failed shard tasks, or merge what is there with --allow-missing"
        )
    return count, missing
