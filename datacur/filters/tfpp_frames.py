"""`tfpp-frames`: the frames TF++'s Leaderboard 2.0 loader trains on, quirk included.

Per route the loader counts the files in `lidar/` (n) and trains on the frame indices
`range(skip_first, last_frame)` with `last_frame = n - (seq_len - 1) - (pred_len if use_wp_gru else 0)`,
every `train_sampling_rate`-th index. The indices come from the *count* of LiDAR files, not their
names: a route with a gap in its LiDAR indices trains on a range that includes the missing frame
and leaves out as many frames at the end. This filter reproduces that: a kept row of such a route
gets keep_reason `lidar_gap`, one without a LiDAR file `missing_lidar` (the loader would fail to
open it), one whose measurements datacur could not read `invalid` (the loader reads them at
training time); `lidar_gap_routes` lists the routes. docs/presets.md.
"""

from __future__ import annotations

from typing import Any

import polars as pl

from datacur.filters.base import Filter, FilterResult, Param

_NONE = pl.lit(None, dtype=pl.String)


def lidar_count() -> pl.Expr:
    """n: the route's frames with a LiDAR file (the loader's `len(os.listdir(lidar_dir))`)."""
    return pl.col("lidar_path").is_not_null().sum().over("route")


def has_lidar_gap() -> pl.Expr:
    """True on every row of a route whose LiDAR frame indices are not exactly 0 .. n-1."""
    lidar_frames = pl.when(pl.col("lidar_path").is_not_null()).then(pl.col("frame").cast(pl.Int64))
    return (lidar_frames.max().over("route") >= lidar_count()).fill_null(False)


def last_frame(seq_len: int, pred_len: int, use_wp_gru: bool) -> pl.Expr:
    """The loader's (exclusive) end of the frame range of the row's route."""
    return lidar_count() - (seq_len - 1) - (pred_len if use_wp_gru else 0)


def tfpp_frame_reason(
    skip_first: int, seq_len: int, pred_len: int, use_wp_gru: bool, train_sampling_rate: int
) -> pl.Expr:
    """Per-row expression: the word that drops the row, null when the loader trains on it."""
    frame = pl.col("frame").cast(pl.Int64)
    return (
        pl.when(lidar_count() == 0)
        .then(pl.lit("no_lidar"))
        .when(frame.is_null() | (frame < skip_first))
        .then(pl.lit("skip_window"))
        .when(frame >= last_frame(seq_len, pred_len, use_wp_gru))
        .then(pl.lit("past_last_frame"))
        .when(frame % train_sampling_rate != 0)
        .then(pl.lit("sampling_rate"))
        .otherwise(_NONE)
    )


def tfpp_keep_reason() -> pl.Expr:
    """The keep word of a kept row the loader would feed wrongly or from a shifted range."""
    return (
        pl.when(pl.col("lidar_path").is_null())
        .then(pl.lit("missing_lidar"))
        .when(~pl.col("valid").fill_null(False))
        .then(pl.lit("invalid"))
        .when(has_lidar_gap())
        .then(pl.lit("lidar_gap"))
        .otherwise(_NONE)
    )


def lidar_gap_routes(frame: pl.DataFrame) -> pl.DataFrame:
    """The routes whose LiDAR frame indices have gaps, so the loader's range is shifted: `route`,
    `lidar_files` (n), `last_lidar_frame` and `missing_lidar_frames` (the indices below the last
    LiDAR frame without a LiDAR file), in route order. Needs `route`, `frame`, `lidar_path`."""
    lidar = frame.lazy().filter(pl.col("lidar_path").is_not_null())
    per_route = lidar.group_by("route").agg(
        pl.len().alias("lidar_files"),
        pl.col("frame").cast(pl.Int64).max().alias("last_lidar_frame"),
        pl.col("frame").cast(pl.Int64).alias("_frames"),
    )
    gaps = per_route.filter(pl.col("last_lidar_frame") >= pl.col("lidar_files"))
    missing = pl.int_ranges(0, pl.col("last_lidar_frame") + 1).list.set_difference(pl.col("_frames"))
    return (
        gaps.with_columns(missing.list.sort().alias("missing_lidar_frames"))
        .drop("_frames")
        .with_columns(pl.col("lidar_files").cast(pl.Int64))
        .sort("route")
        .collect()
    )


def _apply(frame: pl.DataFrame, params: dict[str, Any], seed: int) -> FilterResult:
    reason = tfpp_frame_reason(
        params["skip_first"],
        params["seq_len"],
        params["pred_len"],
        params["use_wp_gru"],
        params["train_sampling_rate"],
    )
    return FilterResult(keep=reason.is_null(), reason=reason, keep_reason=tfpp_keep_reason())


FILTER = Filter(
    name="tfpp-frames",
    description="TF++'s loader: frames skip_first .. from the count of LiDAR files (gaps shift the range).",
    apply=_apply,
    params=(
        Param("skip_first", "int", 10, "first frame index trained on", minimum=0),
        Param("seq_len", "int", 1, "input time steps (the last seq_len - 1 frames are dropped)", minimum=1),
        Param(
            "pred_len", "int", 8, "waypoints predicted (frames dropped at the end with use_wp_gru)", minimum=0
        ),
        Param("use_wp_gru", "bool", False, "the waypoint head: drop the last pred_len frames too"),
        Param("train_sampling_rate", "int", 1, "keep frame indices divisible by this", minimum=1),
    ),
    columns=("route", "frame", "valid", "lidar_path"),
)
