"""`drivelm-keyframes`: DriveLM-CARLA's keyframe rule for PDM-Lite data (`process_route` of
vqa_dataset/extract_keyframes.py, OpenDriveLab/DriveLM branch DriveLM-CARLA; docs/presets.md).

The original iterates a route's `boxes` files in order and *processes* a frame when its index is
at least `skip_first` and it has both a boxes and a measurements file. A processed frame is a
keyframe when, against the previous processed frame of the route (kept or not; the first one
compares against False / 0): a hazard flag differs, |steer - prev| > 0.1, |speed - prev| > 1.0,
`control_brake` differs, or speed > 1 while `control_brake`. Besides, `keep_random` of the frames
are kept at random: the original draws from one global NumPy RNG (so its draws depend on route
order); here the draw is datacur's seeded hash of (seed, route, frame) (datacur.filters.hashing).

A processed frame the original cannot read (corrupt measurements, a missing key, a null value)
raises inside its per-route try, which drops the whole route: here `valid = false` or a null
speed, steer, control_brake or hazard flag on a processed frame drops the route (`unreadable_route`).
"""

from __future__ import annotations

from typing import Any

import polars as pl

from datacur.filters.base import Filter, FilterResult, Param
from datacur.filters.hashing import retention_mask

#: The original's `--keyframe-keys` default.
HAZARDS = ("light_hazard", "walker_hazard", "stop_sign_hazard")


def _columns(params: dict[str, Any]) -> list[str]:
    base = ["route", "frame", "valid", "boxes_path", "measurements_path", "speed", "control_brake"]
    return base + (["steer"] if params["use_steer"] else []) + list(params["hazards"])


def processed_expr(skip_first: int) -> pl.Expr:
    """The frames the original processes: a boxes and a measurements file, index >= skip_first."""
    return (
        pl.col("boxes_path").is_not_null()
        & pl.col("measurements_path").is_not_null()
        & (pl.col("frame") >= skip_first).fill_null(False)
    )


def _exceeds(value: str, threshold: float) -> pl.Expr:
    """|value - previous processed value| > threshold (the first compares with 0); NaN never exceeds,
    as in Python."""
    change = (pl.col(value) - pl.col(value).shift(1).over("route").fill_null(0.0)).abs()
    return (change > threshold) & ~change.is_nan()


def keyframe_mask(
    frame: pl.DataFrame,
    skip_first: int = 10,
    hazards: tuple[str, ...] | list[str] = HAZARDS,
    use_steer: bool = True,
    steer_threshold: float = 0.1,
    speed_threshold: float = 1.0,
    moving_speed: float = 1.0,
) -> pl.DataFrame:
    """Per input row (in input order): `processed`, `keyframe` (the deterministic rule; False where
    not processed) and `broken_route` (a processed frame of the route cannot be read)."""
    needed = ["speed", "control_brake", *(["steer"] if use_steer else []), *hazards]
    rows = frame.select(_columns({"use_steer": use_steer, "hazards": hazards})).with_row_index("_row")
    rows = rows.with_columns(processed_expr(skip_first).alias("processed"))
    unreadable = pl.col("processed") & (
        ~pl.col("valid").fill_null(False) | pl.any_horizontal([pl.col(c).is_null() for c in needed])
    )
    rows = rows.with_columns(unreadable.any().over("route").alias("broken_route"))
    brake = pl.col("control_brake")
    previous_brake = brake.shift(1).over("route").fill_null(False)
    conditions = [pl.col(h) != pl.col(h).shift(1).over("route").fill_null(False) for h in hazards]
    conditions += [_exceeds("steer", steer_threshold)] if use_steer else []
    conditions += [
        _exceeds("speed", speed_threshold),
        brake != previous_brake,
        (pl.col("speed") > moving_speed) & ~pl.col("speed").is_nan() & brake,
    ]
    decided = (
        rows.filter(pl.col("processed"))
        .sort("route", "frame")
        .select("_row", pl.any_horizontal(conditions).fill_null(False).alias("keyframe"))
    )
    return (
        rows.join(decided, on="_row", how="left")
        .sort("_row")
        .select("processed", pl.col("keyframe").fill_null(False), "broken_route")
    )


def _apply(frame: pl.DataFrame, params: dict[str, Any], seed: int) -> FilterResult:
    decided = keyframe_mask(
        frame,
        params["skip_first"],
        params["hazards"],
        params["use_steer"],
        params["steer_threshold"],
        params["speed_threshold"],
        params["moving_speed"],
    )
    drawn = retention_mask(frame["route"], frame["frame"], seed, params["keep_random"])
    decided = decided.with_columns(pl.Series("random", drawn, dtype=pl.Boolean))
    keyframe, processed = pl.col("keyframe"), pl.col("processed")
    keep = processed & ~pl.col("broken_route") & (keyframe | pl.col("random"))
    reason = (
        pl.when(pl.col("broken_route"))
        .then(pl.lit("unreadable_route"))
        .when(pl.col("_no_boxes"))
        .then(pl.lit("no_boxes"))
        .when(pl.col("_early"))
        .then(pl.lit("skip_window"))
        .when(~processed)
        .then(pl.lit("no_measurements"))
        .otherwise(pl.lit("not_keyframe"))
    )
    words = decided.with_columns(
        pl.Series("_no_boxes", frame["boxes_path"].is_null().to_numpy()),
        pl.Series("_early", (frame["frame"] < params["skip_first"]).fill_null(True).to_numpy()),
    ).select(
        keep.alias("keep"),
        reason.alias("reason"),
        pl.when(keyframe).then(pl.lit("keyframe")).otherwise(pl.lit("random")).alias("keep_reason"),
    )
    return FilterResult(keep=words["keep"], reason=words["reason"], keep_reason=words["keep_reason"])


FILTER = Filter(
    name="drivelm-keyframes",
    description="DriveLM-CARLA's keyframes: hazard, steer, speed or brake changes against the previous processed frame, plus keep_random.",
    apply=_apply,
    params=(
        Param("skip_first", "int", 10, "frames with a lower index are not processed", minimum=0),
        Param("hazards", "list[str]", HAZARDS, "boolean columns whose change makes a keyframe"),
        Param("use_steer", "bool", True, "a steering change makes a keyframe"),
        Param("steer_threshold", "float", 0.1, "|steer - previous| above this is a change", minimum=0.0),
        Param("speed_threshold", "float", 1.0, "m/s: |speed - previous| above this is a change", minimum=0.0),
        Param("moving_speed", "float", 1.0, "m/s: braking above this speed makes a keyframe", minimum=0.0),
        Param(
            "keep_random",
            "float",
            0.05,
            "probability of keeping any other processed frame",
            minimum=0.0,
            maximum=1.0,
        ),
    ),
    columns=_columns,
    subsampling=True,
)

__all__ = ["FILTER", "HAZARDS", "keyframe_mask", "processed_expr"]
