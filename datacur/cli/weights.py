"""`datacur weights`: class counts and weights of a manifest's target-speed labels."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import click

from datacur.errors import DatacurError
from datacur.labels import SPEED_CLASSES, parse_speed_classes
from datacur.weighting import DEFAULT_ANALYZERS, check_analyzers, weigh_manifest_file


def _usage(parse: Callable[[Any], Any]) -> Callable[[click.Context, click.Parameter, Any], Any]:
    """A click callback: `parse(value)`, with its errors as usage errors (exit 2)."""

    def callback(ctx: click.Context, param: click.Parameter, value: Any) -> Any:
        try:
            return parse(value)
        except (DatacurError, ValueError) as error:
            raise click.BadParameter(str(error)) from None

    return callback


@click.command("weights")
@click.argument("manifest", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.option(
    "-o",
    "--output",
    type=click.Path(path_type=Path),
    help="Weights JSON to write [default: <manifest stem>.weights.json beside the manifest].",
)
@click.option(
    "--analyzer",
    "analyzers",
    multiple=True,
    metavar="NAME[:key=value,...]",
    callback=_usage(check_analyzers),
    help=f"Analyzer to run (repeatable) [default: {', '.join(DEFAULT_ANALYZERS)}].",
)
@click.option(
    "--classes",
    metavar="C0,C1,...",
    callback=_usage(lambda text: SPEED_CLASSES if text is None else parse_speed_classes(text)),
    help="Speed classes in m/s, comma-separated, strictly increasing [default: TF++'s 8 classes].",
)
@click.option(
    "--write-column",
    "column_output",
    type=click.Path(path_type=Path),
    metavar="OUT.parquet",
    help="Also write the manifest with a per-frame sample_weight column (sample-weights analyzer).",
)
def weights_command(manifest: Path, **options: Any) -> None:
    """Count speed classes of MANIFEST's valid frames and compute class weights (JSON + table)."""
    click.echo(weigh_manifest_file(manifest, **options).format())
