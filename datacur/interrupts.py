"""Stopping a command cleanly: SIGTERM handled as Ctrl-C is (`stop_on_sigterm`), and both held back
for a few lines that must not be cut in two (`interrupts_deferred`)."""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator
from types import FrameType


class Terminated(KeyboardInterrupt):
    """SIGTERM (`kill`, `timeout`, SLURM at a time limit or on `scancel`), raised where Ctrl-C's
    KeyboardInterrupt would be, so the same cleanup runs: workers stopped, partial outputs removed."""


def _raise_terminated(signum: int, frame: FrameType | None) -> None:
    raise Terminated()


def stop_on_sigterm() -> None:
    """Make SIGTERM raise Terminated in the main thread (the CLI's main() calls it). Without it a
    SIGTERM ends the process at once and leaves its temporary output behind."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _raise_terminated)


@contextlib.contextmanager
def interrupts_deferred() -> Iterator[None]:
    """Record a SIGINT (Ctrl-C), or a SIGTERM when stop_on_sigterm made it raise, that arrives while
    the block runs, and raise it again once the block is done, to the handler that was there before
    (KeyboardInterrupt / Terminated).

    Only the main thread can set signal handlers (and Python raises KeyboardInterrupt there only):
    elsewhere, and where a handler was installed from C, this does nothing.
    """
    if threading.current_thread() is not threading.main_thread() or signal.getsignal(signal.SIGINT) is None:
        yield
        return
    signals = [signal.SIGINT]
    if signal.getsignal(signal.SIGTERM) is _raise_terminated:
        signals.append(signal.SIGTERM)
    held: list[int] = []
    previous = {
        number: signal.signal(number, lambda signum, _frame: held.append(signum)) for number in signals
    }
    try:
        yield
    finally:
        for number, handler in previous.items():
            signal.signal(number, handler)
        for signum in dict.fromkeys(held):
            signal.raise_signal(signum)
