"""`datacur synth`: write a realistic synthetic PDM-Lite dataset (for tests, demos and benchmarks)."""

from __future__ import annotations

from pathlib import Path

import click

from datacur.synth import ALL_FOLDERS, DEFAULT_FRAMES, synthesize

SENSOR_CHOICES = [folder for folder in ALL_FOLDERS if folder != "measurements"]


def _sensors(ctx: click.Context, param: click.Parameter, value: str) -> tuple[str, ...] | None:
    """'all' -> None (every folder), 'none' -> (), else a comma-separated list of folder names."""
    if value == "all":
        return None
    if value == "none":
        return ()
    names = tuple(name.strip() for name in value.split(",") if name.strip())
    unknown = [name for name in names if name not in SENSOR_CHOICES]
    if unknown or not names:
        raise click.BadParameter(
            f"unknown folder(s) {unknown}; use 'all', 'none' or some of: {', '.join(SENSOR_CHOICES)}"
        )
    return names


@click.command("synth")
@click.argument("out_dir", type=click.Path(path_type=Path))
@click.option(
    "--routes", type=click.IntRange(min=1), default=20, show_default=True, help="Route folders to write."
)
@click.option(
    "--seed", type=click.IntRange(min=0), default=0, show_default=True, help="Same seed, same bytes."
)
@click.option(
    "--faults/--no-faults", default=True, show_default=True, help="Inject corrupt, missing and empty files."
)
@click.option(
    "--frames",
    type=(click.IntRange(min=1), click.IntRange(min=1)),
    default=DEFAULT_FRAMES,
    show_default=True,
    metavar="MIN MAX",
    help="Range of frames per route (4 Hz).",
)
@click.option(
    "--sensors",
    default="all",
    show_default=True,
    callback=_sensors,
    help="Folders to write besides measurements/: 'all', 'none' or a comma-separated list (e.g. boxes,rgb).",
)
@click.option(
    "--nested",
    type=click.FloatRange(0.0, 1.0),
    default=0.0,
    show_default=True,
    help="Fraction of routes one folder level deeper (<root>/<set>/<Scenario>/<route>).",
)
def synth_command(
    out_dir: Path,
    routes: int,
    seed: int,
    faults: bool,
    frames: tuple[int, int],
    sensors: tuple[str, ...] | None,
    nested: float,
) -> None:
    """Write a synthetic PDM-Lite dataset of ROUTES route folders into OUT_DIR (new or empty)."""
    if frames[0] > frames[1]:
        raise click.BadParameter(
            f"MIN must not exceed MAX, got {frames[0]} {frames[1]}", param_hint="--frames"
        )
    summary = synthesize(
        out_dir, routes=routes, seed=seed, faults=faults, frames=frames, sensors=sensors, nested=nested
    )
    click.echo(summary.line())
