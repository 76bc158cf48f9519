"""`stride`: keep every `step`-th frame index from `offset` on (a baseline for subsampling)."""

from __future__ import annotations

from typing import Any

import polars as pl

from datacur.filters.base import Filter, FilterResult, Param


def _apply(frame: pl.DataFrame, params: dict[str, Any], seed: int) -> FilterResult:
    offset, step = params["offset"], params["step"]
    index = pl.col("frame").cast(pl.Int64)
    keep = (index >= offset) & ((index - offset) % step == 0)
    return FilterResult(keep=keep.fill_null(False), reason="stride")


FILTER = Filter(
    name="stride",
    description="Keep frames whose index is offset, offset + step, offset + 2 step, ...",
    apply=_apply,
    params=(
        Param("step", "int", 2, "keep one frame index in `step`", minimum=1),
        Param("offset", "int", 0, "first frame index kept", minimum=0),
    ),
    columns=("frame",),
    subsampling=True,
)
