"""The task a worker process runs for one route. Imports only what scanners need (no polars), so that
spawned workers start fast."""

from __future__ import annotations

import gc
import signal
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, TypeVar

import pyarrow as pa

from datacur.diagnostics import dump_stacks_on_sigusr1
from datacur.pandas_probe import skip_pyarrow_pandas_probe
from datacur.scanners import Scanner
from datacur.scanners.walk import manifest_text, undecodable_names

Job = TypeVar("Job")
Result = TypeVar("Result")


def scan_task(task: tuple[Scanner, str, str, str | None]) -> tuple[str, bytes | None, dict[str, Any]]:
    """Worker: read one route, unless its fingerprint matches the one in the previous manifest.

    Returns (kind, rows, info): kind is scanned / reused / failed; rows is the route's table as an
    Arrow IPC stream (about 10x cheaper to send between processes than a pickled table).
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
    return "scanned", to_ipc(scan.table, scanner.schema()), scan.info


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
    # the imports' objects stay for the worker's life: the collector need not walk them again (nor
    # at exit, which the main process waits for)
    gc.freeze()


def run_chunk(task: Callable[[Job], Result], jobs: Sequence[Job]) -> list[Result]:
    """`task` over a chunk of jobs: what run_tasks (datacur.pool) submits to a worker, one result
    message per chunk. Here, not there, so that workers need not import the indexing module."""
    return [task(job) for job in jobs]


#: The first byte of a route's message: a bare IPC record batch of the scanner's declared schema,
#: or an IPC stream that carries its own schema.
BATCH, STREAM = b"B", b"S"


def to_ipc(table: pa.Table, schema: pa.Schema | None = None) -> bytes:
    """A route's table as bytes for the main process, which reads them with from_ipc(data, schema).

    A table of `schema` (the scanner's declared schema, which the main process knows too) goes as
    one bare record batch: for a 19-frame route, 21 + 24 us to write and read against 54 + 82 us
    for an IPC stream, whose schema message (68 fields) is most of the work. Any other table (a
    third-party scanner's own columns, dictionary columns, no rows) goes as a stream.
    """
    if schema is not None and table.num_rows and table.schema.equals(schema, check_metadata=False):
        batches = table.combine_chunks().to_batches()
        if len(batches) == 1 and not any(pa.types.is_dictionary(field.type) for field in schema):
            message: bytes = batches[0].serialize().to_pybytes()
            return BATCH + message
    sink = pa.BufferOutputStream()
    with pa.ipc.new_stream(sink, table.schema) as writer:
        writer.write_table(table)
    data: bytes = STREAM + sink.getvalue().to_pybytes()
    return data


def from_ipc(data: bytes, schema: pa.Schema | None = None) -> pa.Table:
    """The table to_ipc(table, schema) made `data` from; `schema` is needed for a bare batch."""
    body = pa.py_buffer(memoryview(data)[1:])
    if data[:1] == BATCH:
        if schema is None:
            raise ValueError("a bare record batch needs the schema it was written with")
        return pa.Table.from_batches([pa.ipc.read_record_batch(body, schema)])
    return pa.ipc.open_stream(body).read_all()
