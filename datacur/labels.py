"""Target-speed labels as TransFuser++ builds them: two-hot soft labels and hard class indices.

Rules (docs/weights.md, from the curation rules): speed classes c_0 < ... < c_{K-1} in m/s.

- Two-hot: `brake` puts all mass on class 0; `target_speed >= c_{K-1}` all on the last class;
  otherwise u is the first class with c_u > v, l = u - 1, and the mass is split linearly between
  c_l and c_u. A speed at or below c_0 puts all mass on class 0.
- Hard class (TF++'s balancing rule): `brake` -> 0; otherwise the first class among 1..K-1 with
  c >= v - 0.001, clamped to K-1. Read literally, a frame that is not braking never lands in class 0:
  0 <= v <= c_1 + 0.001 (up to float rounding) maps to class 1, even v = 0.
- Invalid label: `brake` unknown, or not braking with a target speed that is missing (null / NaN)
  or negative. Two-hot rows of invalid labels are NaN, their hard class is -1; nothing raises.
  The brake rule comes first, so a braking frame has a label whatever its target speed says.

All functions are vectorised over numpy arrays, polars Series or sequences.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt
import polars as pl

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]
IntArray = npt.NDArray[np.int64]
IndexArray = npt.NDArray[np.intp]  # class indices as numpy's searchsorted returns them
#: Speed classes as a caller gives them: numbers, or the float64 array `validate_classes` returns.
Classes = Sequence[float] | FloatArray

#: TF++'s target-speed classes in m/s (the paper prints 13.89 and 17.78).
SPEED_CLASSES: tuple[float, ...] = (0.0, 4.0, 8.0, 10.0, 13.88888888, 16.0, 17.77777777, 20.0)

#: The tolerance of TF++'s hard-class rule: a speed up to this much above a class still maps to it.
HARD_CLASS_TOLERANCE = 0.001

#: Hard class of a frame whose label is invalid.
INVALID_CLASS = -1


def validate_classes(classes: Classes) -> FloatArray:
    """The classes as a float64 array; ValueError unless there are >= 2, finite, strictly increasing."""
    try:
        array = np.asarray(classes, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"speed classes must be numbers, got {classes!r}") from None
    if array.ndim != 1 or array.size < 2:
        raise ValueError(f"need at least 2 speed classes, got {array.size}")
    if not np.all(np.isfinite(array)):
        raise ValueError("speed classes must be finite numbers")
    if not np.all(np.diff(array) > 0):
        raise ValueError(f"speed classes must be strictly increasing, got {array.tolist()}")
    return array


def parse_speed_classes(text: str) -> tuple[float, ...]:
    """Comma-separated speed classes (`"0, 5,10,15,25"`), checked as `validate_classes` does; ValueError."""
    try:
        numbers = [float(part) for part in text.split(",")]
    except ValueError:
        raise ValueError(f"speed classes must be numbers, got {text!r}") from None
    return tuple(validate_classes(numbers).tolist())


def _as_speed(values: Any) -> FloatArray:
    """float64 array, NaN where a value is missing."""
    if isinstance(values, pl.Series):
        return values.cast(pl.Float64).fill_null(np.nan).to_numpy()
    array = np.asarray(values)
    if array.dtype == object:
        array = np.array([np.nan if value is None else value for value in array.ravel()], dtype=np.float64)
    return np.atleast_1d(array.astype(np.float64, copy=False))


def _as_brake(values: Any) -> tuple[BoolArray, BoolArray]:
    """(brake as bool array, mask of missing values)."""
    if isinstance(values, pl.Series):
        values = values.cast(pl.Boolean)
        return values.fill_null(False).to_numpy(), values.is_null().to_numpy()
    array = np.atleast_1d(np.asarray(values))
    if array.dtype == bool:
        return array, np.zeros(array.shape, dtype=bool)
    if array.dtype == object:
        missing = np.array([value is None or value != value for value in array], dtype=bool)  # None or NaN
        return np.array([bool(value) for value in array], dtype=bool) & ~missing, missing
    array = array.astype(np.float64)
    missing = np.isnan(array)
    return (array != 0) & ~missing, missing


def _inputs(target_speed: Any, brake: Any) -> tuple[FloatArray, BoolArray, dict[str, BoolArray]]:
    """(target speed, brake, problems) with the problems as in `label_problems`."""
    speed = _as_speed(target_speed)
    braking, brake_missing = _as_brake(brake)
    if speed.shape != braking.shape:
        raise ValueError(f"target_speed has {speed.size} values but brake has {braking.size}")
    moving = ~braking & ~brake_missing
    missing_speed = moving & np.isnan(speed)
    problems = {
        "missing_brake": brake_missing,
        "missing_target_speed": missing_speed,
        "negative_target_speed": moving & ~missing_speed & (speed < 0),
    }
    return speed, braking, problems


def any_label_problem(problems: dict[str, BoolArray]) -> BoolArray:
    """True where any of `label_problems`' masks is: the frame has no valid speed label."""
    return problems["missing_brake"] | problems["missing_target_speed"] | problems["negative_target_speed"]


def label_problems(target_speed: Any, brake: Any) -> dict[str, BoolArray]:
    """Boolean masks of why a label is invalid: `missing_brake`, `missing_target_speed`,
    `negative_target_speed` (mutually exclusive)."""
    return _inputs(target_speed, brake)[2]


def invalid_label_mask(target_speed: Any, brake: Any) -> BoolArray:
    """True where a frame has no valid speed label (see the module docstring)."""
    return any_label_problem(_inputs(target_speed, brake)[2])


def two_hot_parts(
    target_speed: Any, brake: Any, classes: Classes = SPEED_CLASSES
) -> tuple[IndexArray, IndexArray, FloatArray, FloatArray, BoolArray]:
    """Sparse two-hot labels: (lower class, upper class, lower mass, upper mass, invalid mask).

    The mass of a row is split between its two classes; invalid rows have class 0 and mass 0. This is
    what `two_hot_encode` expands and what `two_hot_histogram` sums without building an (n, K) matrix.
    """
    array = validate_classes(classes)
    speed, braking, problems = _inputs(target_speed, brake)
    invalid = any_label_problem(problems)
    last = array.size - 1
    value = np.nan_to_num(speed, nan=0.0)
    upper = np.clip(np.searchsorted(array, value, side="right"), 1, last)  # first class with c_u > v
    lower = upper - 1
    upper_mass = (value - array[lower]) / (array[upper] - array[lower])
    at_top = value >= array[last]
    on_zero = braking | invalid | (value <= array[0])
    lower = np.select([on_zero, at_top], [0, last], lower)
    upper = np.select([on_zero, at_top], [0, last], upper)
    upper_mass = np.where(on_zero | at_top, 0.0, upper_mass)
    lower_mass = np.where(invalid, 0.0, 1.0 - upper_mass)
    return lower, upper, lower_mass, upper_mass, invalid


def two_hot_encode(target_speed: Any, brake: Any, classes: Classes = SPEED_CLASSES) -> FloatArray:
    """Two-hot labels, shape (n, K) float64; each valid row sums to 1, invalid rows are all NaN."""
    lower, upper, lower_mass, upper_mass, invalid = two_hot_parts(target_speed, brake, classes)
    labels = dense_two_hot(lower, upper, lower_mass, upper_mass, len(classes))
    labels[invalid] = np.nan
    return labels


def dense_two_hot(
    lower: IndexArray, upper: IndexArray, lower_mass: FloatArray, upper_mass: FloatArray, n_classes: int
) -> FloatArray:
    """The (n, K) float64 matrix of sparse two-hot labels (`two_hot_parts`' first four arrays)."""
    labels = np.zeros((lower.size, n_classes), dtype=np.float64)
    rows = np.arange(lower.size)
    np.add.at(labels, (rows, lower), lower_mass)
    np.add.at(labels, (rows, upper), upper_mass)
    return labels


def two_hot_histogram(target_speed: Any, brake: Any, classes: Classes = SPEED_CLASSES) -> FloatArray:
    """Column sums of the two-hot labels of the valid rows: a soft class count (no +1)."""
    lower, upper, lower_mass, upper_mass, _ = two_hot_parts(target_speed, brake, classes)
    size = len(classes)
    # numpy's stub types every bincount as intp; with weights it returns float64
    soft = np.bincount(lower, lower_mass, minlength=size) + np.bincount(upper, upper_mass, minlength=size)
    return soft  # type: ignore[return-value]


def two_hot_decode(probs: Any, classes: Classes = SPEED_CLASSES) -> FloatArray:
    """The expected speed `sum(p_c * c_c)` of each row of class probabilities, shape (n,)."""
    array = validate_classes(classes)
    matrix = np.atleast_2d(np.asarray(probs, dtype=np.float64))
    if matrix.shape[-1] != array.size:
        raise ValueError(f"probabilities have {matrix.shape[-1]} classes, expected {array.size}")
    return matrix @ array


def speed_class_index(target_speed: Any, brake: Any, classes: Classes = SPEED_CLASSES) -> IntArray:
    """TF++'s hard class per frame (int64): brake -> 0, else the first class among 1..K-1 with
    c >= v - 0.001, clamped to K-1; -1 (INVALID_CLASS) where the label is invalid."""
    array = validate_classes(classes)
    speed, braking, problems = _inputs(target_speed, brake)
    invalid = any_label_problem(problems)
    shifted = np.nan_to_num(speed, nan=0.0) - HARD_CLASS_TOLERANCE
    index = 1 + np.searchsorted(array[1:], shifted, side="left")
    index = np.minimum(index, array.size - 1)
    index = np.where(braking, 0, index)
    return np.where(invalid, INVALID_CLASS, index).astype(np.int64)


def hard_class_counts(
    target_speed: Any, brake: Any, classes: Classes = SPEED_CLASSES, plus_one: bool = True
) -> IntArray:
    """Frames per hard class over the valid labels, plus one per class as TF++ does (int64)."""
    index = speed_class_index(target_speed, brake, classes)
    counts = np.bincount(index[index >= 0], minlength=len(classes)).astype(np.int64)
    return counts + 1 if plus_one else counts
