"""The `datacur` command line: a thin click layer over the library, with one error boundary."""

from __future__ import annotations

import sys

import click

from datacur import __version__
from datacur.errors import DatacurError


class _Group(click.Group):
    """The error boundary: a DatacurError becomes one line on stderr and exit status 1."""

    def invoke(self, ctx: click.Context):
        try:
            return super().invoke(ctx)
        except DatacurError as error:
            click.echo(f"error: {error}", err=True)
            ctx.exit(1)
        except KeyboardInterrupt:
            click.echo("interrupted", err=True)
            ctx.exit(130)


@click.group(cls=_Group, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="datacur")
def cli() -> None:
    """Curate end-to-end driving datasets: index, filter, weight, report."""


def _register() -> None:
    from datacur.cli.filter import filter_command
    from datacur.cli.index import index_command
    from datacur.cli.report import report_command
    from datacur.cli.synth import synth_command
    from datacur.cli.weights import weights_command

    for command in (index_command, filter_command, weights_command, report_command, synth_command):
        cli.add_command(command)


_register()


def main() -> None:
    cli(prog_name="datacur")


if __name__ == "__main__":
    sys.exit(main())
