"""`unseen-reaction`: drop frames where the expert reacts to an object its LiDAR does not see.

A frame is dropped when `reaction_points == 0`: the object the expert slows down or stops for
(`reaction_kind`, `reaction_object_id`) is in the frame's boxes with no LiDAR hits, so a model
with the same sensors could not know why the expert brakes (docs/style.md). Frames without a
reaction, and frames whose object's count is unknown (null), are kept. With `datacur filter
--keep-all` the dropped frames stay, flagged with `drop_reason = unseen-reaction`.
"""

from __future__ import annotations

from typing import Any

import polars as pl

from datacur.filters.base import Filter, FilterResult


def _apply(frame: pl.DataFrame, params: dict[str, Any], seed: int) -> FilterResult:
    return FilterResult(keep=(pl.col("reaction_points") != 0).fill_null(True), reason="unseen_reaction")


FILTER = Filter(
    name="unseen-reaction",
    description="Drop frames whose reaction object has no LiDAR points (reaction_points = 0).",
    apply=_apply,
    columns=("reaction_points",),
    missing_columns_hint=(
        "the reaction columns come from `datacur index` of a PDM-Lite dataset; re-index the data with "
        "this datacur to add them"
    ),
)
