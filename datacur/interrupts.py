"""Holding Ctrl-C back for a few lines that must not be cut in two (`interrupts_deferred`)."""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator


@contextlib.contextmanager
def interrupts_deferred() -> Iterator[None]:
    """Record a SIGINT (Ctrl-C) that arrives while the block runs, and raise it again once the
    block is done, to the handler that was there before (KeyboardInterrupt by default).

    Only the main thread can set signal handlers (and Python raises KeyboardInterrupt there only):
    elsewhere, and where a handler was installed from C, this does nothing.
    """
    if threading.current_thread() is not threading.main_thread() or signal.getsignal(signal.SIGINT) is None:
        yield
        return
    held: list[int] = []
    previous = signal.signal(signal.SIGINT, lambda signum, _frame: held.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
        if held:
            signal.raise_signal(signal.SIGINT)
