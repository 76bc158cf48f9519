"""`label-change`: the paper's heuristic. Keep every frame whose labels differ from the previous
frame's; keep the rest with probability `keep_random` (a hash of seed, route and frame).

For frame t, the previous frame is the row with frame index t-1 of the same route (by index, not
row position; it may have been dropped by another filter). Frame t is a label change when
`|ts_t - ts_{t-1}| > speed_threshold` or `max_i |wrap180(angle_t[i] - angle_{t-1}[i])| > angle_threshold`,
in float64, strictly greater, with ts = 0.0 if brake else target_speed (when `brake_as_zero`) and
angle = degrees(atan2(y, x)) of the first `checkpoints` points of `checkpoints` (a shorter list is
padded with its last point). A frame without a valid predecessor, or with an unknown label (null
target speed or brake, no checkpoints) on either side, counts as a label change. Invalid frames are
never label changes and never kept. See docs/filters.md.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np
import numpy.typing as npt
import polars as pl
import pyarrow as pa

from datacur.errors import ManifestError
from datacur.filters.base import Filter, FilterResult, Param
from datacur.filters.hashing import retention_mask
from datacur.manifest import require_columns

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]
IntArray = npt.NDArray[np.int64]

#: The filter's parameters; their defaults are the paper's numbers, declared only here (the
#: `datacur filter` options and the report read them from this filter).
PARAMS = (
    Param(
        "speed_threshold", "float", 0.1, "m/s; a larger target-speed change is a label change", minimum=0.0
    ),
    Param("angle_threshold", "float", 0.5, "degrees; a larger checkpoint-angle change is one", minimum=0.0),
    Param("checkpoints", "int", 10, "path checkpoints compared (TF++ trains on 10)", minimum=1),
    Param("brake_as_zero", "bool", True, "the speed label is 0 while braking (a brake flip is a change)"),
    Param(
        "keep_random",
        "float",
        0.14,
        "probability of keeping a frame that is not a label change",
        minimum=0.0,
        maximum=1.0,
    ),
)
#: Each parameter's default, by name.
DEFAULTS: dict[str, Any] = {param.name: param.default for param in PARAMS}
#: The parameters of the label-change test itself (keep_random then decides among the other frames).
TEST_PARAMETERS = ("speed_threshold", "angle_threshold", "checkpoints", "brake_as_zero")


def label_test_parameters(given: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The label-change test's parameters: the non-null ones of `given` (e.g. a lineage step's
    recorded filter params) over the defaults."""
    given = given or {}
    return {name: DEFAULTS[name] if given.get(name) is None else given[name] for name in TEST_PARAMETERS}


def label_columns(brake_as_zero: bool = DEFAULTS["brake_as_zero"]) -> list[str]:
    """Columns the label-change test reads."""
    return ["route", "frame", "valid", "target_speed", *(["brake"] if brake_as_zero else []), "checkpoints"]


def predecessors(frame: pl.DataFrame) -> IntArray:
    """Row position of frame t-1 of the same route for every row; -1 where there is none.

    ManifestError on duplicate (route, frame) rows, for which "previous frame" is ambiguous.
    """
    same_route, step = _row_steps(frame)
    route = frame["route"]
    if (  # the usual manifest (as index writes it): each route's rows together, frames rising
        route.null_count() == 0
        and _distinct(route.filter(pl.Series(~same_route)))  # the route of each run of rows
        and bool((step[same_route] > 0).all())
    ):
        return np.where(same_route & (step == 1), np.arange(len(step), dtype=np.int64) - 1, -1)
    order = frame.select(pl.arg_sort_by(["route", "frame"])).to_series().to_numpy().astype(np.int64)
    same_route, step = _row_steps(frame.select(pl.col("route", "frame").gather(order)))
    duplicates = same_route & (step == 0)
    if duplicates.any():
        raise ManifestError(
            f"the manifest has {int(duplicates.sum())} duplicate (route, frame) rows; "
            "the label-change filter needs one row per frame (re-index the dataset)"
        )
    previous_row = np.concatenate([[-1], order[:-1]])
    result = np.empty(len(order), dtype=np.int64)
    result[order] = np.where(same_route & (step == 1), previous_row, -1)
    return result


def _distinct(values: pl.Series) -> bool:
    return values.n_unique() == len(values)


def _row_steps(frame: pl.DataFrame) -> tuple[BoolArray, IntArray]:
    """Per row, compared with the row before it: same route? and the frame number's step (-1 for
    the first row)."""
    number = pl.col("frame").cast(pl.Int64)
    steps = frame.select(
        same_route=(pl.col("route") == pl.col("route").shift(1)).fill_null(False),
        step=(number - number.shift(1)).fill_null(-1),
    )
    return steps["same_route"].to_numpy(), steps["step"].to_numpy()


def effective_speed_expr(brake_as_zero: bool = DEFAULTS["brake_as_zero"]) -> pl.Expr:
    """The speed label as a Float64 expression: 0.0 when braking (if `brake_as_zero`), else
    target_speed; null if unknown (a null target speed, or a null brake when `brake_as_zero`)."""
    speed = pl.col("target_speed").cast(pl.Float64)
    if brake_as_zero:
        brake = pl.col("brake")
        speed = pl.when(brake.is_null()).then(None).when(brake).then(pl.lit(0.0)).otherwise(speed)
    return speed.alias("effective_speed")


def effective_speed(frame: pl.DataFrame, brake_as_zero: bool = DEFAULTS["brake_as_zero"]) -> FloatArray:
    """The speed label as float64 per row (effective_speed_expr); NaN if unknown."""
    speed = frame.select(effective_speed_expr(brake_as_zero)).to_series()
    return speed.to_numpy().astype(np.float64, copy=False)


#: Rows per step of the angle computations: their temporaries stay a few MB (at 1M rows, whole-array
#: temporaries of 80 MB each made checkpoint_angles 2-10x slower, most of it page faults).
CHUNK_ROWS = 1 << 15


def checkpoint_angles(frame: pl.DataFrame, checkpoints: int = DEFAULTS["checkpoints"]) -> FloatArray:
    """(rows, checkpoints) float64 degrees(atan2(y, x)) of the first points, padded with the last
    point; NaN for a row without points (or for a null point or coordinate).

    Works on the Arrow buffers (offsets and the flat coordinates, float32 or float64 as stored,
    widened to float64 before the atan2) and gathers CHUNK_ROWS rows at a time.
    """
    rows = frame.height
    lists = _point_lists(frame["checkpoints"])
    if lists is None or rows == 0:
        return np.full((rows, checkpoints), np.nan)
    offsets = np.asarray(lists.offsets, dtype=np.int64)
    lengths = np.diff(offsets)
    if lists.null_count:
        lengths[~np.asarray(lists.is_valid())] = 0
    points = lists.values
    coordinates = points.values.to_numpy(zero_copy_only=False)
    if points.null_count:
        coordinates = coordinates.copy()
        starts = 2 * (points.offset + np.flatnonzero(~np.asarray(points.is_valid())))
        coordinates[starts] = coordinates[starts + 1] = np.nan
    if coordinates.size == 0:
        return np.full((rows, checkpoints), np.nan)
    angles = np.empty((rows, checkpoints))  # every row is written by its chunk below
    pairs = coordinates.reshape(-1, 2)[points.offset :]
    xs, ys = pairs[:, 0], pairs[:, 1]  # views: each gather below makes contiguous (rows, checkpoints)
    slots = np.arange(checkpoints)[None, :]

    def fill(start: int) -> None:
        stop = min(start + CHUNK_ROWS, rows)
        length = lengths[start:stop, None]
        index = offsets[start:stop, None] + np.minimum(slots, length - 1)
        empty = length[:, 0] <= 0
        index[empty] = 0
        chunk = angles[start:stop]
        # float32 coordinates are widened (exactly) inside the ufunc, no float64 copies of them
        np.arctan2(ys[index], xs[index], out=chunk, dtype=np.float64)
        np.degrees(chunk, out=chunk)
        chunk[empty] = np.nan

    _each_chunk(fill, rows)
    return angles


def _each_chunk(work: Callable[[int], None], rows: int) -> None:
    """`work(start)` for each chunk of CHUNK_ROWS rows, in two threads when there are several
    chunks: numpy releases the GIL in the gathers and ufuncs, so the chunks run side by side."""
    starts = range(0, rows, CHUNK_ROWS)
    if len(starts) < 4:
        for start in starts:
            work(start)
        return
    with ThreadPoolExecutor(2) as pool:
        for _ in pool.map(work, starts):
            pass


def _point_lists(column: pl.Series) -> pa.ListArray | pa.LargeListArray | None:
    """The checkpoints as one Arrow list array of [x, y] points (float32 or float64), None for an
    all-null column; ManifestError for a column that is not a list of [x, y] points."""
    if column.dtype == pl.Null:
        return None
    try:
        if column.dtype not in (pl.List(pl.Array(pl.Float32, 2)), pl.List(pl.Array(pl.Float64, 2))):
            column = column.cast(pl.List(pl.Array(pl.Float64, 2)))
    except pl.exceptions.PolarsError:
        raise ManifestError(
            f"column 'checkpoints' has type {column.dtype} (or points that are not [x, y]); "
            "expected a list of [x, y] points"
        ) from None
    lists = column.to_arrow()
    if isinstance(lists, pa.ChunkedArray):
        lists = lists.combine_chunks()
    return lists


def max_turn(angles: FloatArray, before: IntArray) -> FloatArray:
    """Per row, max_i |wrap180(angles[row, i] - angles[before[row], i])|, CHUNK_ROWS rows at a time
    (NaN where either side is NaN), for angles in [-180, 180] degrees (checkpoint_angles)."""
    turn = np.empty(len(angles))

    def fill(start: int) -> None:
        stop = min(start + CHUNK_ROWS, len(angles))
        change = angles[before[start:stop]]
        np.subtract(angles[start:stop], change, out=change)
        np.abs(change, out=change)
        # for d in [-360, 360] (angles are atan2 degrees, in [-180, 180]), |wrap180(d)| equals
        # min(|d|, 360 - |d|) bit for bit: wrap180 adds or subtracts 360 once, and 360 - |d| rounds
        # as |d - 360| or |d + 360| does; NaN stays NaN
        np.minimum(change, 360.0 - change, out=change)
        np.max(change, axis=1, out=turn[start:stop])

    _each_chunk(fill, len(angles))
    return turn


def wrap180(degrees: FloatArray) -> FloatArray:
    """Map angle differences in [-540, 540) into [-180, 180), exactly (one add or subtract of 360)."""
    return np.where(degrees >= 180.0, degrees - 360.0, np.where(degrees < -180.0, degrees + 360.0, degrees))


def label_change_mask(
    frame: pl.DataFrame,
    speed_threshold: float = DEFAULTS["speed_threshold"],
    angle_threshold: float = DEFAULTS["angle_threshold"],
    checkpoints: int = DEFAULTS["checkpoints"],
    brake_as_zero: bool = DEFAULTS["brake_as_zero"],
) -> pl.Series:
    """Bool per row, aligned with `frame` whatever its order: is the frame a label change?"""
    require_columns(frame.columns, label_columns(brake_as_zero), "the label-change filter")
    return pl.Series(
        "label_change", _label_change(frame, speed_threshold, angle_threshold, checkpoints, brake_as_zero)
    )


def _label_change(
    frame: pl.DataFrame,
    speed_threshold: float,
    angle_threshold: float,
    checkpoints: int,
    brake_as_zero: bool,
    previous: IntArray | None = None,
) -> BoolArray:
    if frame.height == 0:
        return np.zeros(0, dtype=bool)
    valid: BoolArray = frame["valid"].fill_null(False).to_numpy().astype(np.bool_)
    previous = predecessors(frame) if previous is None else previous
    has_previous = previous >= 0
    has_previous[has_previous] = valid[previous[has_previous]]
    before = np.where(has_previous, previous, 0)

    speed = effective_speed(frame, brake_as_zero)
    # NaN (unknown) compares false, so `not <=` counts an unknown label as a change.
    speed_change = ~(np.abs(speed - speed[before]) <= speed_threshold)
    angles = checkpoint_angles(frame, checkpoints)
    turn = max_turn(angles, before)
    angle_change = ~(turn <= angle_threshold)
    change: BoolArray = valid & (~has_previous | speed_change | angle_change)
    return change


#: The share of valid frames (after each route's first) without their frame t-1 in the manifest
#: above which the filter warns: an indexed manifest has a row for every frame seen on disk, so
#: its gaps are rare; a filtered or subsampled one lacks most predecessors, and label-change then
#: keeps nearly every frame as a change (docs/filters.md).
GAP_WARNING_SHARE = 0.05


def gap_warning(frame: pl.DataFrame, previous: IntArray, valid: BoolArray) -> str | None:
    """The filter's warning when more than GAP_WARNING_SHARE of the valid frames that are not their
    route's first have no row for frame t-1 of their route (`previous`: predecessors(frame)), else None."""
    gaps = valid & (previous < 0)  # with each route's first frame
    if int(gaps.sum()) <= GAP_WARNING_SHARE * int(valid.sum()):  # the usual case: no closer look needed
        return None
    first = frame.select(pl.col("frame") == pl.col("frame").min().over("route")).to_series()
    later = valid & ~first.fill_null(False).to_numpy()
    missing, frames = int((gaps & later).sum()), int(later.sum())
    if not frames or missing <= GAP_WARNING_SHARE * frames:
        return None
    return (
        f"{missing:,} of {frames:,} valid frames ({missing / frames:.0%}) have no frame t-1 in the "
        "manifest, and each counts as a label change; a manifest that was filtered or subsampled "
        "has such gaps: run label-change on the indexed manifest"
    )


def _apply(frame: pl.DataFrame, params: dict[str, Any], seed: int) -> FilterResult:
    previous = predecessors(frame) if frame.height else np.zeros(0, dtype=np.int64)
    change = _label_change(
        frame,
        params["speed_threshold"],
        params["angle_threshold"],
        params["checkpoints"],
        params["brake_as_zero"],
        previous,
    )
    valid = frame["valid"].fill_null(False).to_numpy().astype(bool)
    drawn = retention_mask(frame["route"], frame["frame"], seed, params["keep_random"])
    change_s = pl.lit(pl.Series(change))
    keep = pl.Series(change | (valid & drawn))
    return FilterResult(
        keep=keep,
        reason=pl.when(pl.col("valid").fill_null(False))
        .then(pl.lit("redundant"))
        .otherwise(pl.lit("invalid")),
        keep_reason=pl.when(change_s).then(pl.lit("label_change")).when(pl.lit(keep)).then(pl.lit("random")),
        warning=gap_warning(frame, previous, valid),
    )


FILTER = Filter(
    name="label-change",
    description="The paper's heuristic: keep label changes, and keep_random of the other frames.",
    apply=_apply,
    params=PARAMS,
    columns=lambda params: label_columns(params["brake_as_zero"]),
    subsampling=True,
)
