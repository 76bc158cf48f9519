"""The task a worker process runs for one route. Imports only what scanners need (no polars), so that
spawned workers start fast."""

from __future__ import annotations

import faulthandler
import gc
import signal
from pathlib import Path
from typing import Any

import pyarrow as pa

from datacur.pandas_probe import skip_pyarrow_pandas_probe
from datacur.scanners import Scanner
from datacur.scanners.walk import manifest_text, undecodable_names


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
    return "scanned", to_ipc(scan.table), scan.info


def init_worker(builtin_scanner: bool = False) -> None:
    """Pool initializer.

    Ctrl-C reaches the whole process group; only the main process handles it (it stops the pool
    and removes the partial output), so workers ignore it and print no tracebacks. For a built-in
    scanner, pyarrow's pandas probe is skipped (datacur.pandas_probe; not for a third-party
    scanner, which may hand pandas objects to `pa.array`).
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if hasattr(signal, "SIGUSR1"):  # as in the main process (datacur.cli.dump_stacks_on_sigusr1)
        faulthandler.register(signal.SIGUSR1, all_threads=True)
    if builtin_scanner:
        skip_pyarrow_pandas_probe()


def to_ipc(table: pa.Table) -> bytes:
    sink = pa.BufferOutputStream()
    with pa.ipc.new_stream(sink, table.schema) as writer:
        writer.write_table(table)
    data: bytes = sink.getvalue().to_pybytes()
    return data


def from_ipc(data: bytes) -> pa.Table:
    return pa.ipc.open_stream(data).read_all()
