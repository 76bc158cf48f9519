"""A route's Arrow table from Python values: the fast paths give what the general ones give."""

import math

import numpy as np
import pyarrow as pa
from hypothesis import example, given
from hypothesis import strategies as st

from datacur.scanners.columns import build_table, points_array
from datacur.schema import POINTS

coordinate = st.one_of(
    st.floats(allow_nan=False, allow_infinity=False, width=64),
    st.integers(-(10**6), 10**6),
    st.sampled_from([0.1, -0.0, 1e-40, 3.4028235e38, 1e39, 16777217.0]),  # subnormal, float32 max, past it
)
routes_of = st.lists(
    st.one_of(st.none(), st.lists(st.tuples(coordinate, coordinate), max_size=6)),
    max_size=12,
)


@given(routes=routes_of)
def test_points_of_a_typed_decoder_equal_the_checked_path(routes):
    # validated=True (numpy over the flattened points) and the checked path (Arrow per value) give
    # the same float32 lists, nulls and offsets; both round as numpy's float64 -> float32 cast.
    checked = points_array([None if r is None else [list(p) for p in r] for r in routes])
    fast = points_array(routes, validated=True)
    assert fast.type == POINTS and fast.equals(checked)
    flat = [c for r in routes if r is not None for p in r for c in p]
    values = fast.flatten().flatten().to_numpy()
    with np.errstate(over="ignore"):
        expected = np.asarray(flat, dtype=np.float64).astype(np.float32)
    np.testing.assert_array_equal(values, expected)


SCHEMA = pa.schema(
    [
        pa.field("frame", pa.int32()),
        pa.field("valid", pa.bool_()),
        pa.field("error", pa.string()),
        pa.field("error_kind", pa.string()),
        pa.field("route", pa.string()),
        pa.field("repetition", pa.int32()),
        pa.field("route_score", pa.float64()),
        pa.field("num_infractions", pa.int32()),
        pa.field("town", pa.string()),
        pa.field("steer", pa.float64()),
    ]
)


def test_route_constants_repeat_and_become_null_when_they_do_not_fit():
    table = build_table(
        SCHEMA,
        [0, 1, 2],
        [None, None, None],
        {"route": "S/r", "repetition": "two", "route_score": 7, "num_infractions": 2**40, "town": None},
        {},
        {"steer": [0.5, "left", None]},
    )
    assert table.schema == SCHEMA
    assert table.to_pydict() == {
        "frame": [0, 1, 2],
        "valid": [True] * 3,
        "error": [None] * 3,
        "error_kind": [None] * 3,
        "route": ["S/r"] * 3,
        "repetition": [None] * 3,  # a string where an integer belongs
        "route_score": [7.0] * 3,
        "num_infractions": [None] * 3,  # past int32
        "town": [None] * 3,
        "steer": [0.5, None, None],  # a per-frame value that does not fit is null on its row only
    }


def test_a_route_with_invalid_frames_names_them():
    table = build_table(
        SCHEMA, [0, 1], [None, ("bad_json", "measurements/0001.json.gz: bad JSON")], {}, {}, {}
    )
    assert table.column("valid").to_pylist() == [True, False]
    assert table.column("error_kind").to_pylist() == [None, "bad_json"]
    assert table.column("error").to_pylist() == [None, "measurements/0001.json.gz: bad JSON"]


def test_an_empty_route():
    table = build_table(SCHEMA, [], [], {"route": "S/r"}, {}, {"steer": []})
    assert table.num_rows == 0 and table.schema == SCHEMA
    assert points_array([], validated=True).equals(points_array([]))


constant = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(2**40), 2**40),
    st.floats(width=64),
    st.sampled_from([0.0, -0.0, 1, True, 0, False, "", "Town12", "7"]),
    st.text(max_size=4),
)
TYPES = [pa.bool_(), pa.int32(), pa.int64(), pa.float64(), pa.string()]


#: Values equal in Python but not in Arrow, or not of one type, one after the other.
LOOKALIKES = [(v, t) for t in TYPES for v in (0.0, -0.0, 0, False, 1, True, 1.0, "1", "", 7, "7")]


def _same_values(column: pa.ChunkedArray, expected: pa.ChunkedArray) -> bool:
    """Arrow's equality, with NaN equal to NaN (which `equals` does not count as equal)."""
    if column.type != expected.type or column.null_count != expected.null_count:
        return False
    pairs = zip(column.to_pylist(), expected.to_pylist(), strict=True)
    return all(
        a == b or (isinstance(a, float) and isinstance(b, float) and a != a and b != b) for a, b in pairs
    )


@given(values=st.lists(st.tuples(constant, st.sampled_from(TYPES)), max_size=30))
@example(values=[(math.nan, pa.float64()), (math.nan, pa.float64())])  # NaN: not equal to itself
def test_remembered_constants_are_what_a_fresh_conversion_gives(values):
    """Route constants seen before (True after 1, -0.0 after 0.0, the same string twice) give the
    table the same values as a list of the value would, in any order."""
    for value, arrow_type in LOOKALIKES + values:
        schema = pa.schema([pa.field("frame", pa.int32()), pa.field("c", arrow_type)])
        column = build_table(schema, [0, 1], [None, None], {"c": value}, {}, {}).column("c")
        try:
            expected = pa.array([value, value], type=arrow_type)
        except (pa.ArrowInvalid, pa.ArrowTypeError, TypeError, ValueError, OverflowError):
            expected = pa.nulls(2, type=arrow_type)
        assert _same_values(column, pa.chunked_array([expected]))
        if isinstance(value, float) and value == 0.0 and arrow_type == pa.float64():
            assert np.signbit(column.to_numpy()).tolist() == [np.signbit(value)] * 2


def test_a_new_schema_at_a_reused_id_gets_its_own_fields():
    for arrow_type in (pa.int32(), pa.string(), pa.float64()):  # each schema dropped after use
        schema = pa.schema([pa.field("frame", pa.int32()), pa.field("c", arrow_type)])
        table = build_table(schema, [0], [None], {}, {}, {"c": [None]})
        assert table.schema == schema
