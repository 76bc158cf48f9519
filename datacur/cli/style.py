"""`datacur style`: what the expert reacts to, from how far, how hard it brakes, what its LiDAR sees."""

from __future__ import annotations

from pathlib import Path

import click

from datacur.cli.options import echo_summary
from datacur.style import GROUPS, style_manifest_file


@click.command("style")
@click.argument("manifest", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.option(
    "--by",
    type=click.Choice(GROUPS),
    help="Also split each object kind by this column (one line per kind and value).",
)
@click.option("--json", "as_json", is_flag=True, help="Print the statistics as a JSON document.")
def style_command(manifest: Path, by: str | None, as_json: bool) -> None:
    """Reaction episodes of MANIFEST's expert per object kind: onset and stopping distances, peak
    deceleration and the share of reactions to objects the LiDAR does not see (docs/style.md)."""
    result = style_manifest_file(manifest, by=by)
    echo_summary(result.to_json() if as_json else result.format(), False, [result.warning])
