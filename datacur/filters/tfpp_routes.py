"""`tfpp-routes`: the repetitions and towns TF++'s Leaderboard 2.0 loader trains on.

The loader (carla_garage, branch leaderboard_2, team_code/data.py; docs/presets.md) reads both from
the route folder's name: the repetition from `_Rep(\\d+)`, kept when below `num_repetitions`, and
the town number from `Town(\\d+)`, dropped when it is in `val_towns` (with `validation`, only those
are kept). A name without either pattern makes the loader fail; here it is dropped
(`unparsed_name`). The rest of the loader's route rule is `route-policy` (`tfpp`).
"""

from __future__ import annotations

from typing import Any

import polars as pl

from datacur.filters.base import Filter, FilterResult, Param

#: The loader's patterns, searched in the route folder's name (the first match counts, as re.search).
REPETITION_PATTERN = r"_Rep(\d+)"
TOWN_PATTERN = r"Town(\d+)"


def folder_number(pattern: str) -> pl.Expr:
    """The first group of `pattern` in the route folder's name (the last part of `route`), as an
    integer; null when the name does not match."""
    folder = pl.col("route").str.split("/").list.last()
    return folder.str.extract(pattern, 1).cast(pl.Int64, strict=False)


def tfpp_route_reason(num_repetitions: int, val_towns: list[int], validation: bool) -> pl.Expr:
    """Per-row expression: the word that drops the row's route, null when the loader keeps it."""
    repetition, town = folder_number(REPETITION_PATTERN), folder_number(TOWN_PATTERN)
    in_validation = town.is_in(val_towns) if val_towns else pl.lit(False)
    wrong_split = in_validation.not_() if validation else in_validation
    return (
        pl.when(repetition.is_null())
        .then(pl.lit("unparsed_name"))
        .when(repetition >= num_repetitions)
        .then(pl.lit("repetition"))
        .when(town.is_null())
        .then(pl.lit("unparsed_name"))
        .when(wrong_split)
        .then(pl.lit("training_town" if validation else "validation_town"))
        .otherwise(pl.lit(None, dtype=pl.String))
    )


def _apply(frame: pl.DataFrame, params: dict[str, Any], seed: int) -> FilterResult:
    reason = tfpp_route_reason(params["num_repetitions"], params["val_towns"], params["validation"])
    return FilterResult(keep=reason.is_null(), reason=reason)


FILTER = Filter(
    name="tfpp-routes",
    description="TF++'s loader: repetitions below num_repetitions, towns outside val_towns (from the folder name).",
    apply=_apply,
    params=(
        Param("num_repetitions", "int", 1, "keep repetitions (_Rep<r>) below this", minimum=1),
        Param("val_towns", "list[int]", (), "town numbers (Town<n>) held out for validation"),
        Param("validation", "bool", False, "keep only the val_towns instead (the validation set)"),
    ),
    columns=("route",),
)
