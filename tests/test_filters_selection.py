"""The simple built-ins: valid, skip-first, stride, and the towns / scenarios / repetitions selections."""

import polars as pl
import pytest
from test_filters_frames import manifest, route_rows

from datacur.errors import PluginError
from datacur.plugins import FILTERS, load_plugin


def kept(name: str, frame: pl.DataFrame, **params) -> tuple[list, list]:
    """(kept frame indices or routes, reason words of the dropped rows) for filter `name`."""
    plugin = load_plugin(FILTERS, name)
    result = plugin.apply(frame, plugin.parse_params(params), 0)
    out = frame.with_columns(
        pl.lit(result.keep).alias("_keep")
        if not isinstance(result.keep, pl.Expr)
        else result.keep.alias("_keep"),
        (pl.lit(result.reason) if isinstance(result.reason, str) else result.reason).alias("_reason"),
    )
    return out.filter("_keep"), out.filter(~pl.col("_keep"))["_reason"].to_list()


def test_valid_drops_invalid_and_unknown_rows():
    frame = manifest(route_rows(frames=4, valid=[True, False, None, True]))
    rows, why = kept("valid", frame)
    assert rows["frame"].to_list() == [0, 3]
    assert why == ["invalid", "invalid"]


def test_skip_first_is_by_frame_index():
    frame = manifest(route_rows(frames=[3, 9, 10, 11, 25]))
    rows, why = kept("skip-first", frame)
    assert rows["frame"].to_list() == [10, 11, 25]
    assert why == ["skip_window"] * 2
    assert kept("skip-first", frame, frames=0)[0].height == 5
    assert kept("skip-first", frame, frames="12")[0]["frame"].to_list() == [25]


def test_skip_first_refuses_negative_counts():
    with pytest.raises(PluginError, match="below the minimum"):
        load_plugin(FILTERS, "skip-first").parse_params({"frames": -1})


def test_stride():
    frame = manifest(route_rows(frames=10))
    assert kept("stride", frame)[0]["frame"].to_list() == [0, 2, 4, 6, 8]
    rows, why = kept("stride", frame, step=3, offset=1)
    assert rows["frame"].to_list() == [1, 4, 7]
    assert set(why) == {"stride"}
    with pytest.raises(PluginError, match="step"):
        load_plugin(FILTERS, "stride").parse_params({"step": 0})


def selection_frame() -> pl.DataFrame:
    return manifest(
        route_rows("Accident/Town12_Rep0_a", frames=1),
        route_rows("Accident/Town13_Rep1_b", frames=1),
        route_rows("noScenarios/Town10HD_Rep2_c", frames=1),
        route_rows("noScenarios/x", frames=1),  # no town, no repetition in the name
    )


def test_towns_exclude_withholds_town13():
    rows, why = kept("towns", selection_frame(), exclude="Town13")
    assert rows["town"].to_list() == ["Town12", "Town10HD", None]
    assert why == ["excluded"]


def test_towns_include_list_and_both():
    rows, why = kept("towns", selection_frame(), include=["Town12", "Town13"])
    assert rows["town"].to_list() == ["Town12", "Town13"]
    assert why == ["not_included", "not_included"]
    rows, why = kept("towns", selection_frame(), include="Town12,Town13", exclude=["Town13"])
    assert rows["town"].to_list() == ["Town12"]
    assert sorted(why) == ["excluded", "not_included", "not_included"]


def test_scenarios():
    rows, _ = kept("scenarios", selection_frame(), include=["noScenarios"])
    assert rows["route"].to_list() == ["noScenarios/Town10HD_Rep2_c", "noScenarios/x"]


def test_repetitions_are_integers():
    rows, _ = kept("repetitions", selection_frame(), include="0,2")
    assert rows["repetition"].to_list() == [0, 2]
    rows, _ = kept("repetitions", selection_frame(), exclude=[1])
    assert rows["repetition"].to_list() == [0, 2, None]
    with pytest.raises(PluginError, match="expected an integer"):
        load_plugin(FILTERS, "repetitions").parse_params({"include": "zero"})


@pytest.mark.parametrize("name", ["towns", "scenarios", "repetitions"])
def test_selection_needs_a_list(name):
    with pytest.raises(PluginError, match="needs include= or exclude="):
        load_plugin(FILTERS, name).parse_params({})
