"""`datacur weights`: class counts and weights of a manifest's target-speed labels."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

from datacur import pandas_probe
from datacur.cli.options import echo_summary, output_option, quiet_option, usage_errors
from datacur.errors import PluginError
from datacur.labels import SPEED_CLASSES, parse_speed_classes
from datacur.plugins import ANALYZERS
from datacur.weighting import DEFAULT_ANALYZERS, check_analyzers, weigh_manifest_file


@click.command("weights")
@click.argument("manifest", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@output_option("Weights JSON to write [default: <manifest stem>.weights.json beside the manifest].")
@click.option(
    "--analyzer",
    "analyzers",
    multiple=True,
    metavar="NAME[:key=value,...]",
    help=f"Analyzer to run (repeatable) [default: {', '.join(DEFAULT_ANALYZERS)}].",
)
@click.option(
    "--classes",
    metavar="C0,C1,...",
    help="Speed classes in m/s, comma-separated, strictly increasing [default: TF++'s 8 classes].",
)
@click.option(
    "--write-column",
    "column_output",
    type=click.Path(path_type=Path),
    metavar="OUT.parquet",
    help="Also write the manifest with a per-frame sample_weight column (sample-weights analyzer).",
)
@quiet_option("No table.")
def weights_command(
    manifest: Path, analyzers: tuple[str, ...], classes: str | None, quiet: bool, **options: Any
) -> None:
    """Count speed classes of MANIFEST's valid frames and compute class weights (JSON + table)."""
    with usage_errors("'--analyzer'", PluginError):
        specs = check_analyzers(analyzers)
    with usage_errors("'--classes'", ValueError):
        speed_classes = SPEED_CLASSES if classes is None else parse_speed_classes(classes)
    pandas_probe.skip_unless_third_party(ANALYZERS)  # --write-column: ~0.2 s less
    summary = weigh_manifest_file(manifest, analyzers=specs, classes=speed_classes, **options)
    echo_summary(summary.format(), quiet)
