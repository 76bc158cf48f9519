"""`datacur synth`: write a realistic synthetic PDM-Lite dataset (for tests, demos and benchmarks)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

from datacur.cli.options import echo_summary, parsed, quiet_option
from datacur.cli.progress import RouteProgress
from datacur.synth import DEFAULT_FRAMES, parse_sensors, synthesize

COUNT = click.IntRange(min=1)


@click.command("synth")
@click.argument("out_dir", type=click.Path(path_type=Path))
@click.option("--routes", type=COUNT, default=20, show_default=True, help="Route folders to write.")
@click.option(
    "--seed", type=click.IntRange(min=0), default=0, show_default=True, help="Same seed, same bytes."
)
@click.option(
    "--faults/--no-faults", default=True, show_default=True, help="Inject corrupt, missing and empty files."
)
@click.option(
    "--frames",
    type=(COUNT, COUNT),
    default=DEFAULT_FRAMES,
    show_default=True,
    metavar="MIN MAX",
    help="Range of frames per route (4 Hz).",
)
@click.option(
    "--sensors",
    default="all",
    show_default=True,
    callback=parsed(parse_sensors),
    help="Folders to write besides measurements/: 'all', 'none' or a comma-separated list (e.g. boxes,rgb).",
)
@click.option(
    "--nested",
    type=click.FloatRange(0.0, 1.0),
    default=0.0,
    show_default=True,
    help="Fraction of routes one folder level deeper (<root>/<set>/<Scenario>/<route>).",
)
@quiet_option("No progress bar and no summary.")
def synth_command(out_dir: Path, frames: tuple[int, int], quiet: bool, **options: Any) -> None:
    """Write a synthetic PDM-Lite dataset of ROUTES route folders into OUT_DIR (new or empty)."""
    if frames[0] > frames[1]:
        raise click.BadParameter(
            f"MIN must not exceed MAX, got {frames[0]} {frames[1]}", param_hint="--frames"
        )
    with RouteProgress(quiet) as progress:  # options: routes, seed, faults, sensors, nested
        summary = synthesize(out_dir, frames=frames, progress=progress, **options)
    echo_summary(summary.format(), quiet)
