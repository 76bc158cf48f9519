"""`datacur report`: write a self-contained HTML statistics page of a manifest."""

from __future__ import annotations

import sys
from pathlib import Path

import click

from datacur.report import ReportSummary, default_output, write_report


class ProgressLine:
    """One line on stderr, rewritten in place for each step; silent when stderr is not a terminal."""

    def __init__(self) -> None:
        self.enabled = sys.stderr.isatty()
        self.width = 0

    def __call__(self, step: str) -> None:
        if self.enabled:
            text = f"report: {step}..."
            click.echo(f"\r{text:<{self.width}}", nl=False, err=True)
            self.width = max(self.width, len(text))

    def close(self) -> None:
        if self.enabled and self.width:
            click.echo(f"\r{'':<{self.width}}\r", nl=False, err=True)


def describe(summary: ReportSummary) -> str:
    """The line printed when the report is written."""
    compared = f" against {summary.compared_frames:,} kept" if summary.compared_frames is not None else ""
    return (
        f"wrote {summary.path} ({summary.bytes / 1e6:.2f} MB): {summary.frames:,} frames{compared}, "
        f"{len(summary.sections)} sections ({', '.join(summary.sections)}) in {summary.seconds:.1f} s"
    )


@click.command("report")
@click.argument("manifest", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.option(
    "--compare",
    type=click.Path(exists=True, dir_okay=False, path_type=Path),
    help="A second manifest to compare with, e.g. the filtered one for a raw MANIFEST.",
)
@click.option(
    "-o",
    "--output",
    type=click.Path(path_type=Path),
    help="HTML file to write [default: <manifest stem>.report.html beside the manifest].",
)
def report_command(manifest: Path, compare: Path | None, output: Path | None) -> None:
    """Write a self-contained HTML report of MANIFEST: routes, scenarios, speed labels, label changes,
    data problems, and with --compare a before/after comparison."""
    progress = ProgressLine()
    try:
        summary = write_report(manifest, output or default_output(manifest), compare, progress=progress)
    finally:
        progress.close()
    click.echo(describe(summary))
