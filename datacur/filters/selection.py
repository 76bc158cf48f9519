"""`towns`, `scenarios`, `repetitions`: keep or withhold routes by town, scenario type or repetition.

`include` keeps only the listed values; `exclude` drops the listed values (e.g. `towns:exclude=Town13`
withholds the paper's validation town). Both may be given; a row must pass both.

A listed value the manifest does not have is a typo until shown otherwise (`town13` selects nothing
and withholds nothing): UnknownValueError naming it, a did-you-mean and the manifest's values. With
`strict=false` such values are allowed (a chain shared by shards or datasets that lack some values).
An empty manifest has no values to check against and is not refused.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import polars as pl

from datacur.errors import PluginError
from datacur.filters.base import Filter, FilterResult, Param, UnknownValueError, closest

#: At most this many of the manifest's values are listed in an UnknownValueError message.
MAX_LISTED = 40


def _selection(name: str, column: str, kind: str, noun: str, plural: str) -> Filter:
    def validate(params: dict[str, Any]) -> None:
        if not params["include"] and not params["exclude"]:
            raise PluginError(f"filter {name!r} needs include= or exclude= (a list of {plural})")

    def apply(frame: pl.DataFrame, params: dict[str, Any], seed: int) -> FilterResult:
        include, exclude = params["include"], params["exclude"]
        if params["strict"] and frame.height:
            check_known(
                name, frame.get_column(column), {"include": include, "exclude": exclude}, noun, plural
            )
        value = pl.col(column)
        included = value.is_in(include).fill_null(False) if include else pl.lit(True)
        excluded = value.is_in(exclude).fill_null(False) if exclude else pl.lit(False)
        reason = pl.when(included).then(pl.lit("excluded")).otherwise(pl.lit("not_included"))
        return FilterResult(keep=included & ~excluded, reason=reason)

    return Filter(
        name=name,
        description=f"Keep only the {plural} in `include`; drop the {plural} in `exclude`.",
        apply=apply,
        params=(
            Param("include", kind, (), f"{plural} to keep (all when empty)"),
            Param("exclude", kind, (), f"{plural} to drop"),
            Param(
                "strict", "bool", True, f"refuse {plural} the manifest does not have (a typo selects nothing)"
            ),
        ),
        columns=(column,),
        validate=validate,
    )


def check_known(
    name: str, values: pl.Series, lists: dict[str, Sequence[Any]], noun: str, plural: str
) -> None:
    """UnknownValueError if a value of `lists` (parameter -> listed values) is not in `values`."""
    listed = [item for items in lists.values() for item in items]
    if not listed:
        return
    known = values.drop_nulls().unique().sort().to_list()  # a few dozen values at most
    present = set(known)
    missing = {item for item in listed if item not in present}
    if not missing:
        return
    problems = []
    for key, items in lists.items():
        unknown = [item for item in dict.fromkeys(items) if item in missing]
        if unknown:
            hints = []
            for item in unknown:
                guess = closest(item, known)
                hints.append(f"{item!r}" + (f" (did you mean {guess!r}?)" if guess is not None else ""))
            problems.append(f"{key}={', '.join(hints)}")
    if known:
        shown = ", ".join(map(str, known[:MAX_LISTED]))
        more = f", ... ({len(known):,} in all)" if len(known) > MAX_LISTED else ""
        listing = f"the manifest's {plural}: {shown}{more}"
    else:
        listing = f"the manifest has no {noun} values"
    raise UnknownValueError(
        f"filter {name!r}: {plural} not in the manifest: {'; '.join(problems)}; {listing} "
        f"(strict=false allows absent {plural})",
        unknown=sorted(missing, key=str),
        known=known,
    )


TOWNS = _selection("towns", "town", "list[str]", "town", "towns")
SCENARIOS = _selection("scenarios", "scenario", "list[str]", "scenario", "scenarios")
REPETITIONS = _selection("repetitions", "repetition", "list[int]", "repetition", "repetitions")
