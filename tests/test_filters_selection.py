"""The simple built-ins: valid, skip-first, stride, and the towns / scenarios / repetitions selections."""

import polars as pl
import pytest
from factories import manifest, route_rows

from datacur.errors import PluginError
from datacur.filters.base import UnknownValueError, closest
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
    with pytest.raises(PluginError, match="expected an integer, got 'zero'$"):
        load_plugin(FILTERS, "repetitions").parse_params({"include": "zero"})
    with pytest.raises(PluginError, match=r"expected an integer, got 'Town13' \(did you mean 13\?\)$"):
        load_plugin(FILTERS, "tfpp-routes").parse_params({"val_towns": "Town13"})


@pytest.mark.parametrize("name", ["towns", "scenarios", "repetitions"])
def test_selection_needs_a_list(name):
    with pytest.raises(PluginError, match="needs include= or exclude="):
        load_plugin(FILTERS, name).parse_params({})


@pytest.mark.parametrize(
    ("name", "params", "unknown", "hint"),
    [
        ("towns", {"exclude": "town13"}, "'town13'", "did you mean 'Town13'?"),  # case first
        ("towns", {"include": "Town12,Twon13"}, "'Twon13'", "did you mean 'Town13'?"),
        ("scenarios", {"include": "acident"}, "'acident'", "did you mean 'Accident'?"),
        ("scenarios", {"exclude": "NOSCENARIOS"}, "'NOSCENARIOS'", "did you mean 'noScenarios'?"),
        ("repetitions", {"include": "0,7"}, "include=7", None),
        ("repetitions", {"exclude": "5"}, "exclude=5", None),
    ],
)
def test_values_the_manifest_lacks_are_refused_with_a_did_you_mean(name, params, unknown, hint):
    with pytest.raises(UnknownValueError) as caught:
        kept(name, selection_frame(), **params)
    message = str(caught.value)
    assert message.startswith(f"filter {name!r}: {name} not in the manifest: ")
    assert unknown in message
    assert (hint in message) if hint else ("did you mean" not in message)
    known = {
        "towns": "the manifest's towns: Town10HD, Town12, Town13 ",
        "scenarios": "the manifest's scenarios: Accident, noScenarios ",
        "repetitions": "the manifest's repetitions: 0, 1, 2 ",
    }[name]
    assert known in message and "strict=false" in message
    assert isinstance(caught.value, PluginError)  # still a datacur error for library callers


def test_unknown_value_error_names_each_parameter_and_the_values():
    with pytest.raises(UnknownValueError) as caught:
        kept("towns", selection_frame(), include="Town12,town12,Town99", exclude="Town13,x")
    message = str(caught.value)
    assert "include='town12' (did you mean 'Town12'?), 'Town99'; exclude='x'" in message
    assert caught.value.unknown == ["Town99", "town12", "x"]
    assert caught.value.known == ["Town10HD", "Town12", "Town13"]


def test_strict_false_allows_values_the_manifest_lacks():
    rows, why = kept("towns", selection_frame(), exclude="Town13,Town99", strict="false")
    assert rows["town"].to_list() == ["Town12", "Town10HD", None] and why == ["excluded"]
    rows, _ = kept("repetitions", selection_frame(), include="7", strict=False)
    assert rows.height == 0


def test_an_empty_manifest_or_one_without_values_and_known_values():
    assert kept("towns", selection_frame().head(0), exclude="Town99")[0].height == 0  # nothing to check
    no_towns = selection_frame().with_columns(town=pl.lit(None, pl.String))
    with pytest.raises(UnknownValueError, match="the manifest has no town values"):
        kept("towns", no_towns, exclude="Town13")
    for name, params in [("towns", {"include": "Town12"}), ("repetitions", {"exclude": "1,2"})]:
        kept(name, selection_frame(), **params)  # every listed value is present: no error


def test_closest_prefers_a_case_insensitive_match_then_difflib():
    known = ["Town01", "Town12", "Town13", "Town10HD"]
    assert closest("town13", known) == "Town13"
    assert closest("TOWN10hd", known) == "Town10HD"
    assert closest("Twon12", known) == "Town12"
    assert closest("Town99", known) is None and closest("xyz", known) is None
    assert closest(7, [0, 1, 2]) is None and closest(1, [0, 1, 2]) == 1
