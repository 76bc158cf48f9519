"""`datacur index ROOT [ROOT ...]`: scan route folders into a manifest."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import click

from datacur.cli.progress import RouteProgress

if TYPE_CHECKING:
    from datacur.indexing import IndexSummary


class _FormatChoice(click.ParamType):
    """`auto` or an installed scanner name; unknown names get a did-you-mean usage error."""

    name = "format"

    def convert(self, value, param, ctx):
        from datacur.plugins import SCANNERS, plugin_names, unknown_plugin_message

        if value == "auto" or value in plugin_names(SCANNERS):
            return value
        self.fail(unknown_plugin_message(SCANNERS, value), param, ctx)


@click.command("index")
@click.argument(
    "roots", nargs=-1, required=True, type=click.Path(exists=True, file_okay=False, path_type=Path)
)
@click.option(
    "-o",
    "--output",
    type=click.Path(path_type=Path),
    help="Manifest to write [default: manifests/<root folder name>.parquet].",
)
@click.option(
    "--format",
    "fmt",
    type=_FormatChoice(),
    default="auto",
    show_default=True,
    help="Dataset layout: auto-detect, or a scanner name (pdm-lite, ...).",
)
@click.option(
    "--workers",
    type=click.IntRange(min=1),
    default=None,
    help="Worker processes reading routes [default: all cores].",
)
@click.option("-q", "--quiet", is_flag=True, help="No progress bar and no summary.")
def index_command(
    roots: tuple[Path, ...], output: Path | None, fmt: str, workers: int | None, quiet: bool
) -> None:
    """Index the route folders under ROOT(s) into a Parquet manifest, one row per frame.

    Re-running onto an existing manifest re-reads only the routes whose files changed.
    """
    from datacur.indexing import index_dataset

    progress = RouteProgress(quiet)
    try:
        summary = index_dataset(roots, output=output, fmt=fmt, workers=workers, progress=progress)
    finally:
        progress.close()
    if quiet:
        return
    click.echo(describe(summary))
    if summary.undecodable_names:  # once, after the summary
        click.echo(
            f"warning: {summary.undecodable_names:,} names in {summary.undecodable_routes:,} routes are "
            "not valid UTF-8 (route folders, files in sensor folders); the manifest writes such bytes "
            "as \\xHH, datacur.disk_path(path) gives the path on disk (docs/manifest.md)",
            err=True,
        )


def describe(summary: IndexSummary) -> str:
    """The summary line; every count with a thousands separator, as every command prints them."""
    kinds = ", ".join(f"{kind} {count:,}" for kind, count in sorted(summary.error_kinds.items()))
    reused = (
        f" ({summary.routes_read:,} read, {summary.routes_reused:,} unchanged)"
        if summary.routes_reused
        else ""
    )
    return (
        f"indexed {summary.routes:,} routes{reused}, {summary.frames:,} frames "
        f"({summary.invalid_frames:,} invalid{': ' + kinds if kinds else ''}); "
        f"{summary.empty_routes:,} routes without frames, {summary.route_errors:,} with route errors; "
        f"{summary.seconds:.1f} s -> {summary.output}"
    )
