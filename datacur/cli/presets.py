"""`datacur presets`: list the named filter chains `datacur filter --preset` runs."""

from __future__ import annotations

import click

from datacur.cli.options import usage_errors
from datacur.errors import PluginError
from datacur.presets import describe_presets


@click.command("presets")
@click.argument("names", nargs=-1, metavar="[NAME]...")
def presets_command(names: tuple[str, ...]) -> None:
    """List the presets (or those named): each with its one-line description, its chain, its random
    share and its parameters. Run one with `datacur filter MANIFEST --preset NAME[:key=value,...]`."""
    with usage_errors("'NAME'", PluginError):
        text = describe_presets(list(names))
    click.echo(text)
