"""`datacur report`: write a self-contained HTML statistics page of a manifest."""

from __future__ import annotations

from pathlib import Path

import click

from datacur import pandas_probe
from datacur.cli.options import echo_summary, output_option, quiet_option
from datacur.cli.progress import ProgressLine
from datacur.report import default_output, write_report


@click.command("report")
@click.argument("manifest", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.option(
    "--compare",
    type=click.Path(exists=True, dir_okay=False, path_type=Path),
    help="A second manifest to compare with, e.g. the filtered one for a raw MANIFEST.",
)
@output_option("HTML file to write [default: <manifest stem>.report.html beside the manifest].")
@click.option(
    "--presets",
    is_flag=True,
    help="Add the presets section: frames kept per scenario by each preset, overlap.",
)
@quiet_option("No progress line and no summary.")
def report_command(
    manifest: Path, compare: Path | None, output: Path | None, presets: bool, quiet: bool
) -> None:
    """Write a self-contained HTML report of MANIFEST: routes, scenarios, speed labels, label changes,
    data problems, and with --compare a before/after comparison."""
    pandas_probe.skip_pyarrow_pandas_probe()  # only datacur's code runs here: ~0.2 s less
    with ProgressLine(quiet=quiet) as progress:
        summary = write_report(
            manifest, output or default_output(manifest), compare, progress=progress, presets=presets
        )
    echo_summary(summary.format(), quiet, [summary.warning])
