"""`skip-first`: drop the first frames of every route (frame index below `frames`), as TF++ does."""

from __future__ import annotations

from typing import Any

import polars as pl

from datacur.filters.base import Filter, FilterResult, Param


def _apply(frame: pl.DataFrame, params: dict[str, Any], seed: int) -> FilterResult:
    return FilterResult(keep=(pl.col("frame") >= params["frames"]).fill_null(False), reason="skip_window")


FILTER = Filter(
    name="skip-first",
    description="Drop frames with an index below `frames` (10 = 2.5 s at 4 Hz), as TF++ does.",
    apply=_apply,
    params=(Param("frames", "int", 10, "frames dropped at the start of each route", minimum=0),),
    columns=("frame",),
)
