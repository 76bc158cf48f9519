"""Two-hot labels and TF++ hard classes: golden values, every edge case of the rules, properties."""

import numpy as np
import polars as pl
import pytest
from hypothesis import given
from hypothesis import strategies as st

from datacur.labels import (
    INVALID_CLASS,
    SPEED_CLASSES,
    hard_class_counts,
    invalid_label_mask,
    label_problems,
    speed_class_index,
    two_hot_decode,
    two_hot_encode,
    two_hot_histogram,
    validate_classes,
)

K = len(SPEED_CLASSES)


def one_hot(index: int) -> list[float]:
    return [1.0 if i == index else 0.0 for i in range(K)]


def test_paper_example_three_meters_per_second():
    np.testing.assert_allclose(two_hot_encode([3.0], [False]), [[0.25, 0.75, 0, 0, 0, 0, 0, 0]])


@pytest.mark.parametrize(
    ("speed", "brake", "expected"),
    [
        (4.0, False, one_hot(1)),  # exactly on a class
        (0.0, False, one_hot(0)),  # exactly on class 0
        (20.0, False, one_hot(7)),  # exactly on the top class
        (25.0, False, one_hot(7)),  # above the top class
        (float("inf"), False, one_hot(7)),
        (3.0, True, one_hot(0)),  # brake wins
        (25.0, True, one_hot(0)),
        (9.0, False, [0, 0, 0.5, 0.5, 0, 0, 0, 0]),
        (
            19.0,
            False,
            [0, 0, 0, 0, 0, 0, (20 - 19) / (20 - 17.77777777), (19 - 17.77777777) / (20 - 17.77777777)],
        ),
    ],
)
def test_two_hot_edge_cases(speed, brake, expected):
    np.testing.assert_allclose(two_hot_encode([speed], [brake])[0], expected, atol=1e-12)


def test_invalid_labels_are_nan_rows_and_class_minus_one():
    speeds = [-1.0, None, float("nan"), 3.0, -5.0]
    brakes = [False, False, False, None, True]
    labels = two_hot_encode(np.array(speeds, dtype=object), np.array(brakes, dtype=object))
    assert np.isnan(labels[:4]).all()
    np.testing.assert_allclose(labels[4], one_hot(0))  # braking: the label is defined whatever the speed
    np.testing.assert_array_equal(
        speed_class_index(np.array(speeds, dtype=object), np.array(brakes, dtype=object)), [-1, -1, -1, -1, 0]
    )
    np.testing.assert_array_equal(
        invalid_label_mask(np.array(speeds, dtype=object), np.array(brakes, dtype=object)),
        [True, True, True, True, False],
    )
    assert np.isnan(two_hot_decode(labels[:1]))[0]


def test_missing_brake_in_numpy_input():
    brakes = np.array([None, float("nan"), True, 0], dtype=object)
    assert invalid_label_mask([1.0] * 4, brakes).tolist() == [True, True, False, False]
    assert invalid_label_mask([1.0, 1.0], np.array([np.nan, 1.0])).tolist() == [True, False]
    assert speed_class_index([1.0, 1.0], np.array([0.0, 1.0])).tolist() == [1, 0]


def test_label_problems_name_each_reason_once():
    problems = label_problems(
        pl.Series([1.0, None, -2.0, 3.0, None]), pl.Series([False, False, False, None, True])
    )
    assert {key: mask.tolist() for key, mask in problems.items()} == {
        "missing_brake": [False, False, False, True, False],
        "missing_target_speed": [False, True, False, False, False],
        "negative_target_speed": [False, False, True, False, False],
    }


def test_polars_numpy_and_lists_agree():
    speeds, brakes = [0.5, 7.0, 14.0, 30.0], [False, False, True, False]
    from_list = two_hot_encode(speeds, brakes)
    np.testing.assert_array_equal(from_list, two_hot_encode(np.array(speeds), np.array(brakes)))
    np.testing.assert_array_equal(from_list, two_hot_encode(pl.Series(speeds), pl.Series(brakes)))
    np.testing.assert_array_equal(from_list, two_hot_encode(pl.Series(speeds, dtype=pl.Float32), brakes))


def test_float32_speed_on_a_class_boundary():
    # 13.88888888 stored as float32 is 13.888889: just above the class, so a sliver of mass moves up.
    label = two_hot_encode(pl.Series([13.88888888], dtype=pl.Float32), [False])[0]
    assert label[4] == pytest.approx(1.0, abs=1e-6) and label.sum() == pytest.approx(1.0)


def test_mismatched_lengths_raise():
    with pytest.raises(ValueError, match="brake has 1"):
        two_hot_encode([1.0, 2.0], [False])


@pytest.mark.parametrize(
    ("speed", "brake", "expected"),
    [
        (0.0, True, 0),
        (15.0, True, 0),
        (0.0, False, 1),  # the literal rule: no braking frame lands in class 0
        (0.0005, False, 1),
        (2.0, False, 1),
        (4.0, False, 1),
        (4.0005, False, 1),  # within the 0.001 tolerance of class 1
        (4.002, False, 2),
        (8.0, False, 2),
        (8.5, False, 3),
        (13.88888888, False, 4),
        (13.8889, False, 4),  # 50 km/h, rounded, is within the tolerance
        (13.89, False, 5),  # the paper's printed 13.89 is 0.0011 above the class: next class
        (17.7778, False, 6),
        (17.78, False, 7),
        (20.0, False, 7),
        (20.0005, False, 7),
        (35.0, False, 7),  # above the top class: clamped
    ],
)
def test_hard_class_rule(speed, brake, expected):
    assert speed_class_index([speed], [brake]).tolist() == [expected]


def test_hard_counts_add_one_per_class():
    counts = hard_class_counts([3.0, 3.0, 9.0, -1.0, 25.0], [False, True, False, False, False])
    assert counts.tolist() == [2, 2, 1, 2, 1, 1, 1, 2]
    assert hard_class_counts([3.0], [False], plus_one=False).tolist() == [0, 1, 0, 0, 0, 0, 0, 0]


def test_custom_classes():
    classes = (0.0, 5.0, 10.0)
    np.testing.assert_allclose(
        two_hot_encode([2.5, 12.0], [False, False], classes), [[0.5, 0.5, 0], [0, 0, 1]]
    )
    assert speed_class_index([2.5, 5.0, 5.5, 12.0], [False] * 4, classes).tolist() == [1, 1, 2, 2]
    # a first class above 0: speeds below it put all mass on class 0 and decode to it
    np.testing.assert_allclose(two_hot_encode([1.0], [False], (2.0, 4.0)), [[1.0, 0.0]])


@pytest.mark.parametrize(
    ("classes", "message"),
    [
        ((0.0,), "at least 2"),
        ((), "at least 2"),
        ((0.0, 4.0, 4.0), "strictly increasing"),
        ((0.0, 8.0, 4.0), "strictly increasing"),
        ((0.0, float("nan")), "finite"),
        (("a", "b"), "numbers"),
    ],
)
def test_bad_classes(classes, message):
    with pytest.raises(ValueError, match=message):
        validate_classes(classes)
    with pytest.raises(ValueError, match=message):
        two_hot_encode([1.0], [False], classes)


def test_decode_checks_the_number_of_classes():
    with pytest.raises(ValueError, match="expected 8"):
        two_hot_decode(np.ones((2, 3)))


def test_histogram_is_the_column_sum_of_valid_labels():
    rng = np.random.default_rng(1)
    speeds = rng.uniform(-2, 25, 500)
    brakes = rng.random(500) < 0.3
    labels = two_hot_encode(speeds, brakes)
    np.testing.assert_allclose(two_hot_histogram(speeds, brakes), np.nansum(labels, axis=0))
    assert two_hot_histogram(speeds, brakes).sum() == pytest.approx(
        (~invalid_label_mask(speeds, brakes)).sum()
    )


def test_invalid_class_constant():
    assert INVALID_CLASS == -1


speeds = st.floats(min_value=0.0, max_value=20.0, allow_nan=False)


@given(st.lists(speeds, min_size=1, max_size=50), st.lists(st.booleans(), min_size=50, max_size=50))
def test_two_hot_sums_to_one_and_is_non_negative(values, brakes):
    labels = two_hot_encode(values, brakes[: len(values)])
    np.testing.assert_allclose(labels.sum(axis=1), 1.0, atol=1e-12)
    assert (labels >= 0).all()
    assert ((labels > 0).sum(axis=1) <= 2).all()


@given(st.floats(min_value=-1e3, max_value=1e3, allow_nan=False))
def test_decode_of_encode_is_the_clamped_speed(value):
    if value < 0:
        assert invalid_label_mask([value], [False])[0]
        return
    decoded = two_hot_decode(two_hot_encode([value], [False]))[0]
    assert decoded == pytest.approx(min(value, SPEED_CLASSES[-1]), abs=1e-9)


@given(speeds)
def test_decode_of_encode_on_zero_to_twenty(value):
    assert two_hot_decode(two_hot_encode([value], [False]))[0] == pytest.approx(value, abs=1e-9)


@given(st.floats(min_value=0.0, max_value=40.0, allow_nan=False))
def test_hard_class_is_the_upper_two_hot_class_up_to_the_tolerance(value):
    """The hard class is the class whose interval (c_{k-1} + 0.001, c_k + 0.001] holds v."""
    index = speed_class_index([value], [False])[0]
    assert 1 <= index <= K - 1
    classes = np.array(SPEED_CLASSES)
    if index < K - 1:
        assert classes[index] >= value - 0.001
    if index > 1:
        assert classes[index - 1] < value - 0.001


@given(st.lists(st.floats(min_value=0.0, max_value=30.0, allow_nan=False), min_size=2, max_size=30))
def test_hard_class_is_monotone_in_speed(values):
    ordered = np.sort(np.array(values))
    assert (np.diff(speed_class_index(ordered, np.zeros(ordered.size, dtype=bool))) >= 0).all()
