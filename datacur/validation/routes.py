"""The per-route checks of `datacur validate`, on the manifest's rows (vectorised polars, per route).

The manifest has a row for every frame index seen in any sensor folder of a route, and a `*_path`
column per folder (null where the folder lacks the frame). The first path column is the frame's
measurements (`measurements_path` for PDM-Lite, `anno_path` for Bench2Drive); a sensor column
counts for a route when the route has at least one such file (a dataset recorded without a
sensor has no problem with it).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import polars as pl

from datacur.validation import PROBLEM_COLUMNS

#: The problem table's column types.
PROBLEM_SCHEMA = {
    "kind": pl.String,
    "route": pl.String,
    "frame": pl.Int64,
    "file": pl.String,
    "message": pl.String,
}
assert tuple(PROBLEM_SCHEMA) == PROBLEM_COLUMNS


def empty_problems() -> pl.DataFrame:
    return pl.DataFrame(schema=PROBLEM_SCHEMA)


def problems_frame(rows: Sequence[tuple[Any, ...]]) -> pl.DataFrame:
    """A problem table from (kind, route, frame, file, message) tuples."""
    return pl.DataFrame(list(rows), schema=PROBLEM_SCHEMA, orient="row")


def _folder(column: str) -> str:
    return column.removesuffix("_path")


def _problems(frame: pl.DataFrame, kind: str, message: pl.Expr, file: pl.Expr | None = None) -> pl.DataFrame:
    return frame.select(
        pl.lit(kind).alias("kind"),
        pl.col("route"),
        pl.col("frame").cast(pl.Int64),
        (file if file is not None else pl.lit(None, pl.String)).alias("file"),
        message.alias("message"),
    )


def sensor_problems(frame: pl.DataFrame, path_columns: Sequence[str]) -> pl.DataFrame:
    """Frames with measurements that lack a sensor file their route has elsewhere (missing_sensor),
    frames with sensor files but no measurements (missing_measurements), and, per route and sensor
    folder, a frame count that differs from the measurements' (frame_count_mismatch)."""
    if not path_columns:
        return empty_problems()
    primary, sensors = path_columns[0], list(path_columns[1:])
    has = {column: pl.col(column).is_not_null() for column in path_columns}
    found: list[pl.DataFrame] = []
    for sensor in sensors:
        message = pl.format(
            f"no {_folder(sensor)} file ({_folder(sensor)} has {{}} of the route's {{}} frames)",
            pl.col(sensor).count().over("route"),
            pl.len().over("route"),
        )
        lacking = frame.with_columns(
            message.alias("_message"), has[sensor].any().over("route").alias("_used")
        ).filter(has[primary] & ~has[sensor] & pl.col("_used"))
        found.append(_problems(lacking, "missing_sensor", pl.col("_message")))
    if sensors:
        seen = pl.concat_str(
            [pl.when(has[sensor]).then(pl.lit(_folder(sensor))) for sensor in sensors],
            separator=", ",
            ignore_nulls=True,
        )
        orphans = frame.filter(~has[primary] & pl.any_horizontal(has[sensor] for sensor in sensors))
        found.append(
            _problems(
                orphans,
                "missing_measurements",
                pl.format(f"no {_folder(primary)} file (frame seen in {{}})", seen.fill_null("")),
            )
        )
    counts = (
        frame.group_by("route", maintain_order=True)
        .agg(pl.col(column).count() for column in path_columns)
        .unpivot(index=["route", primary], on=sensors, variable_name="sensor", value_name="count")
        .filter((pl.col("count") > 0) & (pl.col("count") != pl.col(primary)))
    )
    found.append(
        counts.select(
            pl.lit("frame_count_mismatch").alias("kind"),
            pl.col("route"),
            pl.lit(None, pl.Int64).alias("frame"),
            pl.lit(None, pl.String).alias("file"),
            pl.format(
                f"{{}} has {{}} frames, {_folder(primary)} {{}}",
                pl.col("sensor").str.strip_suffix("_path"),
                pl.col("count"),
                pl.col(primary),
            ).alias("message"),
        )
    )
    return pl.concat([empty_problems(), *found], how="vertical_relaxed")


def gap_problems(frame: pl.DataFrame) -> pl.DataFrame:
    """Runs of frame indices missing from every folder of a route (from 0, the first frame index of
    the scanners' layouts, to the route's last frame): one row per run, `frame` its first index."""
    indices = (
        frame.select("route", pl.col("frame").cast(pl.Int64)).drop_nulls().unique().sort("route", "frame")
    )
    previous = pl.col("frame").shift(1, fill_value=-1).over("route")
    gaps = indices.with_columns(first=previous + 1, last=pl.col("frame") - 1).filter(
        pl.col("last") >= pl.col("first")
    )
    count = pl.col("last") - pl.col("first") + 1
    message = (
        pl.when(count == 1)
        .then(pl.format("frame {} missing from every folder", pl.col("first")))
        .otherwise(pl.format("frames {}-{} missing from every folder ({} frames)", "first", "last", count))
    )
    return gaps.select(
        pl.lit("frame_gap").alias("kind"),
        pl.col("route"),
        pl.col("first").alias("frame"),
        pl.lit(None, pl.String).alias("file"),
        message.alias("message"),
    )


def invalid_frame_problems(frame: pl.DataFrame, file: pl.Expr | None) -> pl.DataFrame:
    """Rows the index marked invalid (`valid` false), with the manifest's `error` as the message."""
    if "valid" not in frame.columns:
        return empty_problems()
    invalid = frame.filter(~pl.col("valid").fill_null(True))
    error = pl.col("error") if "error" in frame.columns else pl.lit(None, pl.String)
    return _problems(invalid, "invalid_frame", error.fill_null("invalid frame"), file)


def route_error_problems(routes: Sequence[dict[str, Any]]) -> pl.DataFrame:
    """Routes whose entry in the metadata's `routes` table has an `error`."""
    return problems_frame(
        [
            ("route_error", info.get("route"), None, None, str(info["error"]))
            for info in routes
            if isinstance(info, dict) and info.get("error")
        ]
    )
