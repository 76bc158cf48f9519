"""The `datacur` command line: a thin click layer over the library, with one error boundary.

Commands are imported on first use, so `datacur index` (and every worker process it spawns, which
re-imports this module) does not pay for matplotlib or the other commands' libraries.
"""

from __future__ import annotations

import importlib
from pathlib import Path
from typing import Any

import click

from datacur._version import __version__
from datacur.diagnostics import dump_stacks_on_sigusr1
from datacur.errors import DatacurError, damaged_parquet

#: command name -> (module, function) of its click command.
COMMANDS = {
    "index": ("datacur.cli.index", "index_command"),
    "merge": ("datacur.cli.merge", "merge_command"),
    "filter": ("datacur.cli.filter", "filter_command"),
    "presets": ("datacur.cli.presets", "presets_command"),
    "weights": ("datacur.cli.weights", "weights_command"),
    "report": ("datacur.cli.report", "report_command"),
    "synth": ("datacur.cli.synth", "synth_command"),
    "metrics": ("datacur.cli.metrics", "metrics_command"),
    "split": ("datacur.cli.split", "split_command"),
    "overlap": ("datacur.cli.overlap", "overlap_command"),
    "style": ("datacur.cli.style", "style_command"),
    "export": ("datacur.cli.export", "export_command"),
    "validate": ("datacur.cli.validate", "validate_command"),
}


class _Group(click.Group):
    """Lazily loaded commands, and the error boundary: a DatacurError becomes one line and exit 1."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return list(COMMANDS)

    def get_command(self, ctx: click.Context, name: str) -> click.Command | None:
        if name not in COMMANDS:
            return None
        module, function = COMMANDS[name]
        command: click.Command = getattr(importlib.import_module(module), function)
        return command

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
        except KeyboardInterrupt:
            click.echo("interrupted", err=True)
            ctx.exit(130)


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


def main() -> None:
    dump_stacks_on_sigusr1()
    cli(prog_name="datacur")


if __name__ == "__main__":
    main()
