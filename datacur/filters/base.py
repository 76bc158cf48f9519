"""The filter plugin protocol: typed parameters, the `Filter` object, the `FilterResult` it returns.

A filter is an object registered in the `datacur.filters` entry-point group. The chain
(datacur.filtering) calls it on the full input manifest and combines the results; see docs/filters.md.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import polars as pl

from datacur.errors import PluginError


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


#: Parameter kinds a filter can declare.
KINDS = ("float", "int", "bool", "str", "list[str]", "list[int]")

_TRUE = {"true", "yes", "on", "1"}
_FALSE = {"false", "no", "off", "0"}

#: Per-row values a filter may return: a polars expression over the manifest, a Series or an array.
Column = pl.Expr | pl.Series | np.ndarray


@dataclass(frozen=True)
class Param:
    """One typed filter parameter; `minimum` / `maximum` are inclusive bounds, `choices` a closed set."""

    name: str
    kind: str
    default: Any
    help: str = ""
    minimum: float | None = None
    maximum: float | None = None
    choices: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"parameter {self.name!r}: kind {self.kind!r} is not one of {', '.join(KINDS)}")


@dataclass(frozen=True)
class FilterResult:
    """What a filter decides for each row of the manifest it was given (same length, same order).

    `keep`: bool per row (null counts as drop). `reason`: the word recorded for dropped rows (one
    string, or one per row). `keep_reason`: optional word recorded for kept rows (e.g. `label_change`).
    """

    keep: Column
    reason: str | Column
    keep_reason: str | Column | None = None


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
    _index: dict[str, Param] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_index", {param.name: param for param in self.params})

    def required_columns(self, params: Mapping[str, Any]) -> list[str]:
        return list(self.columns(dict(params)) if callable(self.columns) else self.columns)

    def parse_params(self, raw: Mapping[str, Any], label: str | None = None) -> dict[str, Any]:
        """Typed parameters over the defaults; `validate` (if any) may reject combinations."""
        values = parse_params(self.params, raw, label or self.name)
        if self.validate is not None:
            self.validate(values)
        return values


def normalise_key(key: str) -> str:
    """Parameter keys accept `-` for `_` (`keep-random` is `keep_random`)."""
    return key.strip().replace("-", "_")


def parse_params(params: Sequence[Param], raw: Mapping[str, Any], label: str) -> dict[str, Any]:
    """Typed values for every parameter: `raw` (strings or typed values) over the defaults.

    PluginError for unknown keys and bad values, naming the filter and the accepted keys.
    """
    index = {param.name: param for param in params}
    values = {param.name: _copy(param.default) for param in params}
    for key, value in raw.items():
        name = normalise_key(key)
        if name not in index:
            known = ", ".join(index) if index else "none"
            raise PluginError(f"filter {label!r} has no parameter {key!r} (parameters: {known})")
        values[name] = coerce(index[name], value, label)
    return values


def _copy(value: Any) -> Any:
    return list(value) if isinstance(value, list | tuple) else value


def coerce(param: Param, value: Any, label: str) -> Any:
    """`value` (a string, a list of strings from a spec, or a typed value) as `param`'s type, checked."""
    where = f"filter {label!r} parameter {param.name!r}"
    if param.kind.startswith("list["):
        items = value.split(",") if isinstance(value, str) else value
        if not isinstance(items, list | tuple):
            raise PluginError(f"{where}: expected a list, got {value!r}")
        item_kind = param.kind[5:-1]
        result = [_scalar(item_kind, item, where) for item in items]
        if any(item == "" for item in result):
            raise PluginError(f"{where}: empty list item in {value!r}")
        return result
    if isinstance(value, list | tuple):
        if len(value) != 1:
            raise PluginError(f"{where}: expected one value, got {','.join(map(str, value))!r}")
        value = value[0]
    result = _scalar(param.kind, value, where)
    if param.choices is not None and result not in param.choices:
        raise PluginError(f"{where}: {result!r} is not one of {', '.join(param.choices)}")
    if param.minimum is not None and result < param.minimum:
        raise PluginError(f"{where}: {result!r} is below the minimum {param.minimum!r}")
    if param.maximum is not None and result > param.maximum:
        raise PluginError(f"{where}: {result!r} is above the maximum {param.maximum!r}")
    return result


def _scalar(kind: str, value: Any, where: str) -> Any:
    if kind == "str":
        if not isinstance(value, str):
            raise PluginError(f"{where}: expected a string, got {value!r}")
        return value.strip()
    if kind == "bool":
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.strip().lower() in _TRUE | _FALSE:
            return value.strip().lower() in _TRUE
        raise PluginError(f"{where}: expected true or false, got {value!r}")
    if isinstance(value, bool):
        raise PluginError(f"{where}: expected a number, got {value!r}")
    if kind == "int":
        if isinstance(value, int):
            return value
        if isinstance(value, str):
            try:
                return int(value.strip())
            except ValueError:
                pass
        raise PluginError(f"{where}: expected an integer, got {value!r}")
    # float
    try:
        number = float(value.strip()) if isinstance(value, str) else float(value)
    except (TypeError, ValueError):
        raise PluginError(f"{where}: expected a number, got {value!r}") from None
    if not math.isfinite(number):
        raise PluginError(f"{where}: expected a finite number, got {value!r}")
    return number


def parse_filter_spec(spec: str) -> tuple[str, dict[str, str | list[str]]]:
    """`NAME[:key=value,...]` as (name, raw parameters). A comma-separated item without `=` continues
    the previous key's value as a list: `towns:exclude=Town12,Town13` gives exclude=[Town12, Town13].
    """
    name, _, rest = spec.partition(":")
    name = name.strip()
    if not name:
        raise PluginError(f"bad filter spec {spec!r}: expected NAME[:key=value,...]")
    raw: dict[str, list[str]] = {}
    key = None
    for item in rest.split(",") if rest.strip() else []:
        if "=" in item:
            key, _, value = item.partition("=")
            key = normalise_key(key)
            if not key:
                raise PluginError(f"bad filter spec {spec!r}: empty parameter name in {item!r}")
            if key in raw:
                raise PluginError(f"bad filter spec {spec!r}: parameter {key!r} given twice")
            raw[key] = [value.strip()]
        elif key is None or not item.strip():
            raise PluginError(f"bad filter spec {spec!r}: expected key=value, got {item!r}")
        else:
            raw[key].append(item.strip())
    return name, {k: v[0] if len(v) == 1 else v for k, v in raw.items()}
