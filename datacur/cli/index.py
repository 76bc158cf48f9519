"""`datacur index ROOT [ROOT ...]`: scan route folders into a manifest."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

from datacur import pandas_probe
from datacur.cli.options import echo_summary, format_option, output_option, quiet_option, usage_errors
from datacur.cli.progress import RouteProgress
from datacur.cli.shard_options import index_verb, shard_options
from datacur.errors import PluginError
from datacur.plugins import SCANNERS


@click.command("index")
@click.argument(
    "roots", nargs=-1, required=True, type=click.Path(exists=True, file_okay=False, path_type=Path)
)
@output_option("Manifest to write [default: manifests/<root folder name>.parquet].")
@format_option("Dataset layout: auto-detect, or a scanner name (pdm-lite, ...), e.g. roach:stats=FILE.", True)
@click.option("--workers", type=click.IntRange(min=1), help="Processes reading routes [default: all cores].")
@shard_options()
@quiet_option("No progress bar and no summary.")
def index_command(
    roots: tuple[Path, ...], output: Path | None, fmt: str, workers: int | None, quiet: bool, **sharding: Any
) -> None:
    """Index the route folders under ROOT(s) into a Parquet manifest, one row per frame.

    Re-running onto an existing manifest re-reads only the routes whose files changed; --shard
    indexes a share of the routes (datacur merge joins them), --slurm runs every share on SLURM."""
    verb = index_verb(**sharding)  # index_dataset, of a --shard; or index_on_slurm with --slurm
    # a few routes are read in this process (re-indexing after a collector added some): ~0.2 s less
    pandas_probe.skip_unless_third_party(SCANNERS)
    with usage_errors("'--format'", PluginError), RouteProgress(quiet) as progress:
        summary = verb(roots, output=output, fmt=fmt, workers=workers, progress=progress)
    echo_summary(summary.format(), quiet, [summary.warning])  # the warning once, after the summary
