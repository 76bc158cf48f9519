"""`ManifestDataset`: a map-style dataset over a manifest's rows, small in memory under forked workers.

A DataLoader with workers forks the process; a dataset that keeps one Python object per row (a list
of path strings, of dicts) has every object's reference count written on access, so each worker
copies the pages it touches and memory grows with workers x rows (pytorch/pytorch#13246). This
dataset keeps only numpy buffers (numbers, offsets, UTF-8 bytes, small category tables) and builds
each item when it is asked for. bench/training_memory.py measures it.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt
import pyarrow as pa

from datacur.errors import ManifestError
from datacur.labels import SPEED_CLASSES, two_hot_parts
from datacur.manifest import disk_path, path_expr

if TYPE_CHECKING:
    import polars as pl

#: Label columns an item has by default (those the manifest has); `columns=` chooses others.
DEFAULT_LABELS = (
    "speed",
    "target_speed",
    "brake",
    "steer",
    "throttle",
    "checkpoints",
    "target_point",
    "target_point_next",
    "aim_wp",
    "command",
    "next_command",
    "junction",
    "vehicle_hazard",
    "light_hazard",
    "walker_hazard",
    "stop_sign_hazard",
    "speed_limit",
    "theta",
    "sample_weight",
)

#: Item key of the two-hot target-speed label (float32, one value per speed class; NaN if invalid).
SPEED_LABEL = "speed_label"


class _Numbers:
    """A scalar column: one numpy array (floats with NaN for null; ints and flags with nulls become float64)."""

    def __init__(self, series: pl.Series):
        import polars as pl

        if series.null_count() and not series.dtype.is_float():
            series = series.cast(pl.Float64)
        if series.dtype.is_float():
            series = series.fill_null(float("nan"))
        self.values = series.to_numpy()

    def get(self, row: int) -> Any:
        return self.values[row]


class _Points:
    """A point column ([x, y], e.g. target_point): an (n, 2) float32 array, NaN where null."""

    def __init__(self, series: pl.Series):
        x = series.arr.get(0).cast(float).fill_null(float("nan")).to_numpy()
        y = series.arr.get(1).cast(float).fill_null(float("nan")).to_numpy()
        self.values = np.stack([x, y], axis=1).astype(np.float32)

    def get(self, row: int) -> npt.NDArray[np.float32]:
        point: npt.NDArray[np.float32] = self.values[row]  # numpy types an integer index's result as Any
        return point


class _PointLists:
    """A list-of-points column (checkpoints): all points in one (m, 2) float32 array plus row offsets."""

    def __init__(self, series: pl.Series):
        lists = _combined(series.to_arrow())
        lengths = lists.value_lengths().fill_null(0).to_numpy(zero_copy_only=False)
        self.offsets = np.concatenate([[0], np.cumsum(lengths, dtype=np.int64)])
        points = lists.flatten()  # honours the array's slice offset and null lists
        if points.null_count:
            raise ManifestError(f"column {series.name} has a null point inside a list; re-index the dataset")
        values = points.flatten().to_numpy(zero_copy_only=False)
        self.values = values.astype(np.float32).reshape(-1, 2)

    def get(self, row: int) -> npt.NDArray[np.float32]:
        points: npt.NDArray[np.float32] = self.values[self.offsets[row] : self.offsets[row + 1]]
        return points


class _Strings:
    """A path column: UTF-8 bytes and offsets, decoded on access into the path to open (disk_path:
    a name that is not valid UTF-8 is stored with `\\xHH` escapes and returned with its own bytes)."""

    def __init__(self, series: pl.Series):
        array = _combined(series.to_arrow()).cast(pa.large_string())
        self.null = array.is_null().to_numpy(zero_copy_only=False)
        offsets = np.frombuffer(array.buffers()[1], dtype=np.int64)[
            array.offset : array.offset + len(array) + 1
        ]
        self.offsets = offsets - offsets[0]
        data = array.buffers()[2]
        start = int(offsets[0])
        self.data = (
            np.frombuffer(data, dtype=np.uint8)[start : start + int(self.offsets[-1])].copy()
            if data is not None
            else np.zeros(0, dtype=np.uint8)
        )

    def get(self, row: int) -> str | None:
        if self.null[row]:
            return None
        text: str = self.data[self.offsets[row] : self.offsets[row + 1]].tobytes().decode("utf-8")
        return disk_path(text)


class _Categories:
    """A string column whose values repeat (route, town, root): int32 codes and a small table of values."""

    def __init__(self, series: pl.Series, transform: Callable[[list[str]], list[str]] | None = None):
        import polars as pl

        values = series.drop_nulls().unique().sort().to_list()
        codes = series.cast(pl.String).cast(pl.Enum(values)).to_physical()  # position in `values`
        self.codes = codes.cast(pl.Int32).fill_null(len(values)).to_numpy()
        self.values: list[str | None] = [*(transform(values) if transform else values), None]

    def get(self, row: int) -> str | None:
        code: int = self.codes[row]
        return self.values[code]


def _combined(array: pa.Array | pa.ChunkedArray) -> pa.Array:
    return array.combine_chunks() if isinstance(array, pa.ChunkedArray) else array


#: What `_column` builds for one column: each has `get(row)`, the row's value.
_Column = _Numbers | _Points | _PointLists | _Strings | _Categories


def _column(series: pl.Series) -> _Column:
    import polars as pl

    dtype = series.dtype
    if series.name.endswith("_path") and dtype in (pl.String, pl.Utf8):
        return _Strings(series)
    if dtype in (pl.String, pl.Utf8, pl.Categorical):
        return _Categories(series)
    if isinstance(dtype, pl.Array) and dtype.size == 2 and dtype.inner.is_numeric():
        return _Points(series)
    if isinstance(dtype, pl.List) and isinstance(dtype.inner, pl.Array) and dtype.inner.size == 2:
        return _PointLists(series)
    if dtype.is_numeric() or dtype == pl.Boolean:
        return _Numbers(series)
    raise ManifestError(
        f"column {series.name} has type {dtype}; ManifestDataset reads numbers, flags, strings, "
        "[x, y] points and lists of points"
    )


class ManifestDataset:
    """A map-style dataset (`len(ds)`, `ds[i]`) over the rows of a manifest, in file order.

    manifest  a manifest path (validated, read once) or a polars DataFrame of manifest rows
    columns   the label and path columns an item has [default: the DEFAULT_LABELS the manifest has
              and every `*_path` column that is not entirely null]
    load_fn   `load_fn(item) -> item`, called on every item: add images, LiDAR, ...

    An item is a dict: `index` (the row), `route`, `frame`, every label column as a numpy value (points
    float32 of shape (2,), checkpoints float32 of shape (n, 2); null numbers are NaN), `speed_label`
    (the two-hot target-speed label over `classes`, float32; NaN when the label is invalid; present
    when the manifest has `target_speed` and `brake`) and every path column as an absolute path
    (None where the frame has no such file), made absolute by `datacur.manifest.path_expr` from the
    manifest's recorded dataset roots.
    """

    def __init__(
        self,
        manifest: str | os.PathLike[str] | pl.DataFrame,
        columns: Sequence[str] | None = None,
        load_fn: Callable[[dict[str, Any]], Any] | None = None,
        classes: Sequence[float] = SPEED_CLASSES,
    ):
        frame, metadata = _read(manifest, columns)
        names = frame.columns
        if columns is None:
            columns = [c for c in DEFAULT_LABELS if c in names]
            columns += [c for c in names if c.endswith("_path") and frame[c].null_count() < frame.height]
        else:
            columns = [c for c in dict.fromkeys(columns) if c not in ("route", "frame")]
            _require(names, columns, "ManifestDataset columns=")
        _require(names, ["route", "frame"], "ManifestDataset")
        paths = [c for c in columns if c.endswith("_path")]
        if paths:
            frame = frame.with_columns(path_expr(c, metadata or _roots_of(frame)) for c in paths)
        self.columns = tuple(columns)
        self.load_fn = load_fn
        self._length = frame.height
        self._route = _Categories(frame["route"])
        self._frame = _Numbers(frame["frame"])
        self._columns = {name: _column(frame[name]) for name in columns}
        self._classes = np.asarray(classes, dtype=np.float64)
        self._speed = None
        if "target_speed" in names and "brake" in names:
            lower, upper, lower_mass, upper_mass, invalid = two_hot_parts(
                frame["target_speed"], frame["brake"], classes
            )
            self._speed = (
                lower.astype(np.int16),
                upper.astype(np.int16),
                lower_mass.astype(np.float32),
                upper_mass.astype(np.float32),
                invalid,
            )

    def __len__(self) -> int:
        return self._length

    @property
    def nbytes(self) -> int:
        """Bytes of the numpy buffers the dataset holds (the per-row data; small tables not counted)."""
        arrays = [self._route.codes, self._frame.values, *(self._speed or ())]
        for column in self._columns.values():
            arrays += [value for value in vars(column).values() if isinstance(value, np.ndarray)]
        return sum(array.nbytes for array in arrays)

    def __getitem__(self, index: int) -> Any:
        row = _row(index, self._length)
        item: dict[str, Any] = {
            "index": row,
            "route": self._route.get(row),
            "frame": self._frame.get(row),
        }
        for name, column in self._columns.items():
            item[name] = column.get(row)
        if self._speed is not None:
            lower, upper, lower_mass, upper_mass, invalid = self._speed
            label = np.zeros(self._classes.size, dtype=np.float32)
            if invalid[row]:
                label[:] = np.nan
            else:
                label[lower[row]] += lower_mass[row]
                label[upper[row]] += upper_mass[row]
            item[SPEED_LABEL] = label
        return self.load_fn(item) if self.load_fn is not None else item


def _row(index: Any, length: int) -> int:
    try:
        row = int(index)
    except (TypeError, ValueError):
        raise TypeError(f"dataset indices must be integers, got {type(index).__name__}") from None
    if row != index:
        raise TypeError(f"dataset indices must be integers, got {index!r}")
    if row < 0:
        row += length
    if not 0 <= row < length:
        raise IndexError(f"index {index} out of range for a dataset of {length:,} rows")
    return row


def _require(names: Sequence[str], needed: Sequence[str], purpose: str) -> None:
    from datacur.manifest import require_columns

    require_columns(names, needed, purpose)


def _read(manifest: object, columns: Sequence[str] | None) -> tuple[pl.DataFrame, dict[str, Any] | None]:
    """(the rows, the metadata or None) of a path or a DataFrame; only the columns needed."""
    import polars as pl

    from datacur.manifest import read_manifest, read_metadata, scan_manifest

    if isinstance(manifest, pl.DataFrame):
        return manifest, None
    if not isinstance(manifest, str | os.PathLike):
        raise TypeError(f"manifest must be a path or a polars DataFrame, got {type(manifest).__name__}")
    metadata = read_metadata(manifest)
    present = scan_manifest(manifest).collect_schema().names()
    if columns is None:
        wanted = [c for c in present if c in DEFAULT_LABELS or c.endswith("_path")]
    else:
        _require(present, list(columns), "ManifestDataset columns=")
        wanted = list(columns)
    extra = [c for c in ("route", "frame", "root", "target_speed", "brake") if c in present]
    return read_manifest(manifest, columns=list(dict.fromkeys([*extra, *wanted]))), metadata


def _roots_of(frame: pl.DataFrame) -> dict[str, Any]:
    """The metadata `path_expr` needs, for a DataFrame given without its manifest: its `root` values."""
    if "root" not in frame.columns:
        raise ManifestError(
            "the path columns are relative to the dataset root, but the rows have no root column; "
            "keep the root column (datacur index writes it) or give the manifest's path"
        )
    return {"roots": frame["root"].drop_nulls().unique().sort().to_list()}
