"""The column profile of a manifest's label columns: missing and invalid shares, range, histogram, and
the correlation of the main labels. Vectorised polars / numpy over the valid frames; every result is
small (one row per column, a few bins each), whatever the frame count.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import polars as pl

#: CARLA's RoadOption values (VOID = -1, LEFT = 1 ... CHANGELANERIGHT = 6): a command outside is invalid.
ROAD_OPTIONS = (-1, 1, 2, 3, 4, 5, 6)


@dataclass(frozen=True)
class ColumnRule:
    """A profiled column: its kind (number / flag / category / count) and what makes a value invalid."""

    name: str
    kind: str
    rule: str
    low: float | None = None
    high: float | None = None


#: The label columns profiled, in this order, when the manifest has them. Numbers are invalid when
#: not finite or outside [low, high]; flags cannot be invalid; categories outside ROAD_OPTIONS are;
#: `checkpoints` is profiled by its point count, invalid when a frame has none.
RULES = (
    ColumnRule("speed", "number", "finite, ≥ 0 (m/s)", low=0.0),
    ColumnRule("target_speed", "number", "finite, ≥ 0 (m/s)", low=0.0),
    ColumnRule("brake", "flag", "true / false"),
    ColumnRule("steer", "number", "finite, in [-1, 1]", low=-1.0, high=1.0),
    ColumnRule("throttle", "number", "finite, in [0, 1]", low=0.0, high=1.0),
    ColumnRule("speed_limit", "number", "finite, ≥ 0 (m/s)", low=0.0),
    ColumnRule("checkpoints", "count", "at least 1 point", low=1.0),
    ColumnRule("command", "category", "a RoadOption (-1, 1-6)"),
    ColumnRule("next_command", "category", "a RoadOption (-1, 1-6)"),
    ColumnRule("junction", "flag", "true / false"),
    ColumnRule("vehicle_hazard", "flag", "true / false"),
    ColumnRule("light_hazard", "flag", "true / false"),
    ColumnRule("walker_hazard", "flag", "true / false"),
    ColumnRule("stop_sign_hazard", "flag", "true / false"),
    ColumnRule("stop_sign_close", "flag", "true / false"),
    ColumnRule("walker_close", "flag", "true / false"),
    ColumnRule("changed_route", "flag", "true / false"),
    ColumnRule("theta", "number", "finite (rad)"),
    ColumnRule("angle", "number", "finite"),
    ColumnRule("x", "number", "finite (m)"),
    ColumnRule("y", "number", "finite (m)"),
)

#: The labels whose pairwise correlation the report shows (those the manifest has).
CORRELATED = (
    "speed",
    "target_speed",
    "brake",
    "throttle",
    "steer",
    "junction",
    "vehicle_hazard",
    "light_hazard",
    "walker_hazard",
    "stop_sign_hazard",
)

#: Bins of a number's histogram.
BINS = 24


@dataclass(frozen=True)
class ColumnProfile:
    """One column: frames looked at, missing (null) and invalid values, range, mean, histogram.

    For a flag, `mean` is the share of true values and `histogram` is (false, true); for a category,
    `categories` names the histogram's bars; for a number, the bins span [low, high].
    """

    name: str
    kind: str
    rule: str
    frames: int
    missing: int
    invalid: int
    low: float | None
    high: float | None
    mean: float | None
    histogram: tuple[int, ...]
    categories: tuple[str, ...] = ()

    @property
    def missing_share(self) -> float:
        return self.missing / self.frames if self.frames else 0.0

    @property
    def invalid_share(self) -> float:
        return self.invalid / self.frames if self.frames else 0.0


def _values(frame: pl.DataFrame, rule: ColumnRule) -> pl.Series:
    column = frame[rule.name]
    if rule.kind == "count":
        return column.list.len().cast(pl.Float64)
    if rule.kind == "flag":
        return column.cast(pl.Boolean)
    return column.cast(pl.Float64)


def _profile(values: pl.Series, rule: ColumnRule) -> ColumnProfile:
    frames, missing = values.len(), values.null_count()
    if rule.kind == "flag":
        true = int(values.sum() or 0)
        present = frames - missing
        return ColumnProfile(
            rule.name, rule.kind, rule.rule, frames, missing, 0, None, None,
            true / present if present else None, (present - true, true), ("false", "true"),
        )  # fmt: skip
    array: npt.NDArray[np.float64] = values.drop_nulls().to_numpy().astype(np.float64)
    good = np.isfinite(array)
    if rule.kind == "category":
        good &= np.isin(array, ROAD_OPTIONS)
    if rule.low is not None:
        good &= array >= rule.low
    if rule.high is not None:
        good &= array <= rule.high
    finite = array[np.isfinite(array)]
    low = float(finite.min()) if finite.size else None
    high = float(finite.max()) if finite.size else None
    mean = float(finite.mean()) if finite.size else None
    categories: tuple[str, ...] = ()
    if rule.kind == "category":
        seen, counts = np.unique(finite, return_counts=True)
        histogram = tuple(int(c) for c in counts)
        categories = tuple(f"{v:g}" for v in seen)
    elif finite.size and rule.kind == "count" and (high or 0.0) - (low or 0.0) < 2 * BINS:
        # whole numbers: one bar per count from the lowest to the highest
        counts = np.bincount((finite - (low or 0.0)).astype(np.int64))
        histogram = tuple(int(c) for c in counts)
    elif finite.size:
        top = high if high is not None and low is not None and high > low else (low or 0.0) + 1.0
        counts, _ = np.histogram(finite, bins=BINS, range=(low or 0.0, top))
        histogram = tuple(int(c) for c in counts)
    else:
        histogram = ()
    return ColumnProfile(
        rule.name, rule.kind, rule.rule, frames, missing, int((~good).sum()), low, high, mean, histogram, categories
    )  # fmt: skip


def column_profiles(frame: pl.DataFrame) -> list[ColumnProfile]:
    """The profile of each RULES column the frame has, over its valid frames."""
    valid = frame.filter(pl.col("valid"))
    return [_profile(_values(valid, rule), rule) for rule in RULES if rule.name in valid.columns]


def correlations(frame: pl.DataFrame) -> tuple[list[str], npt.NDArray[np.float64], int]:
    """Pearson correlations of the CORRELATED columns the frame has (flags as 0 / 1) over the valid
    frames where all of them are known and finite: (names, matrix, frames used). A constant column's
    correlations are NaN."""
    names = [name for name in CORRELATED if name in frame.columns]
    rows = (
        frame.filter(pl.col("valid"))
        .select(pl.col(name).cast(pl.Float64) for name in names)
        .filter(pl.all_horizontal(pl.all().is_finite()))
        .drop_nulls()
    )
    if len(names) < 2 or rows.height < 2:
        return names, np.full((len(names), len(names)), np.nan), rows.height
    data = rows.to_numpy()
    centred = data - data.mean(axis=0)
    spread = np.sqrt((centred**2).sum(axis=0))
    with np.errstate(divide="ignore", invalid="ignore"):
        matrix = (centred.T @ centred) / np.outer(spread, spread)
    matrix[:, spread == 0] = np.nan
    matrix[spread == 0, :] = np.nan
    return names, np.asarray(matrix, dtype=np.float64), rows.height
