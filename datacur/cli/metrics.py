"""`datacur metrics`: RC, IS, DS, km driven, the infraction coefficient I and DS^ = RC x I per route."""

from __future__ import annotations

from pathlib import Path

import click

from datacur.cli.options import usage_errors
from datacur.metrics import FORMULAS, GROUPINGS, MetricsError, check_options, compute_metrics


@click.command("metrics")
@click.argument("inputs", nargs=-1, required=True, type=click.Path(exists=True, path_type=Path))
@click.option(
    "--by", type=click.Choice(GROUPINGS), default="route", show_default=True, help="Rows of the table."
)
@click.option(
    "--penalty-scale",
    type=float,
    default=1.0,
    show_default=True,
    help="Multiplies each base penalty in I and DS^ (the paper uses 0.2 with lb2.0).",
)
@click.option(
    "--formula",
    type=click.Choice(list(FORMULAS)),
    default="lb2.0",
    show_default=True,
    help="How IS is recomputed from the infractions: Leaderboard 2.0 or 2.1.",
)
@click.option("--json", "as_json", is_flag=True, help="Print the result as JSON instead of the tables.")
def metrics_command(
    inputs: tuple[Path, ...], by: str, penalty_scale: float, formula: str, as_json: bool
) -> None:
    """Score INPUT... (dataset roots, manifests, leaderboard checkpoint JSON or Bench2Drive merged.json)."""
    with usage_errors("--penalty-scale", MetricsError):
        check_options(by, penalty_scale, formula)
    result = compute_metrics(inputs, by=by, penalty_scale=penalty_scale, formula=formula)
    click.echo(result.to_json() if as_json else result.format())
