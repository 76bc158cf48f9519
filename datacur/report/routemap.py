"""The routes' x / y paths per town, thinned for a map: vectorised polars, a bounded number of points.

A route's path is thinned by distance driven, not by frame count: the frames of a route are binned
by their distance along the path (cumulative sum of the steps between frames) into bins of `step`
metres, and each bin keeps its first position. A car standing at a light for a minute is one point,
and the points a town keeps are at most its driven length / step. Each bin also records the share
of its frames the compared manifest keeps, so the map can colour the path kept / dropped.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import polars as pl

#: Points across a town's extent: finer than a map panel's pixels are not drawn anyway.
RESOLUTION = 300
#: The most points the whole map keeps; the step grows for all towns alike when more would be kept.
BUDGET = 12_000


@dataclass(frozen=True)
class TownPaths:
    """One town's thinned paths: per point its x, y, route index and kept share (NaN: not known)."""

    town: str
    routes: int
    frames: int
    x: npt.NDArray[np.float64]
    y: npt.NDArray[np.float64]
    route: npt.NDArray[np.int64]
    kept: npt.NDArray[np.float64]
    step: float


def _positions(frame: pl.DataFrame, kept: pl.Series | None) -> pl.DataFrame:
    """Valid frames with a finite position, in route / frame order, with their kept flag (null: none)."""
    keys = ["root", "route"] if "root" in frame.columns else ["route"]
    flags = (
        kept.cast(pl.Float64) if kept is not None else pl.Series("kept", [None] * frame.height, pl.Float64)
    )
    return (
        frame.select(
            *keys, pl.col("town").fill_null("(no town)"), "frame", "valid", "x", "y", flags.alias("kept")
        )
        .filter(pl.col("valid") & pl.col("x").is_finite() & pl.col("y").is_finite())
        .sort([*keys, "frame"])
        .with_columns(pl.struct(keys).rank("dense").cast(pl.Int64).alias("route_id"))
    )


def _distances(points: pl.DataFrame) -> pl.DataFrame:
    step = ((pl.col("x") - pl.col("x").shift(1)).pow(2) + (pl.col("y") - pl.col("y").shift(1)).pow(2)).sqrt()
    return points.with_columns(step.fill_null(0.0).cum_sum().over("route_id").alias("along"))


def town_paths(frame: pl.DataFrame, kept: pl.Series | None = None, budget: int = BUDGET) -> list[TownPaths]:
    """The thinned paths of every town with positions (towns in name order); [] without x / y columns."""
    if "x" not in frame.columns or "y" not in frame.columns:
        return []
    points = _distances(_positions(frame, kept))
    if points.height == 0:
        return []
    lengths = (
        points.group_by("town", "route_id")
        .agg(pl.col("along").max())
        .group_by("town")
        .agg(pl.col("along").sum())
    )
    towns = points.group_by("town").agg(
        pl.max_horizontal(pl.col("x").max() - pl.col("x").min(), pl.col("y").max() - pl.col("y").min()).alias(
            "span"
        ),
        pl.col("route_id").n_unique().alias("routes"),
        pl.len().alias("frames"),
    )
    towns = towns.join(lengths.rename({"along": "length"}), on="town")
    towns = towns.with_columns((pl.col("span").clip(lower_bound=1.0) / RESOLUTION).alias("step"))
    wanted = float(towns.select((pl.col("length") / pl.col("step")).sum()).item())
    if wanted > budget:
        towns = towns.with_columns(pl.col("step") * (wanted / budget))
    binned = (
        points.join(towns.select("town", "step"), on="town")
        .with_columns((pl.col("along") / pl.col("step")).floor().cast(pl.Int64).alias("bin"))
        .group_by("town", "route_id", "bin", maintain_order=True)
        .agg(pl.col("x").first(), pl.col("y").first(), pl.col("kept").mean())
    )
    # each route ends at its last position, whatever bin that fell in
    ends = points.group_by("town", "route_id", maintain_order=True).agg(
        pl.col("x").last(), pl.col("y").last(), pl.col("kept").last()
    )
    paths = pl.concat(
        [
            binned.drop("bin").with_columns(pl.lit(0).alias("order")),
            ends.with_columns(pl.lit(1).alias("order")),
        ],
        how="vertical_relaxed",
    ).sort("town", "route_id", "order", maintain_order=True)
    result = []
    for town in towns.sort("town").iter_rows(named=True):
        part = paths.filter(pl.col("town") == town["town"])
        result.append(
            TownPaths(
                town=town["town"],
                routes=town["routes"],
                frames=town["frames"],
                x=part["x"].to_numpy().astype(np.float64),
                y=part["y"].to_numpy().astype(np.float64),
                route=part["route_id"].to_numpy().astype(np.int64),
                kept=part["kept"].fill_null(np.nan).to_numpy().astype(np.float64),
                step=float(town["step"]),
            )
        )
    return result


def runs(paths: TownPaths, kept: bool | None) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """x, y of the polylines of one colour, NaN between polylines: the segment from a point to the
    next point of its route is kept when the point's kept share is at least 1/2 (`kept` None: every
    segment, for a map without kept flags)."""
    n = paths.x.size
    if n < 2:
        return np.empty(0), np.empty(0)
    chosen = paths.route[:-1] == paths.route[1:]
    if kept is not None:
        chosen &= (np.nan_to_num(paths.kept[:-1], nan=0.0) >= 0.5) == kept
    # a run of chosen segments i..j is drawn through points i..j+1, then a NaN breaks the line
    ends = chosen & ~np.append(chosen[1:], False)
    starts = np.flatnonzero(chosen)
    repeats = np.where(ends[starts], 3, 1)
    index = np.repeat(starts, repeats)
    offset = np.arange(index.size) - np.repeat(np.cumsum(repeats) - repeats, repeats)
    xs = paths.x[np.minimum(index + offset, n - 1)].copy()
    ys = paths.y[np.minimum(index + offset, n - 1)].copy()
    xs[offset == 2] = np.nan
    ys[offset == 2] = np.nan
    return xs, ys
