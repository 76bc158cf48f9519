"""The filter plugin protocol: typed parameters, the `Filter` object, the `FilterResult` it returns.

A filter is an object registered in the `datacur.filters` entry-point group. The chain
(datacur.filtering) calls it on the full input manifest and combines the results; see docs/filters.md.
"""

from __future__ import annotations

import difflib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import polars as pl

from datacur.errors import PluginError
from datacur.params import Param, parse_params

__all__ = ["CLOSE_ENOUGH", "Column", "Filter", "FilterResult", "Param", "UnknownValueError", "closest"]


class UnknownValueError(PluginError):
    """A filter parameter names a value the manifest does not have (e.g. `towns:exclude=town13`).

    A usage error: `datacur filter` reports it with click's usage message and exit 2. `unknown`
    holds the values not found, `known` the values the manifest has.
    """

    def __init__(self, message: str, unknown: Sequence[Any] = (), known: Sequence[Any] = ()):
        super().__init__(message)
        self.unknown, self.known = list(unknown), list(known)


#: difflib similarity a did-you-mean needs (0.75: `Twon13` -> `Town13`, but `Town99` suggests nothing).
CLOSE_ENOUGH = 0.75


def closest(value: Any, known: Sequence[Any]) -> Any | None:
    """The known value `value` most likely meant: a case-insensitive match first, then difflib's
    closest (case-insensitive) match at CLOSE_ENOUGH, else None."""
    text = str(value).casefold()
    folded = {str(item).casefold(): item for item in reversed(known)}  # the first wins on ties
    if text in folded:
        return folded[text]
    close = difflib.get_close_matches(text, list(folded), n=1, cutoff=CLOSE_ENOUGH)
    return folded[close[0]] if close else None


#: Per-row values a filter may return: a polars expression over the manifest, a Series or an array.
Column = pl.Expr | pl.Series | np.ndarray


@dataclass(frozen=True)
class FilterResult:
    """What a filter decides for each row of the manifest it was given (same length, same order).

    `keep`: bool per row (null counts as drop). `reason`: the word recorded for dropped rows (one
    string, or one per row). `keep_reason`: optional word recorded for kept rows (e.g. `label_change`).
    `warning`: optional sentence about the input the user should hear (label-change: frames whose
    frame t-1 is missing); the decisions stand, the chain records it in its report and lineage and
    `datacur filter` prints it prefixed with the filter's name.
    """

    keep: Column
    reason: str | Column
    keep_reason: str | Column | None = None
    warning: str | None = None


@dataclass(frozen=True)
class Filter:
    """A filter plugin. `apply(frame, params, seed)` returns a FilterResult for every row of `frame`.

    `columns` lists the manifest columns the filter reads, or is a function of the parsed
    parameters returning them; the chain checks them before running anything. `subsampling` marks
    filters that thin out usable frames (label-change, stride) rather than decide which data is
    usable; the epoch factor is computed against the rows the other filters keep. `validate`, if
    given, checks the parsed parameters together and raises PluginError. `missing_columns_hint`
    says what to do when the manifest lacks the columns (it ends the error message).
    """

    name: str
    description: str
    apply: Callable[[pl.DataFrame, dict[str, Any], int], FilterResult]
    params: tuple[Param, ...] = ()
    columns: Sequence[str] | Callable[[dict[str, Any]], Sequence[str]] = ()
    subsampling: bool = False
    validate: Callable[[dict[str, Any]], None] | None = None
    missing_columns_hint: str | None = None

    def required_columns(self, params: Mapping[str, Any]) -> list[str]:
        """The columns `apply` reads with these (parsed) parameters."""
        return list(self.columns(dict(params)) if callable(self.columns) else self.columns)

    def parse_params(self, raw: Mapping[str, Any], label: str | None = None) -> dict[str, Any]:
        """Typed parameters over the defaults (datacur.params); `validate` may reject combinations."""
        values = parse_params(self.params, raw, label or self.name, kind="filter")
        if self.validate is not None:
            self.validate(values)
        return values
