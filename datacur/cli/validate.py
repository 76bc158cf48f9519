"""`datacur validate ROOT_OR_MANIFEST`: the broken files and route folders, before training."""

from __future__ import annotations

from pathlib import Path

import click

from datacur import pandas_probe
from datacur.cli.options import format_option, output_option, quiet_option
from datacur.cli.progress import StepProgress
from datacur.plugins import SCANNERS


@click.command("validate")
@click.argument("source", metavar="ROOT_OR_MANIFEST", type=click.Path(exists=True, path_type=Path))
@click.option("--deep", is_flag=True, help="Decode every file (gzip and JSON fully, images by header).")
@click.option("--strict", is_flag=True, help="Exit 1 when any problem is found.")
@output_option("Write the problem table as Parquet (for --filter exclude-problems:file=PATH).")
@click.option("--json", "as_json", is_flag=True, help="Print the result as JSON instead of the table.")
@format_option("Layout of a dataset root: auto-detect, or a scanner name.")
@click.option("--workers", type=click.IntRange(min=1), help="Worker processes [default: all cores].")
@quiet_option("No progress and no table (with --strict the exit status tells).")
def validate_command(
    source: Path,
    deep: bool,
    strict: bool,
    output: Path | None,
    as_json: bool,
    fmt: str,
    workers: int | None,
    quiet: bool,
) -> None:
    """Check ROOT_OR_MANIFEST: every frame's files (exist, not empty, magic bytes) and every route
    (sensor folders that disagree, gaps in the frame indices); a manifest against the contract first.

    A dataset root is indexed into a temporary manifest first, removed afterwards.
    """
    from datacur.validation.run import validate

    if quiet and as_json:
        raise click.UsageError("give --json or -q/--quiet, not both")
    pandas_probe.skip_unless_third_party(SCANNERS)  # a root's few routes are read here: ~0.2 s less
    with StepProgress(quiet) as progress:
        result = validate(source, deep=deep, output=output, workers=workers, fmt=fmt, progress=progress)
    if not quiet:
        click.echo(result.to_json() if as_json else result.format())
    if strict and not result.problems.is_empty():
        click.get_current_context().exit(1)
