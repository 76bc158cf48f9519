"""What every datacur process sets up to be looked into: the CLI's main process and its scan workers."""

from __future__ import annotations

import faulthandler
import signal


def dump_stacks_on_sigusr1() -> None:
    """`kill -USR1 PID` prints the stack of every thread of this process to its stderr and lets it
    run on: what a run that looks stuck is doing (the main process and each scan worker)."""
    if hasattr(signal, "SIGUSR1"):
        faulthandler.register(signal.SIGUSR1, all_threads=True)
