"""Aggregations about which frames a filter keeps: label-change timelines and a base-vs-filtered comparison.

Pure polars / numpy like `aggregate`; the label-change mask itself comes from
datacur.filters.label_change so the report shows exactly what the filter decides.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import polars as pl

from datacur.filters import label_change as label_change_filter
from datacur.filters.route_policy import policy_reason
from datacur.labels import SPEED_CLASSES, speed_class_index

#: The checkpoint whose angle a timeline shows (the 10th, the last one TF++ trains on).
TIMELINE_CHECKPOINT = 10


def _keys(frame: pl.DataFrame) -> list[str]:
    return ["root", "route"] if "root" in frame.columns else ["route"]


def checkpoint_angle(checkpoint: int = TIMELINE_CHECKPOINT, dtype: pl.DataType | None = None) -> pl.Expr:
    """degrees(atan2(y, x)) of the `checkpoint`-th point (1-based; short lists repeat their last point)."""
    points = pl.col("checkpoints")
    point = points.list.get(pl.min_horizontal(points.list.len(), checkpoint) - 1, null_on_oob=True)
    inner = dtype.inner if isinstance(dtype, pl.List) else None
    if isinstance(inner, pl.Array):
        x, y = point.arr.get(0), point.arr.get(1)
    else:
        x, y = point.list.get(0, null_on_oob=True), point.list.get(1, null_on_oob=True)
    # In float64 whatever the points' storage (float32 since schema version 2), as the filter computes.
    return pl.arctan2(y.cast(pl.Float64), x.cast(pl.Float64)).degrees().alias("checkpoint_angle")


def example_routes(frame: pl.DataFrame, count: int = 3) -> list[dict[str, Any]]:
    """Up to `count` routes to draw timelines for: the longest valid route of each of the biggest scenarios."""
    keys = _keys(frame)
    lengths = (
        frame.filter(pl.col("valid"))
        .group_by([*keys, "scenario"])
        .agg(pl.len().alias("frames"))
        .sort(["frames", *keys], descending=[True, *([False] * len(keys))])
    )
    chosen = lengths.unique("scenario", keep="first", maintain_order=True).head(count)
    return chosen.select(keys).to_dicts()


def timeline(
    frame: pl.DataFrame,
    route: dict[str, Any],
    label_change: pl.Series,
    kept: pl.Series | None,
    brake_as_zero: bool = label_change_filter.DEFAULTS["brake_as_zero"],
) -> pl.DataFrame:
    """One route in frame order: effective target speed (the filter's, null where unknown),
    checkpoint angle, label_change and kept flags."""
    rows = frame.select(pl.all_horizontal(pl.col(key) == value for key, value in route.items())).to_series()
    selected = frame.filter(rows).with_columns(
        label_change.filter(rows).alias("label_change"),
        kept.filter(rows).alias("kept") if kept is not None else pl.lit(None, pl.Boolean).alias("kept"),
    )
    angle = (
        checkpoint_angle(dtype=frame.schema["checkpoints"])
        if "checkpoints" in frame.columns
        else pl.lit(None, pl.Float64).alias("checkpoint_angle")
    )
    columns = ["frame", "valid", "effective_target_speed", "checkpoint_angle", "label_change", "kept"]
    speed = label_change_filter.effective_speed_expr(brake_as_zero).alias("effective_target_speed")
    return selected.with_columns(speed, angle).select(columns).sort("frame")


# --- base vs filtered ---------------------------------------------------------------------------


def kept_in(base: pl.DataFrame, other: pl.DataFrame) -> pl.Series:
    """For each row of `base`: is the same (root, route, frame) among the kept rows of `other`?"""
    keys = [k for k in (*_keys(base), "frame") if k in other.columns]
    rows = other.filter(pl.col("kept")) if "kept" in other.columns else other
    present = rows.select(keys).unique().with_columns(pl.lit(True).alias("kept"))
    joined = base.select(keys).with_row_index("row").join(present, on=keys, how="left").sort("row")
    return joined["kept"].fill_null(False)


def kept_rows(frame: pl.DataFrame) -> int:
    """The frames a manifest keeps: its `kept = true` rows for a --keep-all manifest, else every row."""
    return int(frame["kept"].fill_null(False).sum()) if "kept" in frame.columns else frame.height


def kept_column(frame: pl.DataFrame) -> pl.Series | None:
    """The frame's own kept flags: `kept` of a --keep-all manifest, True for a filtered one, else None."""
    if "kept" in frame.columns:
        return frame["kept"].fill_null(False)
    if "keep_reason" in frame.columns:
        return pl.Series("kept", np.ones(frame.height, dtype=bool))
    return None


def kept_share_by(frame: pl.DataFrame, kept: pl.Series, by: str) -> pl.DataFrame:
    """Per value of `by`: frames, kept frames and the kept share; by frames, descending."""
    return (
        frame.select(pl.col(by).fill_null("(none)"), kept.alias("kept"))
        .group_by(by)
        .agg(pl.len().alias("frames"), pl.col("kept").sum().cast(pl.Int64))
        .with_columns((pl.col("kept") / pl.col("frames")).alias("share"))
        .sort(["frames", by], descending=[True, False])
    )


#: Columns each route policy reads (policy_reason); a policy whose columns are missing is not inferred.
_POLICY_COLUMNS = {
    "tfpp": ("route", "route_status", "route_score", "num_infractions", "infractions_min_speed_infractions"),
    "perfect": ("route_status",),
    "completed": ("route_completion",),
    "all": (),
}


def drop_reasons(
    base: pl.DataFrame, other: pl.DataFrame, metadata: dict[str, Any] | None, kept: pl.Series | None = None
) -> pl.Series:
    """For each row of `base`: why `other` does not keep it ("route-policy (failed_status)", ...), null
    when it does. `kept`: `kept_in(base, other)` when the caller has it (the report's context).

    A --keep-all `other` says why (drop_reason, with its drop_rule); for a filtered `other` the reason
    is re-derived from `base` with the steps of the filter's lineage: the first of `valid` (invalid
    frame) and `route-policy` (its policy's rule) that drops the row, else the filter's other steps.
    """
    kept = kept_in(base, other) if kept is None else kept
    if "drop_reason" in other.columns:
        keys = [k for k in (*_keys(base), "frame") if k in other.columns]
        rule = pl.col("drop_rule") if "drop_rule" in other.columns else pl.lit(None, pl.String)
        labels = other.select(
            *keys,
            pl.when(rule.is_not_null())
            .then(pl.format("{} ({})", pl.col("drop_reason"), rule))
            .otherwise(pl.col("drop_reason"))
            .alias("reason"),
        ).unique(keys, keep="first")
        rows = base.select(keys).with_row_index("row").join(labels, on=keys, how="left").sort("row")
        reason = rows["reason"]
    else:
        reason = base.with_columns(_inferred_reason(base, metadata))["reason"]
    return (
        pl.DataFrame({"kept": kept, "reason": reason.fill_null("not in the after-manifest")})
        .select(pl.when(~pl.col("kept")).then(pl.col("reason")).alias("drop_reason"))
        .to_series()
    )


def _inferred_reason(base: pl.DataFrame, metadata: dict[str, Any] | None) -> pl.Expr:
    """The filter lineage's valid and route-policy steps re-applied to `base`, first match wins."""
    entries = ((filter_step(metadata) or {}).get("parameters") or {}).get("filters") or []
    named = [e for e in entries if isinstance(e, dict) and isinstance(e.get("name"), str)]
    parts: list[pl.Expr] = []
    others: list[str] = []
    for entry in named:
        policy = (entry.get("params") or {}).get("policy", "tfpp")
        if entry["name"] == "valid":
            parts.append(pl.when(~pl.col("valid")).then(pl.lit("valid (invalid)")))
        elif entry["name"] == "route-policy" and all(
            c in base.columns for c in _POLICY_COLUMNS.get(policy, ("?",))
        ):
            parts.append(pl.format("route-policy ({})", policy_reason(policy)))
        else:
            others.append(entry["name"])
    fallback = pl.lit(", ".join(others) if others else None, pl.String)
    return pl.coalesce(*parts, fallback).alias("reason")


def dominant_reason(frame: pl.DataFrame, reasons: pl.Series, by: str) -> pl.DataFrame:
    """Per value of `by`: the most frequent of `reasons` (nulls left out) and its share of the non-null ones."""
    return (
        frame.select(pl.col(by).fill_null("(none)"), reasons.alias("reason"))
        .filter(pl.col("reason").is_not_null())
        .group_by(by, "reason")
        .agg(pl.len().alias("frames"))
        .with_columns((pl.col("frames") / pl.col("frames").sum().over(by)).alias("reason_share"))
        .sort(["frames", "reason"], descending=[True, False])
        .unique(by, keep="first", maintain_order=True)
        .select(by, "reason", "reason_share")
    )


def kept_share_by_class(
    frame: pl.DataFrame, kept: pl.Series, classes: Sequence[float] = SPEED_CLASSES
) -> pl.DataFrame:
    """Per hard speed class of the valid frames: frames, kept frames and the kept share."""
    valid = frame["valid"].fill_null(False)
    index = speed_class_index(frame["target_speed"].filter(valid), frame["brake"].filter(valid), classes)
    table = pl.DataFrame({"class": index, "kept": kept.filter(valid).to_numpy()}).filter(pl.col("class") >= 0)
    counts = table.group_by("class").agg(pl.len().alias("frames"), pl.col("kept").sum().cast(pl.Int64))
    every = pl.DataFrame(
        {"class": np.arange(len(classes), dtype=np.int64), "speed": np.asarray(classes, float)}
    )
    return (
        every.join(counts, on="class", how="left")
        .with_columns(
            pl.col("frames").fill_null(0).cast(pl.Int64), pl.col("kept").fill_null(0).cast(pl.Int64)
        )
        .with_columns((pl.col("kept") / pl.col("frames").clip(lower_bound=1)).alias("share"))
    )


def keep_reasons(frame: pl.DataFrame) -> pl.DataFrame:
    """Kept frames per keep_reason (and dropped frames per drop_reason for a --keep-all manifest)."""
    parts = []
    if "keep_reason" in frame.columns:
        kept = frame.filter(pl.col("kept")) if "kept" in frame.columns else frame
        parts.append(
            kept.group_by(pl.col("keep_reason").fill_null("(none)").alias("reason"))
            .agg(pl.len().alias("frames"))
            .with_columns(pl.lit("kept").alias("outcome"))
        )
    if "drop_reason" in frame.columns:
        parts.append(
            frame.filter(pl.col("drop_reason").is_not_null())
            .group_by(pl.col("drop_reason").alias("reason"))
            .agg(pl.len().alias("frames"))
            .with_columns(pl.lit("dropped").alias("outcome"))
        )
    if not parts:
        return pl.DataFrame(schema={"outcome": pl.String, "reason": pl.String, "frames": pl.UInt32})
    return (
        pl.concat(parts)
        .select("outcome", "reason", "frames")
        .sort(["outcome", "frames"], descending=[True, True])
    )


def filter_step(metadata: dict[str, Any] | None) -> dict[str, Any] | None:
    """The last `filter` step of a manifest's lineage, or None."""
    steps = [s for s in (metadata or {}).get("lineage") or [] if s.get("command") == "filter"]
    return steps[-1] if steps else None


def filter_warnings(metadata: dict[str, Any] | None) -> list[str]:
    """What the filters of the last `filter` step said about their input (its `warnings`; none in
    manifests filtered before datacur recorded them)."""
    warnings = (filter_step(metadata) or {}).get("warnings") or []
    return [str(warning) for warning in warnings]


def waterfall(metadata: dict[str, Any] | None) -> pl.DataFrame | None:
    """Filter steps of the last filter in a manifest's lineage: step, rows_in, dropped, rows_out, why.

    Reads the lineage step's `steps` (a list of {name, rows_in, dropped, reasons}); without them,
    one step from the step's rows_in / rows_out. None when the lineage has no filter step.
    """
    step = filter_step(metadata)
    if step is None:
        return None
    rows = [
        {
            "step": str(entry.get("name") or "?"),
            "rows_in": int(entry["rows_in"]),
            "dropped": int(entry["dropped"]),
            "why": ", ".join(f"{rule} {n:,}" for rule, n in (entry.get("reasons") or {}).items() if n),
        }
        for entry in step.get("steps") or []
        if isinstance(entry, dict) and entry.get("rows_in") is not None and entry.get("dropped") is not None
    ]
    if not rows:
        if step.get("rows_in") is None or step.get("rows_out") is None:
            return None
        rows = [
            {
                "step": "filter",
                "rows_in": step["rows_in"],
                "dropped": step["rows_in"] - step["rows_out"],
                "why": "",
            }
        ]
    schema = {"step": pl.String, "rows_in": pl.Int64, "dropped": pl.Int64, "why": pl.String}
    return pl.DataFrame(rows, schema=schema).with_columns(
        (pl.col("rows_in") - pl.col("dropped")).alias("rows_out")
    )


# --- data problems ------------------------------------------------------------------------------


def error_kinds(frame: pl.DataFrame, examples: int = 3) -> pl.DataFrame:
    """Invalid frames per error kind: frames, routes, and a few example paths with their errors."""
    invalid = frame.filter(~pl.col("valid"))
    kind = pl.col("error_kind") if "error_kind" in invalid.columns else pl.lit(None, pl.String)
    where = pl.col("route") + pl.lit(" · frame ") + pl.col("frame").cast(pl.String)
    example = pl.concat_str([where, pl.col("error").fill_null("no error message")], separator=": ")
    return (
        invalid.with_columns(kind.fill_null("unknown").alias("kind"), example.alias("example"))
        .sort(_keys(invalid) + ["frame"])
        .group_by("kind")
        .agg(
            pl.len().alias("frames"),
            pl.col("route").n_unique().alias("routes"),
            pl.col("example").head(examples),
        )
        .sort(["frames", "kind"], descending=[True, False])
    )


def route_errors(routes: pl.DataFrame, limit: int = 20) -> pl.DataFrame:
    """Routes whose folder could not be fully read (no results file, no frames, ...): route, error."""
    if "error" not in routes.columns:
        return pl.DataFrame(schema={"route": pl.String, "error": pl.String})
    return routes.filter(pl.col("error").is_not_null()).select("route", "error").sort("route").head(limit)
