"""`datacur split`: a leakage-safe train / val split of a manifest, by route, town or scenario."""

from __future__ import annotations

from pathlib import Path

import click

from datacur import pandas_probe
from datacur.cli.options import Number, echo_summary, output_option, quiet_option, usage_errors
from datacur.splits import GROUPS, UnknownGroupError, split_manifest_file


@click.command("split")
@click.argument("manifest", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.option(
    "--by", type=click.Choice(GROUPS), default="route", show_default=True, help="Keep these groups whole."
)
@click.option("--val", "val", multiple=True, metavar="VALUE", help="A group to put in val (repeatable).")
@click.option(
    "--val-fraction", type=Number(0.0, 1.0), help="Put this fraction of the groups in val (seeded hash)."
)
@click.option(
    "--seed", type=click.IntRange(0), default=0, show_default=True, help="Seed of --val-fraction's hash."
)
@output_option("Output manifest [default: <input stem>.split.parquet beside the input].")
@quiet_option()
def split_command(
    manifest: Path,
    by: str,
    val: tuple[str, ...],
    val_fraction: float | None,
    seed: int,
    output: Path | None,
    quiet: bool,
) -> None:
    """Write MANIFEST with a split column (train / val); no route is ever in both."""
    if bool(val) == (val_fraction is not None):
        raise click.UsageError(
            "give either --val (one or more groups) or --val-fraction, not both or neither"
        )
    pandas_probe.skip_pyarrow_pandas_probe()  # only datacur's code runs here: ~0.2 s less
    with usage_errors("'--val'", UnknownGroupError):
        result = split_manifest_file(manifest, output, by, list(val) if val else None, val_fraction, seed)
    echo_summary(result.format(), quiet, [result.warning])
