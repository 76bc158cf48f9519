"""`exclude-problems`: drop the frames a `datacur validate -o PROBLEMS.parquet` run found broken.

The problem table (kind, route, frame, file, message) is matched on (route, frame): each frame it
names is dropped, with its problem kind as the drop word (the first in
datacur.validation.PROBLEM_KINDS order when a frame has several). `kinds` limits the kinds that
count; `routes=true` drops every frame of a route named by any counted problem, route-level ones
(frame_gap, frame_count_mismatch, route_error) included, as the advice to delete a broken route
by hand does. The raw data is never touched.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import polars as pl

from datacur.errors import PluginError
from datacur.filters.base import Filter, FilterResult, Param
from datacur.validation import PROBLEM_COLUMNS, PROBLEM_KINDS

NAME = "exclude-problems"


def _validate(params: dict[str, Any]) -> None:
    if not params["file"]:
        raise PluginError(f"filter {NAME!r} needs file= (a problems file written by `datacur validate -o`)")
    if not Path(params["file"]).is_file():
        raise PluginError(f"filter {NAME!r} parameter file: no such file {params['file']!r}")


def read_problems(path: str | Path) -> pl.DataFrame:
    """The problem table at `path`; PluginError when it is not one."""
    try:
        problems = pl.read_parquet(path)
    except (OSError, pl.exceptions.PolarsError) as error:
        raise PluginError(f"filter {NAME!r}: cannot read {path} as Parquet ({error})") from None
    missing = [name for name in PROBLEM_COLUMNS if name not in problems.columns]
    if missing:
        raise PluginError(
            f"filter {NAME!r}: {path} lacks column(s) {', '.join(missing)}; "
            "write it with `datacur validate -o PROBLEMS.parquet`"
        )
    return problems


def _apply(frame: pl.DataFrame, params: dict[str, Any], seed: int) -> FilterResult:
    problems = read_problems(params["file"])
    if params["kinds"]:
        problems = problems.filter(pl.col("kind").is_in(params["kinds"]))
    rank = {kind: position for position, kind in enumerate(PROBLEM_KINDS)}
    problems = problems.filter(pl.col("route").is_not_null()).with_columns(
        pl.col("kind").replace_strict(rank, default=len(rank), return_dtype=pl.Int32).alias("_rank")
    )
    keys = ["route"] if params["routes"] else ["route", "frame"]
    if not params["routes"]:
        problems = problems.filter(pl.col("frame").is_not_null())
    first = problems.group_by(keys).agg(pl.col("kind").sort_by("_rank", "kind").first().alias("_problem"))
    rows = frame.select(pl.col("route"), pl.col("frame").cast(pl.Int64))
    matched = rows.join(
        first.with_columns(pl.col(key).cast(rows.schema[key]) for key in keys),
        on=keys,
        how="left",
        maintain_order="left",
    ).get_column("_problem")
    return FilterResult(keep=matched.is_null(), reason=matched)


FILTER = Filter(
    name=NAME,
    description="Drop the frames a `datacur validate -o PROBLEMS.parquet` run found broken.",
    apply=_apply,
    params=(
        Param("file", "str", "", "problems file written by `datacur validate -o`"),
        Param(
            "kinds",
            "list[str]",
            (),
            "problem kinds that drop a frame (all when empty)",
            choices=tuple(PROBLEM_KINDS),
        ),
        Param("routes", "bool", False, "drop every frame of a route with any problem"),
    ),
    columns=("route", "frame"),
    validate=_validate,
)
