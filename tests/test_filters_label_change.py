"""Golden tests of the label-change rule (curation-rules.md) on hand-built routes, and the filter."""

import math

import numpy as np
import polars as pl
import pytest
from factories import ROUTE, STRAIGHT, at_angle, manifest, route_rows
from hypothesis import given
from hypothesis import strategies as st

from datacur.errors import ManifestError
from datacur.filters.base import FilterResult
from datacur.filters.label_change import (
    FILTER,
    checkpoint_angles,
    label_change_mask,
    max_turn,
    predecessors,
    wrap180,
)

OTHER = "Accident/Town12_Rep1_1044_0_route0_11_27_14_03_59"


def changes(frame: pl.DataFrame, **options) -> list[int]:
    """Frame indices that are label changes (frame order as in `frame`)."""
    mask = label_change_mask(frame, **options)
    assert mask.dtype == pl.Boolean and len(mask) == frame.height
    return frame.filter(mask)["frame"].to_list()


def exact_angle_point(degrees: float) -> list[float]:
    """A point (1, y) whose float64 degrees(atan2(y, 1)) is exactly `degrees`."""
    y = math.tan(math.radians(degrees))
    for _ in range(1000):
        angle = float(np.degrees(np.arctan2(y, 1.0)))
        if angle == degrees:
            return [1.0, y]
        y = float(np.nextafter(y, math.inf if angle < degrees else -math.inf))
    raise AssertionError(f"no float64 point at exactly {degrees} degrees")


def test_constant_labels_change_only_at_the_first_frame():
    assert changes(manifest(route_rows(frames=6))) == [0]


def test_speed_exactly_at_the_threshold_is_not_a_change():
    # 0.1 - 0.0 and 0.2 - 0.1 are exactly 0.1 in float64: not strictly greater. The next float above is.
    assert 0.2 - 0.1 == 0.1
    above = float(np.nextafter(0.1, 1.0))
    frame = manifest(route_rows(frames=4, target_speed=[0.0, 0.1, 0.2, 0.1]))
    assert changes(frame) == [0]
    frame = manifest(route_rows(frames=2, target_speed=[0.0, above]))
    assert changes(frame) == [0, 1]


def test_speed_threshold_parameter_is_strict_too():
    frame = manifest(route_rows(frames=3, target_speed=[2.0, 2.125, 2.25 + 2**-40]))
    assert changes(frame, speed_threshold=0.125) == [0, 2]


def test_one_to_one_point_one_is_a_change_in_float64():
    # Documented: 1.1 - 1.0 is 0.10000000000000009 in float64, so it exceeds 0.1.
    assert changes(manifest(route_rows(frames=2, target_speed=[1.0, 1.1]))) == [0, 1]


def test_float32_labels_are_compared_in_float64():
    # float32(0.1) is 0.10000000149... in float64: above 0.1, a change (a float32 comparison would say no).
    frame = manifest(route_rows(frames=2, target_speed=[0.0, 0.1])).with_columns(
        pl.col("target_speed").cast(pl.Float32)
    )
    assert changes(frame) == [0, 1]


def test_brake_flip_is_a_change_only_with_brake_as_zero():
    frame = manifest(route_rows(frames=3, brake=[False, True, True]))
    assert changes(frame) == [0, 1]
    assert changes(frame, brake_as_zero=False) == [0]


def test_target_speed_under_brake_does_not_matter_with_brake_as_zero():
    frame = manifest(route_rows(frames=3, brake=True, target_speed=[5.0, 8.0, 0.0]))
    assert changes(frame) == [0]
    assert changes(frame, brake_as_zero=False) == [0, 1, 2]


def test_brake_as_zero_off_does_not_need_the_brake_column():
    frame = manifest(route_rows(frames=2)).drop("brake")
    assert changes(frame, brake_as_zero=False) == [0]
    with pytest.raises(ManifestError, match="brake"):
        label_change_mask(frame)


def test_angle_exactly_at_the_threshold_is_not_a_change():
    half = exact_angle_point(0.5)
    frame = manifest(route_rows(frames=3, checkpoints={0: [[1.0, 0.0]] * 10, 1: [half] * 10, 2: [half] * 10}))
    assert changes(frame) == [0]
    tilted = [1.0, float(np.nextafter(half[1], 1.0))]
    frame = manifest(route_rows(frames=2, checkpoints={0: [[1.0, 0.0]] * 10, 1: [tilted] * 10}))
    assert changes(frame) == [0, 1]


def test_angle_threshold_parameter_is_strict():
    # (1, 0) -> (1, 1) turns exactly 45 degrees; (0, 1) is exactly 90.
    frame = manifest(route_rows(frames=3, checkpoints={0: [[1.0, 0.0]], 1: [[1.0, 1.0]], 2: [[0.0, 1.0]]}))
    assert changes(frame, angle_threshold=45.0) == [0]
    assert changes(frame, angle_threshold=44.999) == [0, 1, 2]


def test_angle_difference_wraps_across_180_degrees():
    small = {0: at_angle(179.8), 1: at_angle(-179.8)}  # 0.4 degrees apart across the cut
    assert changes(manifest(route_rows(frames=2, checkpoints=small))) == [0]
    large = {0: at_angle(179.7), 1: at_angle(-179.7)}  # 0.6 degrees apart
    assert changes(manifest(route_rows(frames=2, checkpoints=large))) == [0, 1]
    behind = {0: [[-1.0, 0.0]] * 10, 1: [[-1.0, -0.0]] * 10}  # +180 vs -180: the same direction
    assert changes(manifest(route_rows(frames=2, checkpoints=behind))) == [0]


SPECIAL_ANGLES = [180.0, -180.0, 0.0, -0.0, 0.5, -0.5, 179.5, -179.5, math.nextafter(180.0, 0.0), math.nan]
angle = st.one_of(st.sampled_from(SPECIAL_ANGLES), st.floats(-180.0, 180.0))


@given(rows=st.lists(st.tuples(st.lists(angle, min_size=3, max_size=3), st.integers(0, 40)), min_size=1))
def test_max_turn_is_the_rule_bit_for_bit(rows):
    # max_turn's min(|d|, 360 - |d|) against the rule's max_i |wrap180(d_i)| on atan2-degree angles
    # (in [-180, 180]: d = 360 and -360 included), NaN where either side has one
    angles = np.array([a for a, _ in rows])
    before = np.array([b % len(rows) for _, b in rows])
    rule = np.abs(wrap180(angles - angles[before])).max(axis=1)
    assert np.array_equal(max_turn(angles, before), rule, equal_nan=True)


def test_wrap180_maps_into_the_half_open_interval_exactly():
    d = np.array([-360.0, -180.0, -179.5, 0.0, 0.5, 179.9, 180.0, 359.6, 360.0])
    assert wrap180(d).tolist() == [0.0, -180.0, -179.5, 0.0, 0.5, 179.9, -180.0, 359.6 - 360.0, 0.0]
    tiny = np.array([0.5 + 2**-50, -(0.5 + 2**-50)])
    assert wrap180(tiny).tolist() == tiny.tolist()  # no rounding through +180


def test_any_single_checkpoint_counts():
    moved = [*STRAIGHT[:6], [7.0, 1.0], *STRAIGHT[7:]]
    assert changes(manifest(route_rows(frames=2, checkpoints={1: moved}))) == [0, 1]


def test_only_the_first_checkpoints_are_compared():
    long = [[float(i + 1), 0.0] for i in range(20)]
    bent = [*long[:10], [11.0, 5.0], *long[11:]]  # the 11th point turns
    frame = manifest(route_rows(frames=2, checkpoints={0: long, 1: bent}))
    assert changes(frame) == [0]
    assert changes(frame, checkpoints=11) == [0, 1]


def test_short_lists_are_padded_with_their_last_point():
    padded = [[1.0, 0.0], [2.0, 0.0], [3.0, 1.0], *[[3.0, 1.0]] * 7]
    short = padded[:3]
    assert changes(manifest(route_rows(frames=2, checkpoints={0: padded, 1: short}))) == [0]
    shorter = padded[:2]  # padded with (2, 0): points 3.. now differ from (3, 1)
    assert changes(manifest(route_rows(frames=2, checkpoints={0: padded, 1: shorter}))) == [0, 1]
    angles = checkpoint_angles(manifest(route_rows(frames=1, checkpoints=short)), 10)
    assert angles.shape == (1, 10) and np.all(angles[0, 2:] == angles[0, 2])


def test_missing_predecessor_is_a_change():
    frame = manifest(route_rows(frames=[0, 1, 2, 4, 5, 7]))
    assert changes(frame) == [0, 4, 7]


def test_invalid_predecessor_is_a_change_and_invalid_frames_are_never_changes():
    frame = manifest(route_rows(frames=5, valid=[True, True, False, True, True], target_speed={2: None}))
    assert changes(frame) == [0, 3]


def test_unknown_labels_count_as_changes():
    frame = manifest(route_rows(frames=5, target_speed={2: None}, checkpoints={4: []}))
    assert changes(frame) == [0, 2, 3, 4]
    no_brake = manifest(route_rows(frames=3, brake={1: None}))
    assert changes(no_brake) == [0, 1, 2]
    null_points = manifest(route_rows(frames=3, checkpoints={1: None}))
    assert changes(null_points) == [0, 1, 2]


def test_previous_frame_is_by_index_and_route_whatever_the_row_order():
    rows = route_rows(frames=4, target_speed=[1.0, 1.0, 3.0, 3.0]) + route_rows(OTHER, frames=3)
    frame = manifest(rows)
    shuffled = frame[[5, 2, 0, 6, 3, 1, 4]]
    mask = label_change_mask(shuffled)
    got = dict(zip(zip(shuffled["route"], shuffled["frame"], strict=True), mask, strict=True))
    assert got == {
        (ROUTE, 0): True,
        (ROUTE, 1): False,
        (ROUTE, 2): True,
        (ROUTE, 3): False,
        (OTHER, 0): True,  # not compared with the other route's last frame
        (OTHER, 1): False,
        (OTHER, 2): False,
    }


def test_predecessors_are_row_positions():
    frame = manifest(route_rows(frames=[3, 1, 0, 2, 5]))
    assert predecessors(frame).tolist() == [3, 2, -1, 1, -1]


@given(
    rows=st.lists(st.tuples(st.sampled_from("abc"), st.integers(0, 12)), max_size=40, unique=True),
    order=st.sampled_from(["sorted", "shuffled", "routes interleaved"]),
    seed=st.integers(0, 2**32 - 1),
)
def test_predecessors_sorted_fast_path_and_general_path_agree_with_a_lookup(rows, order, seed):
    rows = sorted(rows)
    if order == "shuffled":
        rows = [rows[i] for i in np.random.default_rng(seed).permutation(len(rows))]
    elif order == "routes interleaved":
        rows = sorted(rows, key=lambda r: (r[1], r[0]))
    frame = pl.DataFrame(
        {"route": [r for r, _ in rows], "frame": [f for _, f in rows]},
        schema={"route": pl.String, "frame": pl.Int64},
    )
    position = {row: i for i, row in enumerate(rows)}
    assert predecessors(frame).tolist() == [position.get((r, f - 1), -1) for r, f in rows]


def test_duplicate_frames_are_a_manifest_error():
    frame = manifest(route_rows(frames=[0, 1, 1, 2]))
    with pytest.raises(ManifestError, match="1 duplicate"):
        label_change_mask(frame)


def test_missing_columns_are_named():
    frame = manifest(route_rows(frames=2)).drop("checkpoints", "target_speed")
    with pytest.raises(ManifestError, match="target_speed, checkpoints"):
        label_change_mask(frame)


def test_bad_checkpoint_type_is_a_manifest_error():
    frame = manifest(route_rows(frames=2)).with_columns(pl.lit("x").alias("checkpoints"))
    with pytest.raises(ManifestError, match="checkpoints"):
        label_change_mask(frame)


def test_variable_length_inner_lists_work_like_fixed_points():
    frame = manifest(route_rows(frames=3, checkpoints={2: at_angle(3.0)}))
    as_lists = frame.with_columns(pl.col("checkpoints").cast(pl.List(pl.List(pl.Float64))))
    assert changes(as_lists) == changes(frame) == [0, 2]


def test_empty_manifest():
    assert label_change_mask(manifest(route_rows(frames=0))).to_list() == []


def run(frame: pl.DataFrame, seed: int = 0, **params) -> tuple[list, list, list]:
    result = FILTER.apply(frame, FILTER.parse_params(params), seed)
    assert isinstance(result, FilterResult)
    out = frame.select(
        pl.lit(result.keep).alias("keep"), result.reason.alias("reason"), result.keep_reason.alias("why")
    )
    return out["keep"].to_list(), out["reason"].to_list(), out["why"].to_list()


def test_filter_keeps_label_changes_and_none_else_at_keep_random_zero():
    frame = manifest(route_rows(frames=4, target_speed=[1.0, 1.0, 3.0, 3.0]))
    keep, reason, why = run(frame, keep_random=0.0)
    assert keep == [True, False, True, False]
    assert why == ["label_change", None, "label_change", None]
    assert reason[1] == reason[3] == "redundant"


def test_filter_keeps_every_valid_frame_at_keep_random_one():
    frame = manifest(route_rows(frames=4, valid=[True, True, False, True]))
    keep, reason, why = run(frame, keep_random=1.0)
    assert keep == [True, True, False, True]
    assert why == ["label_change", "random", None, "label_change"]
    assert reason[2] == "invalid"


def test_random_share_is_close_to_keep_random():
    frame = manifest(*[route_rows(f"S/Town12_Rep0_{r}_route0", frames=2000) for r in range(5)])
    keep, _, why = run(frame, keep_random=0.14)
    randoms = why.count("random")
    expected = 0.14 * (frame.height - 5)
    assert abs(randoms - expected) < 4 * math.sqrt(expected * 0.86)


def test_chunked_angles_agree_with_one_chunk_at_every_boundary(monkeypatch):
    import datacur.filters.label_change as rule

    rng = np.random.default_rng(3)
    lists = {
        f: None if f % 11 == 5 else rng.normal(0, 10, size=(int(rng.integers(1, 21)), 2)).tolist()
        for f in range(60)
    }
    frame = manifest(route_rows(frames=60, checkpoints=lists, target_speed={7: None}))
    whole = checkpoint_angles(frame, 10), label_change_mask(frame)
    order = rng.permutation(frame.height)
    shuffled = frame[order]  # predecessors anywhere: their angles are computed apart
    for chunk in (1, 7, 59):  # chunk edges inside the route, a predecessor in the chunk before
        monkeypatch.setattr(rule, "CHUNK_ROWS", chunk)
        assert np.array_equal(checkpoint_angles(frame, 10), whole[0], equal_nan=True)
        assert label_change_mask(frame).to_list() == whole[1].to_list()
        assert label_change_mask(shuffled).to_list() == whole[1].gather(order).to_list()
    assert np.isnan(whole[0][5]).all() and not np.isnan(whole[0][0]).any()


def apply(frame: pl.DataFrame) -> FilterResult:
    return FILTER.apply(frame, FILTER.parse_params({}), 0)


def test_a_manifest_without_gaps_gets_no_warning():
    frame = manifest(route_rows(frames=50), route_rows(OTHER, frames=[5, *range(7, 40)]))
    assert apply(frame).warning is None  # each route's first frame, and one gap in 84 frames


def test_gaps_beyond_the_share_are_warned_about_with_their_count():
    # every other frame missing: 19 of the 20 later frames of one route lack t-1 (frame 39 has
    # 38), and all 20 of the other's
    frame = manifest(
        route_rows(frames=[*range(0, 40, 2), 39]), route_rows(OTHER, frames=list(range(0, 42, 2)))
    )
    warning = apply(frame).warning
    assert warning == (
        "39 of 40 valid frames (98%) have no frame t-1 in the manifest, and each counts as a label "
        "change; a manifest that was filtered or subsampled has such gaps: run label-change on the "
        "indexed manifest"
    )


@pytest.mark.parametrize(("gaps", "warned"), [(5, False), (6, True)])
def test_the_warning_starts_above_five_percent_of_the_later_frames(gaps, warned):
    frames = list(range(101 + gaps))  # frame 0 and 100 + gaps later frames ...
    for missing in range(gaps):  # ... of which `gaps` lose their predecessor (frame 2k+1 dropped)
        frames.remove(2 * missing + 1)
    frame = manifest(route_rows(frames=frames))
    assert (apply(frame).warning is not None) == warned


def test_invalid_frames_and_the_order_of_rows_do_not_count():
    rows = route_rows(OTHER, frames=list(range(0, 60, 2)), valid=False)
    frame = manifest(route_rows(frames=40), rows).sample(fraction=1.0, shuffle=True, seed=1)
    assert apply(frame).warning is None
    frame = manifest(route_rows(frames=list(range(0, 80, 2)))).sample(fraction=1.0, shuffle=True, seed=1)
    assert apply(frame).warning.startswith("39 of 39 valid frames (100%)")
