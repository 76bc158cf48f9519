"""Splits never leak a route; --val-fraction is deterministic, order-independent and within one group of
the target; overlap finds shared routes and frames."""

import polars as pl
import pytest
from hypothesis import given
from hypothesis import strategies as st

from datacur.manifest import write_manifest
from datacur.splits import (
    UnknownGroupError,
    assign_splits,
    overlap_manifests,
    split_manifest_file,
    val_groups_by_fraction,
)


@st.composite
def manifests(draw):
    """Random manifests: routes with a town and scenario each, a few frames each, rows in any order."""
    count = draw(st.integers(1, 30))
    towns = draw(
        st.lists(
            st.sampled_from(["Town01", "Town12", "Town13", "Town15", None]), min_size=count, max_size=count
        )
    )
    scenarios = draw(
        st.lists(
            st.sampled_from(["Accident", "ControlLoss", "YieldToEmergencyVehicle"]),
            min_size=count,
            max_size=count,
        )
    )
    frames = draw(st.lists(st.integers(1, 6), min_size=count, max_size=count))
    rows = [
        {
            "route": f"{scenarios[r]}/{towns[r]}_Rep0_{r}",
            "town": towns[r],
            "scenario": scenarios[r],
            "frame": f,
        }
        for r in range(count)
        for f in range(frames[r])
    ]
    order = draw(st.permutations(range(len(rows))))
    return pl.DataFrame(
        [rows[i] for i in order],
        schema={"route": pl.String, "town": pl.String, "scenario": pl.String, "frame": pl.Int32},
    )


def val_of(frame: pl.DataFrame, by: str) -> set:
    return set(frame.filter(pl.col("split") == "val")[by].fill_null("(none)"))


@given(
    frame=manifests(),
    by=st.sampled_from(["route", "town", "scenario"]),
    fraction=st.floats(0, 1),
    seed=st.integers(0, 2**32),
)
def test_no_route_is_in_two_splits_and_the_fraction_is_within_one_group(frame, by, fraction, seed):
    out, chosen = assign_splits(frame, by, val_fraction=fraction, seed=seed)
    assert out.height == frame.height and out["split"].null_count() == 0
    assert out.select(pl.col("split").n_unique().over("route").max()).item() == 1
    groups = frame[by].fill_null("(none)").n_unique()
    assert abs(len(chosen) - fraction * groups) <= 1
    # whole groups: every group is entirely on one side
    assert out.group_by(pl.col(by).fill_null("(none)")).agg(pl.col("split").n_unique())["split"].max() == 1
    assert val_of(out, by) == set(chosen)
    # the same split whatever the row order
    shuffled, again = assign_splits(
        frame.sample(fraction=1.0, shuffle=True, seed=1), by, val_fraction=fraction, seed=seed
    )
    assert again == chosen
    assert out.sort("route", "frame").equals(shuffled.sort("route", "frame"))


def test_fraction_bounds_and_determinism():
    groups = [f"g{i}" for i in range(20)]
    assert len(val_groups_by_fraction(groups, 0.25, 0)) == 5
    assert val_groups_by_fraction(groups, 0.25, 0) == val_groups_by_fraction(list(reversed(groups)), 0.25, 0)
    assert val_groups_by_fraction(groups, 0.25, 0) != val_groups_by_fraction(groups, 0.25, 1)
    assert len(val_groups_by_fraction(groups, 0.01, 0)) == 1  # a positive fraction gives val something
    assert len(val_groups_by_fraction(groups, 0.99, 0)) == 19  # and train keeps something
    assert val_groups_by_fraction(groups, 0.0, 0) == []
    assert len(val_groups_by_fraction(groups, 1.0, 0)) == 20


def test_named_groups_and_unknown_names():
    frame = pl.DataFrame(
        {
            "route": ["a/1", "a/1", "b/2", "c/3"],
            "town": ["Town13", "Town13", "Town12", "Town13"],
            "frame": [0, 1, 0, 0],
        }
    )
    out, chosen = assign_splits(frame, "town", val=["Town13"])
    assert out["split"].to_list() == ["val", "val", "train", "val"] and chosen == ["Town13"]
    with pytest.raises(UnknownGroupError, match="Town99.*known: Town12, Town13"):
        assign_splits(frame, "town", val=["Town99"])


def manifest(tmp_path, name, routes):
    frame = pl.DataFrame(
        {
            "route": [r for r, n in routes for _ in range(n)],
            "frame": [f for _, n in routes for f in range(n)],
        },
        schema={"route": pl.String, "frame": pl.Int32},
    ).with_columns(town=pl.lit("Town01"), scenario=pl.lit("S"))
    return write_manifest(frame, tmp_path / name, {"schema_version": 1, "lineage": []})


def test_split_file_records_lineage_and_keeps_rows(tmp_path):
    from datacur.manifest import read_metadata

    path = manifest(tmp_path, "m.parquet", [("r1", 3), ("r2", 2), ("r3", 4)])
    result = split_manifest_file(path, by="route", val=["r2"])
    assert result.output == tmp_path / "m.split.parquet"
    assert result.rows == {"train": 7, "val": 2} and result.routes == {"train": 2, "val": 1}
    step = read_metadata(result.output)["lineage"][-1]
    assert step["command"] == "split" and step["parameters"]["val"] == ["r2"] and step["rows_out"] == 9
    assert "val routes: r2" in result.format()
    assert result.format().splitlines()[:3] == [  # by route: one column of routes, not two
        "split    routes         rows   share",
        "train         2            7   77.8%",
        "val           1            2   22.2%",
    ]
    by_town = split_manifest_file(path, by="town", val=["Town01"], output=tmp_path / "t.parquet")
    assert by_town.format().splitlines()[0] == "split       towns   routes         rows   share"
    rows = pl.read_parquet(result.output)
    assert rows.select("route", "frame").equals(pl.read_parquet(path).select("route", "frame"))


def test_overlap_counts_shared_routes_and_frames(tmp_path):
    a = manifest(tmp_path, "a.parquet", [("r1", 3), ("r2", 2)])
    b = manifest(tmp_path, "b.parquet", [("r2", 5), ("r3", 1)])
    c = manifest(tmp_path, "c.parquet", [("r4", 1)])
    result = overlap_manifests(a, b)
    assert result.overlaps and result.shared_routes == ("r2",) and result.shared_frames == 2
    assert result.routes == (2, 2) and result.frames == (5, 6)
    assert not overlap_manifests(a, c).overlaps and "no overlap" in overlap_manifests(a, c).format()
