"""`index_dataset`: scan route folders in parallel worker processes and stream them into a manifest.

Routes are read in worker processes (one route per task) and their tables written, in route order,
straight into the Parquet writer, so memory holds a few routes at a time, not the dataset. When the
output already is a manifest of the same roots and format, routes whose files did not change
(same fingerprint) are copied from it instead of being read again.
"""

from __future__ import annotations

import contextlib
import dataclasses
import multiprocessing
import os
import signal
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from datacur.errors import ManifestError, ScanError
from datacur.manifest import ManifestWriter, check_replaceable, lineage_step, new_metadata, read_metadata
from datacur.params import parse_params, parse_spec
from datacur.plugins import SCANNERS, load_plugin, plugin_names
from datacur.scanners import Scanner
from datacur.scanners.walk import manifest_text
from datacur.scanners.worker import from_ipc, init_worker, scan_task

Job = TypeVar("Job")
Result = TypeVar("Result")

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

    @property
    def warning(self) -> str | None:
        """What `datacur index` warns about once, after the summary: names that are not valid UTF-8."""
        if not self.undecodable_names:
            return None
        return (
            f"{self.undecodable_names:,} names in {self.undecodable_routes:,} routes are not valid UTF-8 "
            "(route folders, files in sensor folders); the manifest writes such bytes as \\xHH, "
            "datacur.disk_path(path) gives the path on disk (docs/manifest.md)"
        )

    def format(self) -> str:
        """The summary line; every count with a thousands separator, as every command prints them."""
        kinds = ", ".join(f"{kind} {count:,}" for kind, count in sorted(self.error_kinds.items()))
        reused = (
            f" ({self.routes_read:,} read, {self.routes_reused:,} unchanged)" if self.routes_reused else ""
        )
        return (
            f"indexed {self.routes:,} routes{reused}, {self.frames:,} frames "
            f"({self.invalid_frames:,} invalid{': ' + kinds if kinds else ''}); "
            f"{self.empty_routes:,} routes without frames, {self.route_errors:,} with route errors; "
            f"{self.seconds:.1f} s -> {self.output}"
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
        "check the path, or force a format with --format"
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


def _previous_manifest(output: Path, fmt: str, roots: list[str], schema: pa.Schema) -> dict[str, Any] | None:
    """The metadata of `output` if it is a manifest we can reuse routes from, else None."""
    if not output.is_file():
        return None
    try:
        metadata = read_metadata(output)
    except ManifestError:
        return None
    if (
        metadata.get("format") != fmt
        or metadata.get("roots") != roots
        or metadata.get("lineage", [{}])[-1].get("command") != "index"
    ):
        return None
    if pq.read_schema(output).remove_metadata() != schema:
        return None
    return metadata


def _route_slices(path: Path) -> tuple[pa.Table, dict[tuple[str, str], tuple[int, int]]]:
    """The previous manifest's table and, per (root, route), its (offset, length) row range.

    Rows of a route are contiguous (manifests are written route by route): find where the key changes.
    """
    table = pq.read_table(path)
    count = table.num_rows
    if count == 0:
        return table, {}
    roots, routes = table["root"], table["route"]
    changed = pc.or_(
        pc.not_equal(routes.slice(1), routes.slice(0, count - 1)),
        pc.not_equal(roots.slice(1), roots.slice(0, count - 1)),
    )
    starts = np.concatenate([[0], np.flatnonzero(changed.to_numpy(zero_copy_only=False)) + 1])
    lengths = np.diff(np.append(starts, count))
    keys = zip(roots.take(starts).to_pylist(), routes.take(starts).to_pylist(), strict=True)
    return table, {key: (int(s), int(n)) for key, s, n in zip(keys, starts, lengths, strict=True)}


def index_dataset(
    roots: Sequence[str | os.PathLike[str]],
    output: str | os.PathLike[str] | None = None,
    fmt: str = "auto",
    workers: int | None = None,
    progress: Progress | None = None,
    scanner_params: dict[str, Any] | None = None,
) -> IndexSummary:
    """Index the route folders under `roots` into one manifest at `output`; returns a summary.

    The manifest records each root as an absolute path (the `root` column and metadata), so its
    relative `*_path` columns resolve from any working folder (datacur.manifest.path_expr).
    `fmt` may carry the scanner's parameters (`roach:stats=FILE`, as `--filter NAME:k=v`), and
    `scanner_params` gives them from Python (over those of the spec); see `configured_scanner`.
    """
    started = time.perf_counter()
    absolute = [os.path.abspath(os.fsdecode(root)) for root in roots]
    if not absolute:
        raise ScanError("give at least one dataset root")
    for root in absolute:
        if not Path(root).is_dir():
            raise ScanError(f"{manifest_text(root)}: not a folder")
    output = Path(output) if output is not None else default_output(absolute)
    check_replaceable(output)  # before the scan, not after it
    fmt, raw_params = parse_spec(fmt, "scanner")
    raw_params.update(scanner_params or {})
    if fmt == "auto":
        fmt = detect_format(Path(absolute[0]))
    scanner, params = configured_scanner(load_plugin(SCANNERS, fmt), raw_params, absolute)
    schema = scanner.schema()

    # Paths as the manifest writes them (valid UTF-8, walk.manifest_text) key the routes; the
    # scanner gets the file-system paths.
    texts = {root: manifest_text(root) for root in absolute}
    routes: list[tuple[str, str, str]] = []  # (root, route folder, route relative to the root)
    seen: dict[str, str] = {}
    for root in absolute:
        found = scanner.find_routes(Path(root))
        if not found:
            raise ScanError(f"{texts[root]}: no {fmt} route folders found; check the path or the --format")
        for route_dir in found:
            route = manifest_text(route_dir.relative_to(root).as_posix())
            if route in seen:
                raise ScanError(
                    f"route {route} is in both {seen[route]} and {texts[root]}; index each copy separately"
                )
            seen[route] = texts[root]
            routes.append((root, str(route_dir), route))

    root_texts = [texts[root] for root in absolute]
    previous = _previous_manifest(output, fmt, root_texts, schema)
    old_routes = {(r.get("root"), r["route"]): r for r in (previous or {}).get("routes", [])}
    if type(scanner).__module__.startswith("datacur."):
        # A route indexed before the built-in scanners recorded `disk_bytes` is read again.
        old_routes = {key: info for key, info in old_routes.items() if "disk_bytes" in info}
    jobs = [
        (scanner, root, route_dir, old_routes.get((texts[root], route), {}).get("fingerprint"))
        for root, route_dir, route in routes
    ]

    counts = _Counts()
    old_table: pa.Table | None = None
    old_slices: dict[tuple[str, str], tuple[int, int]] = {}
    route_infos: list[dict[str, Any]] = []
    workers = max(1, min(workers or available_cores(), len(jobs)))
    with ManifestWriter(output, schema) as writer:
        for done, (kind, rows, info) in enumerate(_run(jobs, workers), start=1):
            root, _, route = routes[done - 1]
            key = (texts[root], route)
            if kind == "reused":
                if old_table is None:
                    old_table, old_slices = _route_slices(output)
                start, length = old_slices.get(key, (0, 0))
                writer.write(old_table.slice(start, length))
                info = {**old_routes[key], **info}
                counts.routes_reused += 1
            else:
                if rows is not None:
                    writer.write(from_ipc(rows))
                counts.routes_read += 1
            route_infos.append(info)
            _count(counts, info)
            if progress is not None:
                progress(done, len(jobs), counts.frames)
        parameters = {
            "roots": root_texts,
            "format": fmt,
            **({"scanner_params": params} if params else {}),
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
        writer.metadata = new_metadata(fmt, root_texts, scanner.fps, route_infos, [step])
    seconds = time.perf_counter() - started  # including the last row group's write
    return IndexSummary(output, fmt, len(jobs), seconds=seconds, **dataclasses.asdict(counts))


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


@contextlib.contextmanager
def _interrupts_held() -> Iterator[None]:
    """Hold back Ctrl-C while worker processes are spawned; deliver it afterwards.

    Workers are spawned from this thread with SIGINT blocked, and inherit the block through fork
    and exec, so a Ctrl-C to the process group cannot kill one with a traceback while it is still
    importing (before `init_worker` runs). In this process the signal may still arrive on
    another thread (polars, arrow and tqdm threads do not block it); a recording handler keeps it
    from raising in the middle of a spawn (which would leave a half-started worker), and it is
    raised again once the pool is complete. The standard library's resource tracker unblocks
    SIGINT when it starts, so it is started first.
    """
    import threading
    from multiprocessing import resource_tracker

    if (
        not hasattr(signal, "pthread_sigmask")
        or threading.current_thread() is not threading.main_thread()
        or signal.getsignal(signal.SIGINT) is None  # a handler installed from C: leave it alone
    ):
        yield
        return
    resource_tracker.ensure_running()
    held = []
    previous_handler = signal.signal(signal.SIGINT, lambda signum, frame: held.append(signum))
    previous_mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous_mask)  # a held signal is recorded here
        signal.signal(signal.SIGINT, previous_handler)
        if held:
            signal.raise_signal(signal.SIGINT)


def _run(
    jobs: list[tuple[Scanner, str, str, str | None]], workers: int
) -> Iterator[tuple[str, bytes | None, dict[str, Any]]]:
    """Results of `scan_task` over `jobs`, in order; in this process when workers == 1."""
    builtin_scanner = bool(jobs) and type(jobs[0][0]).__module__.startswith("datacur.")
    return run_tasks(scan_task, jobs, workers, builtin_scanner)


def run_tasks(
    task: Callable[[Job], Result], jobs: Sequence[Job], workers: int, builtin: bool = True
) -> Iterator[Result]:
    """Results of `task` over `jobs`, in order, from `workers` spawned worker processes (in this
    process when workers == 1). Workers ignore Ctrl-C; the main process stops the pool. `builtin`:
    the tasks run only datacur's own code, so the workers skip pyarrow's pandas probe."""
    if workers == 1:
        yield from map(task, jobs)
        return
    # spawn, not fork: the parent may hold polars/arrow thread pools, which do not survive a fork.
    context = multiprocessing.get_context("spawn")
    pool = None
    try:
        with _interrupts_held():
            pool = context.Pool(workers, initializer=init_worker, initargs=(builtin,))
        yield from pool.imap(task, jobs, chunksize=max(1, min(8, len(jobs) // (workers * 8))))
    finally:
        if pool is not None:  # also after a Ctrl-C that was held back while the pool started
            pool.terminate()
