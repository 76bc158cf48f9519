"""`drivelm-routes`: DriveLM-CARLA's route rule for PDM-Lite data (`is_valid_route` of
vqa_dataset/extract_keyframes.py, OpenDriveLab/DriveLM branch DriveLM-CARLA; docs/presets.md).

A route is dropped, checked in the original's order (the first that holds names the drop):
1. `no_results`: no readable results (`route_status` or `route_score` null);
2. `failed_status`: the status is one of the four failure strings (route_policy.FAILED_STATUSES);
3. `infractions`: `route_score < 100` and not both `score_route` == 100 (`math.isclose`, relative
   tolerance 1e-9) and every infraction a min-speed one (a null value cannot show either).
Unlike TF++'s rule there is no `FAILED_` folder test, and a score below 100 also needs a full route
completion to pass.
"""

from __future__ import annotations

from typing import Any

import polars as pl

from datacur.filters.base import Filter, FilterResult
from datacur.filters.route_policy import FAILED_STATUSES

#: math.isclose's default relative tolerance, which the original uses for score_route == 100.
REL_TOL = 1e-9


def is_close_to_100(column: str) -> pl.Expr:
    """`math.isclose(value, 100)` per row (False for null)."""
    value = pl.col(column)
    tolerance = REL_TOL * pl.max_horizontal(value.abs(), pl.lit(100.0))
    return ((value - 100.0).abs() <= tolerance).fill_null(False)


def drivelm_route_reason() -> pl.Expr:
    """Per-row expression: the word that drops the row's route, null when the route is valid."""
    only_min_speed = (pl.col("num_infractions") == pl.col("infractions_min_speed_infractions")).fill_null(
        False
    )
    excused = is_close_to_100("route_completion") & only_min_speed
    return (
        pl.when(pl.col("route_status").is_null() | pl.col("route_score").is_null())
        .then(pl.lit("no_results"))
        .when(pl.col("route_status").is_in(FAILED_STATUSES))
        .then(pl.lit("failed_status"))
        .when((pl.col("route_score") < 100.0) & ~excused)
        .then(pl.lit("infractions"))
        .otherwise(pl.lit(None, dtype=pl.String))
    )


def _apply(frame: pl.DataFrame, params: dict[str, Any], seed: int) -> FilterResult:
    reason = drivelm_route_reason()
    return FilterResult(keep=reason.is_null(), reason=reason)


FILTER = Filter(
    name="drivelm-routes",
    description="DriveLM-CARLA's route rule: results, no failure status, score 100 or a full route with min-speed infractions only.",
    apply=_apply,
    columns=(
        "route_status",
        "route_score",
        "route_completion",
        "num_infractions",
        "infractions_min_speed_infractions",
    ),
    missing_columns_hint="formats without per-route results (e.g. Bench2Drive) cannot use this rule",
)
