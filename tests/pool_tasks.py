"""Tasks for tests that run datacur.pool.run_tasks in real worker processes (spawned workers
import them by name, so they live in a module, not in a test)."""

import struct
import sys
import time
from pathlib import Path


def _start_a_result_message(go: str):
    """Wait for the file `go`, then write the start of a result message into the pool's result pipe
    (the 4-byte length of a 1 MB message, then 7 bytes of it) holding the pipe's write lock, as a
    worker in the middle of sending a large result holds it; returns the lock, still held."""
    while not Path(go).exists():
        time.sleep(0.01)
    frame = sys._getframe()
    while frame.f_code.co_name != "_process_worker":  # concurrent.futures' worker loop
        assert frame.f_back is not None
        frame = frame.f_back
    result_queue = frame.f_locals["result_queue"]
    result_queue._wlock.acquire()
    result_queue._writer._send(struct.pack("!i", 1_000_000) + b"partial")
    return result_queue._wlock


def quick_or_half_sent(job: tuple[int, str]) -> bytes:
    """Job (0, _) returns at once. Job (1, marker) waits for the file `marker.go` (created once job
    0's result is in), writes the start of a result message (_start_a_result_message), creates the
    file `marker` and waits to be stopped: a worker caught in the middle of sending a large result,
    deterministically."""
    number, marker = job
    if number == 0:
        return b"done"
    lock = _start_a_result_message(marker + ".go")
    try:
        Path(marker).touch()
        time.sleep(600)
    finally:
        lock.release()
    return b"never"


def quick_or_killed_while_sending(job: tuple[int, str]) -> bytes:
    """Job (0, _) returns at once. Job (1, go) waits for the file `go` (created once job 0's result is
    in), writes the start of a result message (_start_a_result_message; the lock stays held, as by
    a killed worker) and kills its own process with SIGKILL: a worker killed from outside (the OOM
    killer) in the middle of sending a result, deterministically."""
    import os
    import signal

    number, go = job
    if number == 0:
        return b"done"
    _start_a_result_message(go)
    os.kill(os.getpid(), signal.SIGKILL)
    return b"never"


def worker_pid(_job: int) -> int:
    """The process id of the worker that ran the job."""
    import os

    return os.getpid()


def touch_and_wait(job: str) -> int:
    """Create the file `job`, wait for the file `job + '.go'`, return the worker's process id."""
    import os

    Path(job).touch()
    while not Path(job + ".go").exists():
        time.sleep(0.01)
    return os.getpid()
