"""`index_dataset`: scan route folders in parallel worker processes and stream them into a manifest.

Routes are read in worker processes (one route per task) and their tables written, in route order,
straight into the Parquet writer, so memory holds a few routes at a time, not the dataset. When the
output already is a manifest of the same roots and format, routes whose files did not change
(same fingerprint) are copied from it instead of being read again.
"""

from __future__ import annotations

import dataclasses
import os
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from datacur.errors import ManifestError, ScanError
from datacur.manifest_metadata import (
    METADATA_KEY,
    SCHEMA_VERSION,
    check_replaceable,
    columns_as_written,
    parse_metadata,
)
from datacur.params import parse_params, parse_spec
from datacur.parquet_footer import Footer
from datacur.plugins import SCANNERS, load_plugin, plugin_names, plugin_version
from datacur.scanners import Scanner
from datacur.scanners.walk import manifest_text
from datacur.sharding import Shard
from datacur.wording import plural

# pyarrow (with numpy) is imported only once a route is to be read or the manifest written: a
# re-index that finds nothing changed does without it (0.40 -> 0.19 s; docs/performance.md).

#: progress(routes_done, routes_total, frames_done)
Progress = Callable[[int, int, int], None]


@dataclass
class _Counts:
    """What the routes read so far hold (IndexSummary's counts, while the index runs)."""

    routes_read: int = 0
    routes_reused: int = 0
    frames: int = 0
    invalid_frames: int = 0
    error_kinds: dict[str, int] = field(default_factory=dict)
    empty_routes: int = 0
    route_errors: int = 0
    undecodable_names: int = 0
    undecodable_routes: int = 0


@dataclass(frozen=True)
class IndexSummary:
    """What `index_dataset` did: counts for the terminal summary (`format()`) and for tests."""

    output: Path
    #: the scanner (the manifest's `format`) that read the routes
    scanner: str
    routes: int = 0
    routes_read: int = 0
    routes_reused: int = 0
    frames: int = 0
    invalid_frames: int = 0
    error_kinds: dict[str, int] = field(default_factory=dict)
    empty_routes: int = 0
    route_errors: int = 0
    #: names (route folder paths, files in sensor folders) that are not valid UTF-8, and the routes
    #: holding them: the manifest writes their undecodable bytes as `\xHH` (datacur.manifest.disk_path)
    undecodable_names: int = 0
    undecodable_routes: int = 0
    seconds: float = 0.0
    #: the shard indexed (`I/N`, datacur.sharding), None for the whole dataset
    shard: str | None = None
    #: False when no route changed since the manifest at `output` was written: it was left as it was
    rewritten: bool = True
    #: routes of the previous manifest at `output` that are gone from the dataset (re-index)
    routes_removed: int = 0

    @property
    def warning(self) -> str | None:
        """What `datacur index` warns about once, after the summary: names that are not valid UTF-8."""
        if not self.undecodable_names:
            return None
        verb = "is" if self.undecodable_names == 1 else "are"
        return (
            f"{plural(self.undecodable_names, 'name')} in {plural(self.undecodable_routes, 'route')} {verb} not valid UTF-8 "
            "(route folders, files in sensor folders); the manifest writes such bytes as \\xHH, "
            "datacur.disk_path(path) gives the path on disk (docs/manifest.md)"
        )

    def format(self) -> str:
        """The summary line; every count with a thousands separator, as every command prints them."""
        kinds = ", ".join(f"{kind} {count:,}" for kind, count in sorted(self.error_kinds.items()))
        removed = f", {self.routes_removed:,} removed" if self.routes_removed else ""
        reused = (
            f" ({self.routes_read:,} read, {self.routes_reused:,} unchanged{removed})"
            if self.routes_reused or self.routes_removed
            else ""
        )
        shard = f" of shard {self.shard}" if self.shard else ""
        return (
            f"indexed {plural(self.routes, 'route')}{shard}{reused}, {plural(self.frames, 'frame')} "
            f"({self.invalid_frames:,} invalid{': ' + kinds if kinds else ''}); "
            f"{plural(self.empty_routes, 'route')} without frames, {self.route_errors:,} with route errors; "
            f"{self.seconds:.1f} s -> {self.output}{'' if self.rewritten else ' (nothing changed: not rewritten)'}"
        )


def available_cores() -> int:
    """Cores this process may run on (respects CPU affinity, e.g. in containers and under taskset)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def default_output(roots: Sequence[str | os.PathLike[str]]) -> Path:
    """`manifests/<root folder name>.parquet`, after the first root."""
    return Path("manifests") / f"{Path(roots[0]).resolve().name}.parquet"


def detect_format(root: Path) -> str:
    """The name of the first installed scanner that recognises `root`."""
    for name in plugin_names(SCANNERS):
        if load_plugin(SCANNERS, name).detect(root):
            return name
    raise ScanError(
        f"{root}: no known dataset layout found (looked for: {', '.join(plugin_names(SCANNERS))}); "
        f"check the path, or force a format with --format{_above_routes(root, plugin_names(SCANNERS))}"
    )


def _above_routes(root: Path, formats: Sequence[str]) -> str:
    """A hint when `root` is itself a route folder of one of `formats` (`datacur index data/Town12_...`).

    Asked through each scanner's own find_routes, on a temporary folder holding only a link to
    `root` under its name: the scanner finds exactly that link when it takes `root` for a route. Only
    on the error path; it lists nothing beside `root`.
    """
    try:
        with tempfile.TemporaryDirectory(prefix="datacur-route-") as folder:
            link = Path(folder) / root.name
            link.symlink_to(root.resolve(), target_is_directory=True)
            for name in formats:
                if load_plugin(SCANNERS, name).find_routes(Path(folder)) == [link]:
                    return f"; it is a {name} route folder itself: give the folder above it ({root.resolve().parent})"
    except OSError:  # no temporary folder or no links here: the error goes out without the hint
        return ""
    return ""


def _check_roots_apart(roots: Sequence[str]) -> None:
    """ScanError when a root is given twice or lies inside another: its routes would be read twice
    under two names (the route check in index_dataset sees only equal relative paths)."""
    real = [os.path.realpath(root) for root in roots]
    for later in range(len(real)):
        for earlier in range(later):
            if real[later] == real[earlier]:
                raise ScanError(f"{manifest_text(roots[later])} is given twice as a root; give it once")
            for inner, outer in ((later, earlier), (earlier, later)):
                if os.path.commonpath([real[inner], real[outer]]) == real[outer]:
                    raise ScanError(
                        f"{manifest_text(roots[inner])} is inside {manifest_text(roots[outer])}, also a "
                        "root: its routes would be indexed twice; give only the outer one"
                    )


def configured_scanner(
    scanner: Scanner, raw: dict[str, Any], roots: Sequence[str]
) -> tuple[Scanner, dict[str, Any]]:
    """The scanner to run and its parsed parameters (datacur.params; a PluginError names a bad one).

    A scanner with a `configure(params, roots)` method returns a configured copy from it (it must
    stay picklable: it travels to the workers); one without it gets no parameters.
    """
    params = parse_params(scanner.params, raw, scanner.name, kind="scanner")
    configure = getattr(scanner, "configure", None)
    if configure is None:
        return scanner, {}
    configured: Scanner = configure(params, [Path(root) for root in roots])
    return configured, params if raw else {}


def _identity(metadata: dict[str, Any]) -> dict[str, Any]:
    """What must match for a manifest's routes to be reused: the dataset, the scanner, the shard."""
    keys = ("format", "roots", "scanner_version", "scanner_params", "shard")
    return {key: metadata.get(key) or None for key in keys}


def _previous_manifest(
    output: Path, footer: Footer | None, identity: dict[str, Any], scanner: Scanner
) -> dict[str, Any] | None:
    """The metadata of the manifest at `output` (whose footer is `footer`, None if there is none) if
    it is a manifest of `identity` (the same roots, format, scanner version and parameters, and
    shard) written by `datacur index` or `merge` with the scanner's columns, else None. A manifest
    of another schema version is None: its rows are never copied, every route is read again.

    Its columns are taken from its footer, without pyarrow, when the scanner's are fixed (a built-in
    scanner without `configure`: its columns change only with datacur's version, the manifest's
    `scanner_version`, which a test pins) and the file's Parquet schema is the one recorded when it
    was written; else (a third-party or configured scanner, a manifest written before the record)
    the Arrow schemas are compared."""
    if footer is None:
        return None
    try:
        metadata = parse_metadata(output, footer.key_value.get(METADATA_KEY))
    except ManifestError:
        return None
    if metadata.get("schema_version") != SCHEMA_VERSION:
        return None
    last = (metadata.get("lineage") or [{}])[-1]
    if last.get("command") not in ("index", "merge") or _identity(metadata) != _identity(identity):
        return None
    if _fixed_schema(scanner) and columns_as_written(footer):
        return metadata
    import pyarrow.parquet as pq

    if pq.read_schema(output).remove_metadata() != scanner.schema():
        return None
    return metadata


def _fixed_schema(scanner: Scanner) -> bool:
    """A built-in scanner whose schema does not depend on its roots or parameters."""
    return type(scanner).__module__.startswith("datacur.") and not hasattr(scanner, "configure")


def _unchanged(scanner: Scanner, route_dir: str, old: dict[str, Any] | None) -> bool:
    """Whether the route's fingerprint is the one recorded (a few stats: datacur.scanners.fingerprints)."""
    if old is None or old.get("fingerprint") is None:
        return False
    try:
        return bool(scanner.fingerprint(Path(route_dir)) == old["fingerprint"])
    except Exception:  # a route that cannot even be stat-ed is read (and its error recorded)
        return False


def index_dataset(
    roots: Sequence[str | os.PathLike[str]],
    output: str | os.PathLike[str] | None = None,
    fmt: str = "auto",
    workers: int | None = None,
    progress: Progress | None = None,
    scanner_params: dict[str, Any] | None = None,
    shard: Shard | None = None,
) -> IndexSummary:
    """Index the route folders under `roots` into one manifest at `output`; returns a summary.

    The manifest records each root as an absolute path (the `root` column and metadata), so its
    relative `*_path` columns resolve from any working folder (datacur.manifest.path_expr).
    `fmt` may carry the scanner's parameters (`roach:stats=FILE`, as `--filter NAME:k=v`), and
    `scanner_params` gives them from Python (over those of the spec); see `configured_scanner`.
    `shard` indexes only its share of the route folders (datacur.sharding; `datacur merge` joins
    the shards). When `output` already is a manifest of the same dataset, routes whose fingerprint
    did not change are copied from it, and when none changed it is not rewritten at all.
    """
    started = time.perf_counter()
    if isinstance(roots, str | bytes | os.PathLike):  # one root, not the characters of its path
        roots = [roots]
    absolute = [os.path.abspath(os.fsdecode(root)) for root in roots]
    if not absolute:
        raise ScanError("give at least one dataset root")
    for root in absolute:
        if not Path(root).is_dir():
            raise ScanError(f"{manifest_text(root)}: not a folder")
    _check_roots_apart(absolute)
    output = Path(output) if output is not None else default_output(absolute)
    footer = check_replaceable(output)  # before the scan, not after it
    fmt, raw_params = parse_spec(fmt, "scanner")
    raw_params.update(scanner_params or {})
    if fmt == "auto":
        fmt = detect_format(Path(absolute[0]))
    scanner, params = configured_scanner(load_plugin(SCANNERS, fmt), raw_params, absolute)

    # Paths as the manifest writes them (valid UTF-8, walk.manifest_text) key the routes; the
    # scanner gets the file-system paths.
    texts = {root: manifest_text(root) for root in absolute}
    routes: list[tuple[str, str, str]] = []  # (root, route folder, route relative to the root)
    seen: dict[str, str] = {}
    for root in absolute:
        found = scanner.find_routes(Path(root))
        if not found:
            raise ScanError(
                f"{texts[root]}: no {fmt} route folders found; check the path or the --format"
                + _above_routes(Path(root), [fmt])
            )
        for route_dir in found:
            route = manifest_text(route_dir.relative_to(root).as_posix())
            if route in seen:
                raise ScanError(
                    f"route {route} is in both {seen[route]} and {texts[root]}; index each copy separately"
                )
            seen[route] = texts[root]
            if shard is None or shard.contains(route):
                routes.append((root, str(route_dir), route))

    root_texts = [texts[root] for root in absolute]
    identity = {
        "format": fmt,
        "roots": root_texts,
        "scanner_version": plugin_version(SCANNERS, fmt),
        "scanner_params": params,
        "shard": shard.to_json() if shard is not None else None,
    }
    previous = _previous_manifest(output, footer, identity, scanner)
    old_routes = {(r.get("root"), r["route"]): r for r in (previous or {}).get("routes", [])}
    if type(scanner).__module__.startswith("datacur."):
        # A route indexed before the built-in scanners recorded `disk_bytes` is read again.
        old_routes = {key: info for key, info in old_routes.items() if "disk_bytes" in info}
    keys = [(texts[root], route) for root, _, route in routes]
    # The fingerprints are a few stats per route: taken here, before any worker process starts.
    unchanged = [
        _unchanged(scanner, route_dir, old_routes.get(key))
        for key, (_, route_dir, _) in zip(keys, routes, strict=True)
    ]
    counts = _Counts()
    if previous is not None and all(unchanged) and list(old_routes) == keys:
        for key in keys:  # nothing changed: the manifest is left as it is, not even rewritten
            _count(counts, old_routes[key])
        counts.routes_reused = len(keys)
        if progress is not None:
            progress(len(keys), len(keys), counts.frames)
        return IndexSummary(
            output,
            fmt,
            len(keys),
            seconds=time.perf_counter() - started,
            shard=shard.format() if shard else None,
            rewritten=False,
            **dataclasses.asdict(counts),
        )

    # Something is read or written from here on: the worker pool, pyarrow.
    from datacur.pool import chunk_length, run_tasks
    from datacur.scanners.worker import route_tables, scan_batch

    to_read = [
        (root, route_dir) for (root, route_dir, _), same in zip(routes, unchanged, strict=True) if not same
    ]
    # A worker costs ~0.3-0.5 s to start, a route ~20 ms to read: a re-index that reads a handful of
    # routes reads them here, unless --workers asks otherwise.
    workers = max(1, min(workers or min(available_cores(), len(to_read) // 8), len(to_read)))
    builtin_scanner = type(scanner).__module__.startswith("datacur.")
    # The routes go to the workers in batches (chunks of one batch), each sent back as one message.
    # The workers start now and import what they need while this process imports pyarrow.
    size = chunk_length(len(to_read), workers)
    jobs = [(scanner, to_read[i : i + size]) for i in range(0, len(to_read), size)]
    batches = run_tasks(scan_batch, jobs, workers, builtin_scanner, chunk_size=1)
    old_rows = None
    try:
        from datacur.manifest import ManifestWriter, lineage_step, new_metadata
        from datacur.route_rows import RouteRows

        schema = scanner.schema()
        results = route_tables(batches, schema)
        route_infos: list[dict[str, Any]] = []
        old_rows = RouteRows(output) if any(unchanged) else None
        with ManifestWriter(output, schema) as writer:
            for done, (key, same) in enumerate(zip(keys, unchanged, strict=True), start=1):
                if same and old_rows is not None:
                    for piece in old_rows.take(key):
                        writer.write(piece)
                    info = old_routes[key]
                    counts.routes_reused += 1
                else:
                    _, rows, info = next(results)
                    if rows is not None:
                        writer.write(rows)
                    counts.routes_read += 1
                route_infos.append(info)
                _count(counts, info)
                if progress is not None:
                    progress(done, len(keys), counts.frames)
            next(results, None)  # every result is in: let the workers finish and exit
            parameters = {
                "roots": root_texts,
                "format": fmt,
                **({"scanner_params": params} if params else {}),
                **({"shard": shard.format()} if shard else {}),
                "workers": workers,
                "output": manifest_text(str(output)),
            }
            step = lineage_step(
                "index",
                parameters,
                None,
                writer.rows,
                routes_read=counts.routes_read,
                routes_reused=counts.routes_reused,
                seconds=round(time.perf_counter() - started, 3),
            )
            metadata = new_metadata(fmt, root_texts, scanner.fps, route_infos, [step])
            writer.metadata = {**metadata, **{k: v for k, v in identity.items() if v}}
    finally:
        batches.close()  # stops the worker processes, also after an error
        if old_rows is not None:
            old_rows.close()
    seconds = time.perf_counter() - started  # including the last row group's write
    return IndexSummary(
        output,
        fmt,
        len(keys),
        seconds=seconds,
        shard=shard.format() if shard else None,
        routes_removed=len(old_routes.keys() - set(keys)),
        **dataclasses.asdict(counts),
    )


def _count(summary: _Counts, info: dict[str, Any]) -> None:
    frames = info.get("frames") or 0
    summary.frames += frames
    summary.invalid_frames += info.get("invalid_frames") or 0
    for kind, count in (info.get("error_kinds") or {}).items():
        summary.error_kinds[kind] = summary.error_kinds.get(kind, 0) + count
    summary.empty_routes += frames == 0
    summary.route_errors += bool(info.get("error"))
    undecodable = info.get("undecodable_names") or 0
    summary.undecodable_names += undecodable
    summary.undecodable_routes += undecodable > 0
