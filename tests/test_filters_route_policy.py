"""Route policies: TF++'s rule, rule by rule, and the other policies."""

import polars as pl
import pytest
from factories import manifest, route_rows

from datacur.errors import ManifestError, PluginError
from datacur.filters.route_policy import FAILED_STATUSES, FILTER, policy_reason, route_policy_reasons


def reasons(policy: str = "tfpp", **routes) -> dict[str, str | None]:
    frame = manifest(*[route_rows(f"S/{name}", frames=2, **columns) for name, columns in routes.items()])
    table = route_policy_reasons(frame, policy)
    assert table.columns == ["route", "drop_reason"] and table.height == len(routes)
    return {route.split("/")[1]: reason for route, reason in table.rows()}


def test_tfpp_rules_one_by_one():
    got = reasons(
        perfect={},
        FAILED_Town12_Rep0_a={},
        no_results={"route_status": None, "route_score": None},
        no_score={"route_score": None},
        collision={"route_status": "Completed", "route_score": 60.0, "num_infractions": 1},
        min_speed_only={
            "route_status": "Completed",
            "route_score": 70.0,
            "num_infractions": 2,
            "infractions_min_speed_infractions": 2,
        },
        min_speed_and_more={
            "route_score": 70.0,
            "num_infractions": 3,
            "infractions_min_speed_infractions": 2,
        },
        unknown_counts={"route_score": 99.0, "num_infractions": None},
        crashed_full_score={"route_status": "Failed - Agent crashed", "route_score": 100.0},
        timed_out_full_score={"route_status": "Failed - Agent timed out", "route_score": 100.0},
        failed_no_infractions={"route_status": "Failed", "route_score": 0.0},
        infractions_at_100={"route_status": "Completed", "route_score": 100.0, "num_infractions": 4},
    )
    assert got == {
        "perfect": None,
        "FAILED_Town12_Rep0_a": "failed_folder",
        "no_results": "no_results",
        "no_score": "no_results",
        "collision": "infractions",
        "min_speed_only": None,
        "min_speed_and_more": "infractions",
        "unknown_counts": "infractions",
        "crashed_full_score": "failed_status",
        "failed_no_infractions": "failed_status",  # score < 100 but no infraction: rule 4 drops it
        "timed_out_full_score": None,  # not one of TF++'s four statuses, and the score is 100
        "infractions_at_100": None,  # the infraction rule needs a score below 100
    }


@pytest.mark.parametrize("status", FAILED_STATUSES)
def test_each_failed_status_drops(status):
    assert reasons(r={"route_status": status}) == {"r": "failed_status"}


def test_first_rule_in_order_names_the_drop():
    got = reasons(
        FAILED_x={"route_status": None, "route_score": None},
        y={"route_status": "Failed", "route_score": 0.0, "num_infractions": 1},
    )
    assert got == {"FAILED_x": "failed_folder", "y": "infractions"}


def test_only_the_route_folder_name_counts_for_failed():
    frame = manifest(route_rows("FAILED_scenario/Town12_Rep0_a", frames=1))
    assert route_policy_reasons(frame)["drop_reason"].to_list() == [None]


def test_failed_folder_is_the_last_part_of_the_route_starting_with_failed():
    # The rule as TF++ states it (split at "/", the last part starts with FAILED_), on routes where
    # the word occurs elsewhere, twice, at the end, or not at all; the filter's expression agrees.
    routes = [
        "FAILED_a",
        "S/FAILED_Town12_Rep0_a",
        "FAILED_S/Town12",
        "S/xFAILED_a",
        "S/FAILED_",
        "S/FAILED_a/",
        "FAILED_S/FAILED_b",
        "A/B/C/FAILED_d",
        "S/FAILED",
        "S/failed_a",
        "",
        None,
    ]
    rule = pl.col("route").str.split("/").list.last().str.starts_with("FAILED_").fill_null(False)
    frame = pl.DataFrame(
        {"route": routes, "route_status": "Perfect", "route_score": 100.0, "num_infractions": 0},
        schema_overrides={"route": pl.String},
    ).with_columns(infractions_min_speed_infractions=pl.lit(0))
    expected = frame.select(rule)["route"].to_list()
    got = frame.select(policy_reason("tfpp") == "failed_folder").fill_null(False).to_series().to_list()
    assert got == expected
    assert expected == [True, True, False, False, True, False, True, True, False, False, False, False]


def test_other_policies():
    routes = {
        "perfect": {},
        "completed": {"route_status": "Completed", "route_score": 50.0, "num_infractions": 1},
        "partial": {"route_status": "Failed - Agent got blocked", "route_completion": 99.9},
        "missing": {"route_status": None, "route_score": None, "route_completion": None},
    }
    assert reasons("all", **routes) == dict.fromkeys(routes)
    assert reasons("perfect", **routes) == {
        "perfect": None,
        "completed": "not_perfect",
        "partial": "not_perfect",
        "missing": "not_perfect",
    }
    assert reasons("completed", **routes) == {
        "perfect": None,
        "completed": None,
        "partial": "incomplete",
        "missing": "incomplete",
    }


def test_one_row_per_route_in_order_of_appearance():
    frame = manifest(route_rows("S/b", frames=3), route_rows("S/a", frames=2, route_status="Failed"))
    frame = frame[[0, 3, 1, 4, 2]]
    assert route_policy_reasons(frame).rows() == [("S/b", None), ("S/a", "failed_status")]


def test_filter_drops_every_row_of_a_dropped_route():
    frame = manifest(route_rows("S/a", frames=3), route_rows("S/FAILED_b", frames=2))
    params = FILTER.parse_params({})
    result = FILTER.apply(frame, params, 0)
    out = frame.select(result.keep.alias("keep"), result.reason.alias("reason"))
    assert out["keep"].to_list() == [True, True, True, False, False]
    assert out["reason"].to_list()[3:] == ["failed_folder"] * 2


def test_required_columns_depend_on_the_policy():
    assert FILTER.required_columns(FILTER.parse_params({"policy": "completed"})) == [
        "route",
        "route_completion",
    ]
    assert "infractions_min_speed_infractions" in FILTER.required_columns(FILTER.parse_params({}))
    frame = manifest(route_rows(frames=1)).drop("num_infractions")
    with pytest.raises(ManifestError, match="num_infractions"):
        route_policy_reasons(frame)
    assert route_policy_reasons(frame, "perfect").height == 1


def test_unknown_policy():
    with pytest.raises(PluginError, match="tfpp, all, perfect, completed"):
        FILTER.parse_params({"policy": "best"})
    with pytest.raises(PluginError, match="unknown route policy"):
        route_policy_reasons(manifest(route_rows(frames=1)), "best")


def test_empty_manifest():
    assert route_policy_reasons(manifest(route_rows(frames=0))).schema == pl.Schema(
        {"route": pl.String, "drop_reason": pl.String}
    )
