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
from collections.abc import Callable, Generator, Iterator, Sequence
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from importlib.metadata import entry_points
from multiprocessing import connection
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from datacur.errors import ManifestError, ScanError
from datacur.manifest import (
    SCHEMA_VERSION,
    ManifestWriter,
    check_replaceable,
    lineage_step,
    new_metadata,
    read_metadata,
)
from datacur.params import parse_params, parse_spec
from datacur.plugins import SCANNERS, load_plugin, plugin_names
from datacur.route_rows import RouteRows
from datacur.scanners import Scanner
from datacur.scanners.walk import manifest_text
from datacur.scanners.worker import Job, Result, from_ipc, init_worker, run_chunk, scan_task
from datacur.sharding import Shard
from datacur.wording import plural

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

    @property
    def warning(self) -> str | None:
        """What `datacur index` warns about once, after the summary: names that are not valid UTF-8."""
        if not self.undecodable_names:
            return None
        return (
            f"{plural(self.undecodable_names, 'name')} in {plural(self.undecodable_routes, 'route')} are not valid UTF-8 "
            "(route folders, files in sensor folders); the manifest writes such bytes as \\xHH, "
            "datacur.disk_path(path) gives the path on disk (docs/manifest.md)"
        )

    def format(self) -> str:
        """The summary line; every count with a thousands separator, as every command prints them."""
        kinds = ", ".join(f"{kind} {count:,}" for kind, count in sorted(self.error_kinds.items()))
        reused = (
            f" ({self.routes_read:,} read, {self.routes_reused:,} unchanged)" if self.routes_reused else ""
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


def scanner_version(fmt: str) -> str | None:
    """The version of the package that provides scanner `fmt` (datacur's own for the built-ins)."""
    for entry in entry_points(group=SCANNERS):
        if entry.name == fmt:
            return entry.dist.version if entry.dist is not None else None
    return None


def _identity(metadata: dict[str, Any]) -> dict[str, Any]:
    """What must match for a manifest's routes to be reused: the dataset, the scanner, the shard."""
    keys = ("format", "roots", "scanner_version", "scanner_params", "shard")
    return {key: metadata.get(key) or None for key in keys}


def _previous_manifest(output: Path, identity: dict[str, Any], schema: pa.Schema) -> dict[str, Any] | None:
    """The metadata of `output` if it is a manifest of `identity` (the same roots, format, scanner
    version and parameters, and shard) written by `datacur index` or `merge`, else None. A manifest of
    another schema version is None: its rows are never copied, every route is read again."""
    if not output.is_file():
        return None
    try:
        metadata = read_metadata(output)
    except ManifestError:
        return None
    if metadata.get("schema_version") != SCHEMA_VERSION:
        return None
    last = (metadata.get("lineage") or [{}])[-1]
    if last.get("command") not in ("index", "merge") or _identity(metadata) != _identity(identity):
        return None
    if pq.read_schema(output).remove_metadata() != schema:
        return None
    return metadata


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
            if shard is None or shard.contains(route):
                routes.append((root, str(route_dir), route))

    root_texts = [texts[root] for root in absolute]
    identity = {
        "format": fmt,
        "roots": root_texts,
        "scanner_version": scanner_version(fmt),
        "scanner_params": params,
        "shard": shard.to_json() if shard is not None else None,
    }
    previous = _previous_manifest(output, identity, schema)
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

    jobs: list[tuple[Scanner, str, str, str | None]] = [
        (scanner, root, route_dir, None)
        for (root, route_dir, _), same in zip(routes, unchanged, strict=True)
        if not same
    ]
    route_infos: list[dict[str, Any]] = []
    # A worker costs ~0.3-0.5 s to start, a route ~20 ms to read: a re-index that reads a handful of
    # routes reads them here, unless --workers asks otherwise.
    workers = max(1, min(workers or min(available_cores(), len(jobs) // 8), len(jobs)))
    results = _run(jobs, workers)
    old_rows = RouteRows(output) if any(unchanged) else None
    try:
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
                        writer.write(from_ipc(rows, schema))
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
        results.close()  # stops the worker processes, also after an error
        if old_rows is not None:
            old_rows.close()
    seconds = time.perf_counter() - started  # including the last row group's write
    return IndexSummary(
        output,
        fmt,
        len(keys),
        seconds=seconds,
        shard=shard.format() if shard else None,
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
) -> Generator[tuple[str, bytes | None, dict[str, Any]], None, None]:
    """Results of `scan_task` over `jobs`, in order; in this process when workers == 1."""
    builtin_scanner = bool(jobs) and type(jobs[0][0]).__module__.startswith("datacur.")
    return run_tasks(scan_task, jobs, workers, builtin_scanner)


def run_tasks(
    task: Callable[[Job], Result], jobs: Sequence[Job], workers: int, builtin: bool = True
) -> Generator[Result, None, None]:
    """Results of `task` over `jobs`, in order, from `workers` spawned worker processes (in this
    process when workers == 1). Workers ignore Ctrl-C; the main process stops them. `builtin`:
    the tasks run only datacur's own code, so the workers skip pyarrow's pandas probe.

    A worker that dies (killed, out of memory) is a ScanError, not a hang: the executor notices a
    worker process gone, where multiprocessing.Pool would quietly replace it and wait forever, and
    _chunk_results catches the one death the executor misses (in the middle of sending a result).
    Closing the generator early (an error, Ctrl-C) terminates the workers.
    """
    if workers == 1:
        yield from map(task, jobs)
        return
    # spawn, not fork: the parent may hold polars/arrow thread pools, which do not survive a fork.
    context = multiprocessing.get_context("spawn")
    executor: ProcessPoolExecutor | None = None
    finished = False
    try:
        with _interrupts_held():  # the executor spawns its workers as the tasks are submitted
            executor = ProcessPoolExecutor(
                workers, mp_context=context, initializer=init_worker, initargs=(builtin,)
            )
            size = max(1, min(8, len(jobs) // (workers * 8)))
            try:
                chunks = [
                    executor.submit(run_chunk, task, jobs[i : i + size]) for i in range(0, len(jobs), size)
                ]
            except (OSError, ValueError) as error:
                # a worker died while the next was being started: the executor closed its pipes
                # (OSError "handle is closed", or ValueError "bad value(s) in fds_to_keep" from the
                # spawn, given a closed descriptor)
                raise BrokenProcessPool(str(error)) from error
        chunks.reverse()  # popped in order, so a chunk's results are let go once yielded
        while chunks:
            yield from _chunk_results(executor, chunks.pop())
        finished = True
    except BrokenProcessPool:
        raise ScanError(
            "a worker process died before finishing its routes (killed by a signal, or out of "
            "memory?); nothing was written: an existing output is left as it was. Run again, "
            "with fewer --workers if memory is short"
        ) from None
    finally:
        if executor is not None:  # also after a Ctrl-C that was held back while the workers started
            if finished:
                executor.shutdown(wait=True)
            else:
                _stop_workers(executor)  # shuts the executor down too


#: Seconds between looks at the workers while a result is awaited, and how long a worker may be
#: gone before the pool counts as broken without the executor having noticed (see _chunk_results).
WATCH_SECONDS = 0.25
DEAD_WORKER_GRACE = 2.0


def _chunk_results(executor: ProcessPoolExecutor, chunk: Future[list[Result]]) -> list[Result]:
    """The results of one chunk, or BrokenProcessPool once a worker has been gone for
    DEAD_WORKER_GRACE seconds with the executor still waiting.

    The executor notices a dead worker by itself, except one killed (SIGKILL, the OOM killer) in
    the middle of sending a result: its manager thread then waits for the rest of the message
    forever (the other workers and this process hold the result pipe's write end, so it never
    ends). Workers only exit when the pool is shut down, so one gone while results are awaited
    means a broken pool; _stop_workers then ends the manager thread's wait.
    """
    gone_since: float | None = None
    while True:
        try:
            return chunk.result(timeout=WATCH_SECONDS)
        except TimeoutError:
            pass
        if not _a_worker_exited(executor):
            gone_since = None
        elif gone_since is None:
            gone_since = time.monotonic()
        elif time.monotonic() - gone_since > DEAD_WORKER_GRACE:
            raise BrokenProcessPool("a worker process exited while its results were awaited")


def _worker_processes(executor: ProcessPoolExecutor) -> list[Any]:
    """The executor's worker processes (multiprocessing Process objects) started so far."""
    return list((getattr(executor, "_processes", None) or {}).values())


def _a_worker_exited(executor: ProcessPoolExecutor) -> bool:
    """Has any of the executor's worker processes exited? (Their sentinels, which do not reap them.)"""
    processes = _worker_processes(executor)
    try:
        return bool(processes) and bool(
            connection.wait([process.sentinel for process in processes], timeout=0)
        )
    except (OSError, ValueError):  # a process object closed by the executor: gone
        return True


def _stop_workers(executor: ProcessPoolExecutor) -> None:
    """Stop the executor's worker processes and shut it down (an error or Ctrl-C before all
    results are in).

    In this order: the executor is shut down without waiting and its manager thread given a moment
    to cancel the queued tasks (CPython 3.11's broken-pool handling fails on a task cancelled
    before, with a traceback); then the workers are terminated and reaped. A worker stopped in
    the middle of sending a result leaves half a message in the result pipe, and the manager
    thread would wait for the rest forever, since this process holds the pipe's write end too (a
    Ctrl-C that never returned): closing that end turns the wait into an EOFError, which the
    thread takes for a broken pool, and it ends.
    """
    processes = _worker_processes(executor)
    manager = getattr(executor, "_executor_manager_thread", None)
    result_queue = getattr(executor, "_result_queue", None)
    executor.shutdown(wait=False, cancel_futures=True)
    deadline = time.monotonic() + 1.0
    while getattr(executor, "_cancel_pending_futures", False) and manager is not None and manager.is_alive():
        if time.monotonic() > deadline:  # the thread is busy receiving a result
            break
        time.sleep(0.005)
    for process in processes:
        if process.is_alive():
            process.terminate()
    for process in processes:
        process.join(timeout=10)
        if process.is_alive():  # workers do not ignore SIGTERM; in case one did
            process.kill()
            process.join()
    writer = getattr(result_queue, "_writer", None)
    if writer is not None:
        writer.close()
    if manager is not None:
        manager.join()
    if result_queue is not None:
        result_queue.close()
