"""Routes (or any tasks) run in spawned worker processes, results in order: `run_tasks`.

Used by `datacur index` and `validate`. Workers ignore Ctrl-C (the main process stops them), and a
worker that dies is an error, never a hang.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import signal
import time
from collections.abc import Callable, Generator, Iterator, Sequence
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from multiprocessing import connection
from typing import Any

from datacur.errors import ScanError
from datacur.interrupts import interrupts_deferred
from datacur.scanners.worker import Job, Result, init_worker, run_chunk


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
    with interrupts_deferred():  # records a Ctrl-C, raises it again at the end
        previous_mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        try:
            yield
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, previous_mask)  # a held signal is recorded here


def run_tasks(
    task: Callable[[Job], Result],
    jobs: Sequence[Job],
    workers: int,
    builtin: bool = True,
    chunk_size: int | None = None,
) -> Generator[Result, None, None]:
    """Results of `task` over `jobs`, in order, from `workers` spawned worker processes (in this
    process when workers == 1; never more than the chunks of jobs sent to them, all started at the
    first). Workers ignore Ctrl-C; the main process stops them. `builtin`:
    the tasks run only datacur's own code, so the workers skip pyarrow's pandas probe.

    A worker that dies (killed, out of memory) is a ScanError, not a hang: the executor notices a
    worker process gone, where multiprocessing.Pool would quietly replace it and wait forever, and
    _chunk_results catches the one death the executor misses (in the middle of sending a result).
    Closing the generator early (an error, Ctrl-C) terminates the workers. Jobs go to the workers
    `chunk_size` at a time (one message each way per chunk); by default up to 8, fewer when there
    are fewer than 64 jobs per worker.

    The workers are started and every chunk submitted by this call, not at the first result: a
    spawned worker takes ~0.3 s to import what it needs, which it does while the caller goes on
    (`datacur index` imports pyarrow and opens its output meanwhile). So the caller must close the
    generator (try / finally) even if it never takes a result: that stops the workers.
    """
    results = _results(task, jobs, workers, builtin, chunk_size)
    next(results)  # up to its first yield: the workers started, the chunks submitted
    return results


def _results(
    task: Callable[[Job], Result],
    jobs: Sequence[Job],
    workers: int,
    builtin: bool,
    chunk_size: int | None,
) -> Generator[Any, None, None]:
    """run_tasks' generator: yields None once everything is submitted, then the results."""
    if workers == 1:
        yield None
        yield from map(task, jobs)
        return
    # spawn, not fork: the parent may hold polars/arrow thread pools, which do not survive a fork.
    context = multiprocessing.get_context("spawn")
    executor: ProcessPoolExecutor | None = None
    finished = False
    size = chunk_size or chunk_length(len(jobs), workers)
    starts = range(0, len(jobs), size)
    try:
        with _interrupts_held():  # the executor spawns its workers at the first submit
            executor = ProcessPoolExecutor(
                # no more workers than chunks: each costs a process start-up
                max(1, min(workers, len(starts))),
                mp_context=context,
                initializer=init_worker,
                initargs=(builtin,),
            )
            _spawn_all_at_first_submit(executor)
            try:
                chunks = [executor.submit(run_chunk, task, jobs[i : i + size]) for i in starts]
            except (OSError, ValueError) as error:
                # a worker died while the next was being started: the executor closed its pipes
                # (OSError "handle is closed", or ValueError "bad value(s) in fds_to_keep" from the
                # spawn, given a closed descriptor)
                raise BrokenProcessPool(str(error)) from error
        yield None  # run_tasks returns here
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


def chunk_length(jobs: int, workers: int) -> int:
    """How many of `jobs` to send to a worker at a time: up to 8, and at least 8 chunks per worker
    (so that the last chunks, the ones that keep a worker busy while the other is done, are short)."""
    return max(1, min(8, jobs // (workers * 8)))


def _spawn_all_at_first_submit(executor: ProcessPoolExecutor) -> None:
    """Have the executor start all its workers at the first submit, before its manager thread.

    With a spawn context, CPython's executor (3.11-3.13) starts one worker per submit, the later
    ones while its manager thread runs; a worker that dies meanwhile (killed, out of memory) has
    the manager thread iterate the executor's worker dict while submit adds to it, and the thread
    dies with "dictionary changed size during iteration", its traceback printed on stderr next to
    the run's one-line error (seen in tests/test_indexing.py's killed-worker test). Marking dynamic
    spawning unsafe makes the executor start every worker up front, as it does for fork.
    """
    if hasattr(executor, "_safe_to_dynamically_spawn_children"):
        executor._safe_to_dynamically_spawn_children = False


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
