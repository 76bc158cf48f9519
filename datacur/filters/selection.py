"""`towns`, `scenarios`, `repetitions`: keep or withhold routes by town, scenario type or repetition.

`include` keeps only the listed values; `exclude` drops the listed values (e.g. `towns:exclude=Town13`
withholds the paper's validation town). Both may be given; a row must pass both.
"""

from __future__ import annotations

import polars as pl

from datacur.errors import PluginError
from datacur.filters.base import Filter, FilterResult, Param


def _selection(name: str, column: str, kind: str, noun: str) -> Filter:
    def validate(params: dict) -> None:
        if not params["include"] and not params["exclude"]:
            raise PluginError(f"filter {name!r} needs include= or exclude= (a list of {noun}s)")

    def apply(frame: pl.DataFrame, params: dict, seed: int) -> FilterResult:
        include, exclude = params["include"], params["exclude"]
        value = pl.col(column)
        included = value.is_in(include).fill_null(False) if include else pl.lit(True)
        excluded = value.is_in(exclude).fill_null(False) if exclude else pl.lit(False)
        reason = pl.when(included).then(pl.lit("excluded")).otherwise(pl.lit("not_included"))
        return FilterResult(keep=included & ~excluded, reason=reason)

    return Filter(
        name=name,
        description=f"Keep only the {noun}s in `include`; drop the {noun}s in `exclude`.",
        apply=apply,
        params=(
            Param("include", kind, (), f"{noun}s to keep (all when empty)"),
            Param("exclude", kind, (), f"{noun}s to drop"),
        ),
        columns=(column,),
        validate=validate,
    )


TOWNS = _selection("towns", "town", "list[str]", "town")
SCENARIOS = _selection("scenarios", "scenario", "list[str]", "scenario")
REPETITIONS = _selection("repetitions", "repetition", "list[int]", "repetition")
