"""`datacur merge SHARD... -o OUT`: join shard manifests into one manifest."""

from __future__ import annotations

from pathlib import Path

import click

from datacur import pandas_probe
from datacur.cli.options import echo_summary, output_option, quiet_option


@click.command("merge")
@click.argument(
    "shards", nargs=-1, required=True, type=click.Path(exists=True, dir_okay=False, path_type=Path)
)
@output_option("Manifest to write [default: manifests/<root folder name>.parquet].")
@click.option(
    "--allow-missing",
    is_flag=True,
    help="Merge even when shards of the recorded count are missing (a warning names them).",
)
@quiet_option("No summary line.")
def merge_command(shards: tuple[Path, ...], output: Path | None, allow_missing: bool, quiet: bool) -> None:
    """Merge the shard manifests of `datacur index --shard I/N` into the manifest a one-process
    index of the whole dataset writes."""
    from datacur.merging import merge_manifests

    pandas_probe.skip_pyarrow_pandas_probe()  # only datacur's code runs here: ~0.2 s less
    summary = merge_manifests(list(shards), output, allow_missing=allow_missing)
    echo_summary(summary.format(), quiet, [summary.warning])
