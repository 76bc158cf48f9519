"""`datacur export MANIFEST --format hdf5 -o OUT_DIR`: label packs for fast training reads."""

from __future__ import annotations

from pathlib import Path

import click

from datacur import pandas_probe
from datacur.cli.options import echo_summary, output_option, quiet_option
from datacur.packs.writing import FORMATS, export_packs


@click.command("export")
@click.argument("manifest", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.option(
    "--format",
    "fmt",
    type=click.Choice(FORMATS),
    default="hdf5",
    show_default=True,
    help="Pack format: hdf5 (one <route>.h5 per route and an index.json).",
)
@output_option("Folder to write the packs into (created; empty, or a previous export's).")
@quiet_option()
def export_command(manifest: Path, fmt: str, output: Path | None, quiet: bool) -> None:
    """Pack MANIFEST's label columns into one HDF5 file per route (docs/hdf5.md)."""
    if output is None:
        raise click.UsageError("give the output folder with -o/--output")
    pandas_probe.skip_pyarrow_pandas_probe()  # only datacur's code runs here: ~0.2 s less
    echo_summary(export_packs(manifest, output, fmt).format(), quiet)
