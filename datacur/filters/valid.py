"""`valid`: drop frames whose measurements could not be read (`valid` false or null)."""

from __future__ import annotations

from typing import Any

import polars as pl

from datacur.filters.base import Filter, FilterResult


def _apply(frame: pl.DataFrame, params: dict[str, Any], seed: int) -> FilterResult:
    return FilterResult(keep=pl.col("valid").fill_null(False), reason="invalid")


FILTER = Filter(
    name="valid",
    description="Drop invalid frames (unreadable or missing measurements).",
    apply=_apply,
    columns=("valid",),
)
