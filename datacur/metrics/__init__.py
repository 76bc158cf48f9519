"""Route metrics: RC, IS, DS recomputed and recorded, km driven, the infraction coefficient I, DS^ = RC x I.

docs/metrics.md has the formulas. The entry points::

    result = compute_metrics(["data/"], by="scenario")          # datacur metrics data/ --by scenario
    table = route_metrics(read_metadata("m.parquet")["routes"])  # a manifest's routes table
    infraction_coefficient({"red_light": 2}, km=4.0)             # I = 0.7 ** (2 / 4)
    early_termination(10.295, 0.43)                              # (x_max, DS(x_max)) = (0.115, 4.23)
"""

from __future__ import annotations

import os
from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import polars as pl

from datacur.metrics.result import MetricsResult, input_notes
from datacur.metrics.scoring import (
    COEFFICIENT_KINDS,
    FORMULAS,
    LB20_PENALTIES,
    LB21_WEIGHTS,
    MetricsError,
    aggregate,
    base_penalties,
    check_formula,
    early_termination,
    infraction_coefficient,
    score_routes,
    stop_threshold,
)
from datacur.metrics.sources import manifest_rows, read_inputs, records_frame

#: The groupings of `--by`.
GROUPINGS = ("route", "scenario", "town")

__all__ = [
    "COEFFICIENT_KINDS",
    "FORMULAS",
    "GROUPINGS",
    "LB20_PENALTIES",
    "LB21_WEIGHTS",
    "MetricsError",
    "MetricsResult",
    "base_penalties",
    "check_options",
    "compute_metrics",
    "early_termination",
    "group_metrics",
    "infraction_coefficient",
    "route_metrics",
    "stop_threshold",
]


def check_options(by: str = "route", penalty_scale: float = 1.0, formula: str = "lb2.0") -> None:
    """MetricsError when a grouping, penalty scale or formula is not valid (and for which reason)."""
    if by not in GROUPINGS:
        raise MetricsError(f"unknown grouping {by!r}; use one of: {', '.join(GROUPINGS)}")
    base_penalties(check_formula(formula), penalty_scale)


def route_metrics(
    routes: Iterable[Mapping[str, Any]], formula: str = "lb2.0", penalty_scale: float = 1.0
) -> pl.DataFrame:
    """Per-route metrics of a manifest's `routes` table (routes without a results record left out)."""
    rows, _ = manifest_rows(routes)
    return score_routes(records_frame(rows), formula, penalty_scale)


def group_metrics(
    route_table: pl.DataFrame, by: str | None = None, formula: str = "lb2.0", penalty_scale: float = 1.0
) -> pl.DataFrame:
    """Means and pooled values of a `route_metrics` table per `by` column (one row when None)."""
    return aggregate(route_table, None if by == "route" else by, formula, penalty_scale)


def compute_metrics(
    inputs: Sequence[str | os.PathLike[str]],
    by: str = "route",
    penalty_scale: float = 1.0,
    formula: str = "lb2.0",
) -> MetricsResult:
    """Read every input (dataset root, manifest, leaderboard checkpoint / merged.json) and score it."""
    check_options(by, penalty_scale, formula)
    found = read_inputs(inputs)
    if not found.rows:
        raise MetricsError(f"no route records in {', '.join(str(i) for i in inputs)}")
    routes = score_routes(records_frame(found.rows), formula, penalty_scale)
    return MetricsResult(
        formula=formula,
        penalty_scale=float(penalty_scale),
        by=by,
        routes=routes,
        groups=None if by == "route" else aggregate(routes, by, formula, penalty_scale),
        summary=aggregate(routes, None, formula, penalty_scale),
        sources=tuple(found.sources),
        notes=tuple(input_notes(routes, Counter(found.counts), formula)),
    )
