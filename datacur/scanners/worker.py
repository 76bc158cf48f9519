"""The task a worker process runs for one route. Imports only what scanners need (no polars), so that
spawned workers start fast."""

from __future__ import annotations

import gc
import signal
from collections.abc import Callable, Generator, Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

from datacur.diagnostics import dump_stacks_on_sigusr1
from datacur.pandas_probe import skip_pyarrow_pandas_probe
from datacur.scanners import RouteScan, Scanner
from datacur.scanners.walk import manifest_text, undecodable_names

if TYPE_CHECKING:  # imported where used: the main process starts its workers before it needs pyarrow
    import pyarrow as pa

Job = TypeVar("Job")
Result = TypeVar("Result")

#: What a message holds (its first item): a bare IPC record batch of the scanner's declared
#: schema, or an IPC stream that carries its own schema.
BATCH, STREAM = "batch", "stream"
#: A table as it travels from a worker: (BATCH or STREAM, the IPC bytes). A pair rather than a
#: marker byte before the bytes: prefixing 280 KB (a 200-frame route) costs a copy.
Message = tuple[str, bytes]


def scan_task(task: tuple[Scanner, str, str]) -> tuple[str, pa.Table | None, dict[str, Any]]:
    """Read one route (scanner, root, route folder); which routes need reading, index_dataset
    decides from their fingerprints before the workers start.

    Returns (kind, rows, info): kind is scanned / failed; rows is the route's table (None unless
    scanned). A scanner may put the fingerprint in `info` itself (taken from the listing it reads
    anyway, before reading the files); otherwise it is asked for one.
    """
    scanner, root, route_dir = task
    gc.disable()  # parsed frames are plain trees of many small objects: collecting them is wasted time
    try:
        scan = scanner.scan_route(Path(root), Path(route_dir))
        if "fingerprint" not in scan.info:
            scan.info["fingerprint"] = scanner.fingerprint(Path(route_dir))
    except Exception as error:  # a route that cannot be read at all is recorded, never fatal
        relative = Path(route_dir).relative_to(root)
        info = {
            "route": manifest_text(relative.as_posix()),
            "root": manifest_text(root),
            "frames": 0,
            "error": manifest_text(f"route could not be read: {error}"),
            "undecodable_names": undecodable_names(list(relative.parts)),
        }
        return "failed", None, info
    finally:
        gc.enable()
    return "scanned", scan.table, scan.info


#: What scan_batch returns: the batch's rows as IPC messages (to_ipc) and, per route in order,
#: (kind, number of rows, info); a route's rows are the next that many rows of the messages.
BatchResult = tuple[list[Message], list[tuple[str, int, dict[str, Any]]]]


def scan_batch(batch: tuple[Scanner, Sequence[tuple[str, str]]]) -> BatchResult:
    """Worker: read a batch of routes ((root, route folder) each), with the
    scanner's `scan_routes` when it has one (the PDM-Lite scanner builds one table for several
    short routes), else scan_task route by route. The tables go back as few messages: those of
    consecutive routes with one schema concatenated, up to MESSAGE_ROWS rows (a message costs ~50
    us to write and read, a 19-frame route ~2 ms to read). route_tables cuts them back into
    routes."""
    import pyarrow as pa

    scanner, routes = batch
    together = _scan_together(scanner, routes)
    scans: list[RouteScan | None] = list(together) if together else [None] * len(routes)
    tables: list[pa.Table] = []
    results = []
    for task, scan in zip(routes, scans, strict=True):
        kind, table, info = ("scanned", scan.table, scan.info) if scan else scan_task((scanner, *task))
        rows = table.num_rows if table is not None else 0
        if table is not None and rows:
            tables.append(table)
        results.append((kind, rows, info))
    runs: list[list[pa.Table]] = []  # consecutive tables of one schema, up to MESSAGE_ROWS rows in all
    for table in tables:
        run = runs[-1] if runs else None
        if (
            run is not None
            and sum(t.num_rows for t in run) + table.num_rows <= MESSAGE_ROWS
            and table.schema.equals(run[0].schema)
        ):
            run.append(table)
        else:
            runs.append([table])
    schema = scanner.schema()
    messages = [to_ipc(run[0] if len(run) == 1 else pa.concat_tables(run), schema) for run in runs]
    return messages, results


#: Rows up to which the tables of consecutive routes go as one message (concatenated: a copy). A
#: message costs ~50 us to write and read whatever its size, and a short route's table is small.
MESSAGE_ROWS = 256


def _scan_together(scanner: Scanner, routes: Sequence[tuple[str, str]]) -> list[RouteScan] | None:
    """The scanner's `scan_routes` of the batch (one table built for all its routes), for a
    scanner that has one; None (scan_task route by route) otherwise, and when it raises, so that
    one route that cannot be read is recorded as failed and the others read."""
    scan_routes = getattr(scanner, "scan_routes", None)
    if scan_routes is None or len(routes) < 2:
        return None
    gc.disable()
    try:
        scans: list[RouteScan] = scan_routes([(Path(root), Path(route_dir)) for root, route_dir in routes])
        if len(scans) != len(routes):
            return None
        for scan, (_, route_dir) in zip(scans, routes, strict=True):
            if "fingerprint" not in scan.info:
                scan.info["fingerprint"] = scanner.fingerprint(Path(route_dir))
    except Exception:
        return None
    finally:
        gc.enable()
    return scans


def route_tables(
    batches: Iterator[BatchResult], schema: pa.Schema
) -> Generator[tuple[str, pa.Table | None, dict[str, Any]], None, None]:
    """(kind, rows, info) per route from scan_batch results, in order; rows are slices of the
    batch's messages (from_ipc), None for a route without rows."""
    for messages, results in batches:
        tables = [from_ipc(message, schema) for message in messages]
        current, offset = 0, 0
        for kind, rows, info in results:
            piece = None
            if rows:
                while offset == tables[current].num_rows:  # this route's rows start the next message
                    current, offset = current + 1, 0
                piece = tables[current].slice(offset, rows)
                offset += rows
            yield kind, piece, info


def init_worker(builtin_scanner: bool = False) -> None:
    """Pool initializer.

    Ctrl-C reaches the whole process group; only the main process handles it (it stops the pool
    and removes the partial output), so workers ignore it and print no tracebacks. For a built-in
    scanner, pyarrow's pandas probe is skipped (datacur.pandas_probe; not for a third-party
    scanner, which may hand pandas objects to `pa.array`). The objects alive by then (the imports')
    are frozen out of the garbage collector's way (gc.freeze).
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    dump_stacks_on_sigusr1()  # as in the main process
    if builtin_scanner:
        skip_pyarrow_pandas_probe()
    import pyarrow  # noqa: F401  (every task needs it: imported before the freeze)

    # the imports' objects stay for the worker's life: the collector need not walk them again (nor
    # at exit, which the main process waits for)
    gc.freeze()


def run_chunk(task: Callable[[Job], Result], jobs: Sequence[Job]) -> list[Result]:
    """`task` over a chunk of jobs: what run_tasks (datacur.pool) submits to a worker, one result
    message per chunk. Here, not there, so that workers need not import the indexing module."""
    return [task(job) for job in jobs]


def to_ipc(table: pa.Table, schema: pa.Schema | None = None) -> Message:
    """A table (a batch of routes', scan_batch) as a message for the main process, which reads it
    with from_ipc(message, schema).

    A table of `schema` (the scanner's declared schema, which the main process knows too) goes as
    one bare record batch: for a 19-frame route, 21 + 24 us to write and read against 54 + 82 us
    for an IPC stream, whose schema message (68 fields) is most of the work. Any other table (a
    third-party scanner's own columns, dictionary columns, no rows) goes as a stream.
    """
    import pyarrow as pa

    if schema is not None and table.num_rows and table.schema.equals(schema, check_metadata=False):
        batches = table.combine_chunks().to_batches()
        if len(batches) == 1 and not _has_dictionary(schema):
            return BATCH, batches[0].serialize().to_pybytes()
    sink = pa.BufferOutputStream()
    with pa.ipc.new_stream(sink, table.schema) as writer:
        writer.write_table(table)
    return STREAM, sink.getvalue().to_pybytes()


#: _has_dictionary's answers by schema id, each with its schema (so that the id is not reused).
#: A bool per schema rather than the (name, type) pairs build_table remembers the same way
#: (columns._fields): going through those 68 pairs again costs ~16 us per message.
_DICTIONARY: dict[int, tuple[pa.Schema, bool]] = {}


def _has_dictionary(schema: pa.Schema) -> bool:
    """Does `schema` have a dictionary column? Remembered per schema object: iterating a schema of
    68 fields makes 68 Field objects (~50 us; hashing one costs more), once per message otherwise."""
    import pyarrow as pa

    entry = _DICTIONARY.get(id(schema))
    if entry is None or entry[0] is not schema:
        if len(_DICTIONARY) >= 64:
            _DICTIONARY.clear()
        entry = _DICTIONARY[id(schema)] = (
            schema,
            any(pa.types.is_dictionary(field.type) for field in schema),
        )
    return entry[1]


def from_ipc(message: Message, schema: pa.Schema | None = None) -> pa.Table:
    """The table to_ipc(table, schema) made `message` from; `schema` is needed for a bare batch."""
    import pyarrow as pa

    kind, data = message
    body = pa.py_buffer(data)
    if kind == BATCH:
        if schema is None:
            raise ValueError("a bare record batch needs the schema it was written with")
        return pa.Table.from_batches([pa.ipc.read_record_batch(body, schema)])
    return pa.ipc.open_stream(body).read_all()
