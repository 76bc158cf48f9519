"""Building a route's Arrow table from per-frame Python values, robust to odd values in the data."""

from __future__ import annotations

import functools
import itertools
from collections import Counter
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pyarrow as pa

from datacur.schema import POINTS

_chain = itertools.chain.from_iterable


#: What Arrow raises for a Python value that does not fit a type.
_UNFIT = (pa.ArrowInvalid, pa.ArrowTypeError, TypeError, ValueError, OverflowError)


def _to_array(values: Sequence[object] | pa.Array, arrow_type: pa.DataType) -> pa.Array:
    """An Arrow array of `values`; a value that does not fit the type becomes null instead of failing."""
    if isinstance(values, pa.Array):
        return values
    try:
        return pa.array(values, type=arrow_type)
    except _UNFIT:
        return pa.array([v if _scalar(v, arrow_type) is not None else None for v in values], type=arrow_type)


def _scalar(value: object, arrow_type: pa.DataType) -> pa.Scalar | None:
    """`value` as an Arrow scalar of `arrow_type`, None if it does not fit."""
    try:
        return pa.scalar(value, type=arrow_type)
    except _UNFIT:
        return None


#: (name, type) of each field of the schemas build_table was given, by id, each with its schema (so
#: the id is not reused): iterating a pa.Schema makes a Field object per field, ~62 us for the 68
#: fields of a PDM-Lite table, paid once per route. Emptied when a scanner makes many schemas.
_FIELDS: dict[int, tuple[pa.Schema, list[tuple[str, pa.DataType]]]] = {}
#: The types of the route-level constants whose Arrow scalars are remembered (_constant): towns,
#: scenarios and statuses repeat from route to route, and pa.scalar costs ~3.5 us. Not floats: a
#: float's equality would not tell 0.0 from -0.0, and floats rarely repeat.
_CACHED_TYPES = (str, int, bool)


def _fields(schema: pa.Schema) -> list[tuple[str, pa.DataType]]:
    entry = _FIELDS.get(id(schema))
    if entry is None or entry[0] is not schema:
        if len(_FIELDS) >= 64:
            _FIELDS.clear()
        entry = _FIELDS[id(schema)] = (schema, [(field.name, field.type) for field in schema])
    return entry[1]


def _constant(value: object, arrow_type: pa.DataType) -> pa.Scalar | None:
    """_scalar(value, arrow_type), remembered for str, int and bool values (_CACHED_TYPES)."""
    if type(value) in _CACHED_TYPES:
        return _remembered_scalar(value, arrow_type)
    return _scalar(value, arrow_type)


@functools.lru_cache(maxsize=4096, typed=True)  # typed: 1 and True are different keys
def _remembered_scalar(value: object, arrow_type: pa.DataType) -> pa.Scalar | None:
    return _scalar(value, arrow_type)


def build_table(
    schema: pa.Schema,
    frames: list[int],
    errors: list[tuple[str, str] | None],
    route_values: Mapping[str, object],
    paths: Mapping[str, Sequence[str | None]],
    frame_columns: Mapping[str, Sequence[object] | pa.Array],
) -> pa.Table:
    """One row per frame: frame/valid/error columns, route-level constants, per-frame values, paths."""
    count = len(frames)
    flags: dict[str, Sequence[object] | pa.Array]
    if any(errors):
        flags = {
            "valid": [e is None for e in errors],
            "error": [e[1] if e else None for e in errors],
            "error_kind": [e[0] if e else None for e in errors],
        }
    else:  # the usual route: every frame valid
        flags = {"valid": _repeat(True, pa.bool_(), count)}
    per_frame = {"frame": frames, **flags, **frame_columns, **paths}
    arrays: list[pa.Array] = []
    for name, arrow_type in _fields(schema):
        if name in per_frame:
            arrays.append(_to_array(per_frame[name], arrow_type))
        elif name in route_values:
            arrays.append(_repeat(route_values[name], arrow_type, count))
        else:
            arrays.append(pa.nulls(count, type=arrow_type))
    return pa.Table.from_arrays(arrays, schema=schema)


def _repeat(value: object, arrow_type: pa.DataType, count: int) -> pa.Array:
    """`value` `count` times (a route-level constant), null if it does not fit the type: as
    `_to_array([value] * count)`, 2-3x cheaper (measured on 200 rows)."""
    scalar = _constant(value, arrow_type) if value is not None else None
    return pa.nulls(count, type=arrow_type) if scalar is None else pa.repeat(scalar, count)


def points_array(routes: Sequence[Sequence[Sequence[float]] | None], validated: bool = False) -> pa.Array:
    """A list<[x, y]> column (float32 points, schema.POINTS) from per-frame sequences of [x, y] number pairs (None for a null row).

    Builds the Arrow buffers directly (offsets, flat coordinates): several times faster than
    `pa.array` on nested Python lists. ValueError if any row is not a list of [x, y] numbers;
    `validated=True` skips the per-point shape check for data a typed decoder already checked.
    """
    lengths = [len(route) if route is not None else 0 for route in routes]
    if not validated and not all(
        type(point) is list and len(point) == 2 for route in routes if route is not None for point in route
    ):
        raise ValueError("not a list of [x, y] points")
    present = [route for route in routes if route is not None]
    # float32 (schema.POINT): each Python float becomes the nearest float32, in Arrow as in numpy.
    if validated:  # numbers, as a typed decoder gave them: numpy's C loop over the flattened points
        with np.errstate(over="ignore"):  # a value past float32's range is inf, silently as in Arrow
            coordinates = np.fromiter(_chain(_chain(present)), np.float32, 2 * sum(lengths))
        flat = pa.array(coordinates)
    else:  # Arrow refuses what is not a number (numpy would parse a string)
        flat = pa.array([c for route in present for point in route for c in point], type=pa.float32())
        if flat.null_count:
            raise ValueError("null coordinate")
    offsets = pa.array([0, *itertools.accumulate(lengths)], type=pa.int32())
    points = pa.FixedSizeListArray.from_arrays(flat, 2)
    # The validity bitmap by hand: `ListArray.from_arrays(mask=...)` imports pyarrow.compute (~60 ms
    # of every worker's start-up).
    nulls = [route is None for route in routes]
    null_count = sum(nulls)
    validity = pa.py_buffer(np.packbits(np.logical_not(nulls), bitorder="little")) if null_count else None
    return pa.ListArray.from_buffers(
        POINTS, len(routes), [validity, offsets.buffers()[1]], null_count=null_count, children=[points]
    )


def frame_counts(errors: list[tuple[str, str] | None]) -> dict[str, Any]:
    """The frame counts of a route's `info`: frames, valid_frames, invalid_frames, error_kinds."""
    kinds = Counter(error[0] for error in errors if error is not None)
    invalid = sum(kinds.values())
    return {
        "frames": len(errors),
        "valid_frames": len(errors) - invalid,
        "invalid_frames": invalid,
        "error_kinds": dict(kinds),
    }
