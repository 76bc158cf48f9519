"""Properties of the filter chain: decisions do not depend on row order, on the other routes or
(beyond the random picks) on the seed; higher thresholds never keep more label changes; and the
vectorised label-change rule matches a plain-Python reading of curation-rules.md."""

import math

import polars as pl
from factories import synthetic
from hypothesis import given, settings
from hypothesis import strategies as st

from datacur.filtering import filter_manifest
from datacur.filters.label_change import label_change_mask


def decisions(frame: pl.DataFrame, **options) -> dict:
    out, _ = filter_manifest(frame, keep_all=True, **options)
    keys = zip(out["route"], out["frame"], strict=True)
    values = zip(out["kept"], out["keep_reason"], out["drop_reason"], strict=True)
    return dict(zip(keys, values, strict=True))


datasets = st.builds(
    synthetic, routes=st.integers(1, 6), frames=st.integers(5, 60), seed=st.integers(0, 10_000)
)


@settings(max_examples=25, deadline=None)
@given(frame=datasets, seed=st.integers(0, 2**64 - 1), shuffle=st.randoms(use_true_random=False))
def test_decisions_do_not_depend_on_row_order(frame, seed, shuffle):
    order = list(range(frame.height))
    shuffle.shuffle(order)
    assert decisions(frame[order], seed=seed) == decisions(frame, seed=seed)


@settings(max_examples=25, deadline=None)
@given(frame=datasets, seed=st.integers(0, 1000), data=st.data())
def test_decisions_do_not_depend_on_the_other_routes(frame, seed, data):
    routes = frame["route"].unique().sort().to_list()
    subset = data.draw(st.lists(st.sampled_from(routes), min_size=1, unique=True))
    whole = decisions(frame, seed=seed)
    part = decisions(frame.filter(pl.col("route").is_in(subset)), seed=seed)
    assert part == {key: value for key, value in whole.items() if key[0] in subset}


def test_two_seeds_differ_only_in_the_random_picks():
    frame = synthetic(routes=8, frames=150, seed=1)
    a, b = decisions(frame, seed=0), decisions(frame, seed=1)
    assert a == decisions(frame, seed=0)
    assert a != b
    changed = [key for key in a if a[key] != b[key]]
    assert all(a[k][1] != "label_change" and b[k][1] != "label_change" for k in changed)


@settings(max_examples=30, deadline=None)
@given(
    frame=datasets,
    speeds=st.lists(st.floats(0.0, 5.0), min_size=2, max_size=2),
    angles=st.lists(st.floats(0.0, 10.0), min_size=2, max_size=2),
)
def test_higher_thresholds_never_keep_more_label_changes(frame, speeds, angles):
    low = label_change_mask(frame, speed_threshold=min(speeds), angle_threshold=min(angles))
    high = label_change_mask(frame, speed_threshold=max(speeds), angle_threshold=max(angles))
    assert not (high & ~low).any()


def reference_label_changes(frame: pl.DataFrame, speed=0.1, angle=0.5, points=10) -> set:
    """The rules of curation-rules.md, row by row in plain Python (slow; for comparison)."""
    rows = {(r["route"], r["frame"]): r for r in frame.iter_rows(named=True)}

    def label(row):
        ts = None if row["brake"] is None else 0.0 if row["brake"] else row["target_speed"]
        pts = row["checkpoints"] or []
        pts = (list(pts[:points]) + [pts[-1]] * points)[:points] if pts else None
        angles = [math.degrees(math.atan2(y, x)) for x, y in pts] if pts else None
        return ts, angles

    result = set()
    for key, row in rows.items():
        if not row["valid"]:
            continue
        before = rows.get((key[0], key[1] - 1))
        if before is None or not before["valid"]:
            result.add(key)
            continue
        (ts, a), (ts0, a0) = label(row), label(before)
        if ts is None or ts0 is None or a is None or a0 is None or abs(ts - ts0) > speed:
            result.add(key)
            continue
        turn = max(abs((d + 180.0) % 360.0 - 180.0) for d in (x - y for x, y in zip(a, a0, strict=True)))
        if turn > angle:
            result.add(key)
    return result


@settings(max_examples=15, deadline=None)
@given(frame=datasets)
def test_vectorised_rule_matches_a_plain_python_reference(frame):
    mask = label_change_mask(frame)
    got = set(zip(frame.filter(mask)["route"], frame.filter(mask)["frame"], strict=True))
    assert got == reference_label_changes(frame)
