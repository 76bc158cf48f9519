"""`datacur overlap`: routes (and frames) present in two manifests; exit 1 when any, like `diff`."""

from __future__ import annotations

from pathlib import Path

import click

from datacur.splits import overlap_manifests


@click.command("overlap")
@click.argument("a", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.argument("b", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.pass_context
def overlap_command(ctx: click.Context, a: Path, b: Path) -> None:
    """List the routes present in both A and B. Exit 0 when none, 1 when any (a train/val leak)."""
    result = overlap_manifests(a, b)
    click.echo(result.format())
    ctx.exit(1 if result.overlaps else 0)
