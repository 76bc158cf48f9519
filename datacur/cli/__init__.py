"""The `datacur` command line: a thin click layer over the library, with one error boundary.

Commands are imported on first use, so `datacur index` (and every worker process it spawns, which
re-imports this module) does not pay for matplotlib or the other commands' libraries.
"""

from __future__ import annotations

import gc
import importlib
import os
from pathlib import Path
from typing import Any

import click

from datacur._version import __version__
from datacur.diagnostics import dump_stacks_on_sigusr1
from datacur.errors import DatacurError, damaged_parquet
from datacur.interrupts import Terminated, stop_on_sigterm
from datacur.wording import did_you_mean

#: command name -> the line `datacur --help` lists it with (so that listing the commands imports
#: none of them: ~0.1 s instead of ~1 s). Command NAME is `NAME_command` in `datacur.cli.NAME`.
COMMANDS = {
    "index": "Scan route folders into a Parquet manifest, one row per frame.",
    "merge": "Join the shard manifests of `index --shard I/N` into one.",
    "filter": "Keep the frames to train on (the paper's recipe by default).",
    "presets": "List the named filter chains of other projects.",
    "weights": "Speed-class counts and class weights of a manifest.",
    "report": "Write a self-contained HTML report of a manifest.",
    "synth": "Write a synthetic PDM-Lite dataset.",
    "metrics": "Route metrics (RC, IS, DS, km, I) of datasets or results.",
    "split": "Add a train / val split column; no route in both.",
    "overlap": "List the routes present in both of two manifests.",
    "style": "The expert's reactions per object kind.",
    "export": "Pack a manifest's labels into one HDF5 file per route.",
    "validate": "Find broken files and route folders before training.",
}


def command_location(name: str) -> tuple[str, str]:
    """(module, function) of the click command of `datacur NAME`."""
    return f"datacur.cli.{name}", f"{name}_command"


class _Group(click.Group):
    """Lazily loaded commands, and the error boundary: a DatacurError becomes one line and exit 1."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return list(COMMANDS)

    def get_command(self, ctx: click.Context, name: str) -> click.Command | None:
        if name not in COMMANDS:
            return None
        module, function = command_location(name)
        command: click.Command = getattr(importlib.import_module(module), function)
        return command

    def resolve_command(
        self, ctx: click.Context, args: list[str]
    ) -> tuple[str | None, click.Command | None, list[str]]:
        if args and args[0] not in COMMANDS and not args[0].startswith("-") and not ctx.resilient_parsing:
            ctx.fail(f"No such command {args[0]!r}.{did_you_mean(args[0], list(COMMANDS))}")
        return super().resolve_command(ctx, args)

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        with formatter.section("Commands"):
            formatter.write_dl(list(COMMANDS.items()))

    def invoke(self, ctx: click.Context) -> Any:
        try:
            return super().invoke(ctx)
        except DatacurError as error:
            click.echo(f"error: {error}", err=True)
            ctx.exit(1)
        except Exception as error:
            if not _is_damaged_parquet(error):
                raise
            click.echo(f"error: {damaged_parquet('a Parquet file', error)}", err=True)
            ctx.exit(1)
        except KeyboardInterrupt as interrupt:  # Ctrl-C, or SIGTERM (Terminated): cleaned up by now
            terminated = isinstance(interrupt, Terminated)
            click.echo("terminated" if terminated else "interrupted", err=True)
            ctx.exit(143 if terminated else 130)


def _is_damaged_parquet(error: Exception) -> bool:
    """An error for Parquet data that cannot be decoded (a damaged page), which reading the footer
    did not catch: polars' "parquet: ..." errors, and the OSError without an errno that pyarrow
    raises from its own code ("ZSTD decompression failed: ..."). Neither library is imported for
    it (`datacur index` runs without polars)."""
    if type(error).__module__.startswith("polars"):
        return str(error).startswith("parquet: ")
    if type(error) is not OSError or error.errno is not None or error.__traceback__ is None:
        return False
    innermost = error.__traceback__
    while innermost.tb_next is not None:
        innermost = innermost.tb_next
    return "pyarrow" in Path(innermost.tb_frame.f_code.co_filename).parts


@click.group(cls=_Group, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="datacur")
def cli() -> None:
    """Curate end-to-end driving datasets: index, filter, weight, report."""


#: The environment variables OpenBLAS (numpy's BLAS) takes its thread count from, in its order.
BLAS_THREADS = ("OPENBLAS_NUM_THREADS", "GOTO_NUM_THREADS", "OMP_NUM_THREADS")


def single_threaded_blas() -> None:
    """One OpenBLAS thread in this process and in the workers it spawns (they inherit the
    environment), unless one of BLAS_THREADS is set: the user's choice stands. Takes effect only
    before numpy is first imported, so main() calls it first.

    numpy's OpenBLAS starts a thread per core when it loads, and they spin for a while, in the
    main process and in every scan worker, on the cores the workers need: `datacur index` of the
    50k bench set 0.96x wall, 0.94x CPU (10 pairs; a start-up cost: 1.02x at 500k frames, within
    the noise); `datacur filter` of 1M rows 0.97x user time. No command makes a BLAS call that
    gains from threads (the largest, the report's correlation matrix: `datacur report` of 306k
    rows 1.01x wall). docs/performance.md.
    """
    if not any(name in os.environ for name in BLAS_THREADS):
        os.environ["OPENBLAS_NUM_THREADS"] = "1"


def main() -> None:
    single_threaded_blas()
    dump_stacks_on_sigusr1()
    stop_on_sigterm()
    try:
        cli(prog_name="datacur")
    finally:
        skip_last_collection()


def skip_last_collection() -> None:
    """Let the interpreter's last garbage collection, at exit, skip the objects alive now.

    That collection walks every object the imports made (polars, pyarrow, numpy: ~80 ms of a
    `datacur filter` run) only to find nothing to free; the process is ending, and the memory goes
    back with it. `gc.freeze()` moves them out of its way: exit handlers and module teardown still
    run, and objects still free by reference counting (docs/performance.md).
    """
    gc.freeze()


if __name__ == "__main__":
    main()
