"""datacur.metrics: the formulas against the paper's numbers, each input kind, groupings, both formulas."""

from __future__ import annotations

import json
import math
from pathlib import Path

import polars as pl
import pytest
from factories import results, write_route

import datacur
from datacur.errors import DatacurError
from datacur.indexing import index_dataset
from datacur.manifest import read_metadata
from datacur.metrics import (
    MetricsError,
    base_penalties,
    compute_metrics,
    early_termination,
    group_metrics,
    infraction_coefficient,
    route_metrics,
    stop_threshold,
)

DATA = Path(__file__).resolve().parent / "data" / "leaderboard"
CHECKPOINT = DATA / "checkpoint.json"
MERGED = DATA / "merged.json"


def _route(result, route_id: str) -> dict:
    rows = result.routes.filter(pl.col("route") == route_id).to_dicts()
    assert len(rows) == 1
    return rows[0]


# --- the formulas ---------------------------------------------------------------------------------


def test_early_termination_reproduces_the_paper():
    x_max, ds_max = early_termination(10.295, 0.43)
    assert x_max == pytest.approx(0.115, abs=5e-4)
    assert x_max * 10.295 == pytest.approx(1.18, abs=0.01)  # stop after about 1.18 km
    assert ds_max == pytest.approx(-100 / (10.295 * math.e * math.log(0.43)))
    assert ds_max == pytest.approx(100 * x_max * 0.43 ** (x_max * 10.295))  # DS(x) at its optimum
    assert stop_threshold(10.295) == pytest.approx(0.907, abs=5e-4)


def test_early_termination_is_capped_at_the_whole_route():
    assert early_termination(10.295, 1.0) == (1.0, 100.0)
    x_max, ds_max = early_termination(1.0, 0.9)  # 0.9 > e^-1: finishing pays
    assert x_max == 1.0
    assert ds_max == pytest.approx(90.0)
    with pytest.raises(ValueError):
        early_termination(0.0, 0.5)
    with pytest.raises(ValueError):
        early_termination(1.0, 0.0)


def test_infraction_coefficient():
    assert infraction_coefficient({"red_light": 2}, 4.0) == pytest.approx(0.7**0.5)
    counts = {"collisions_pedestrian": 1, "stop_infraction": 1, "yield_emergency_vehicle_infractions": 1}
    assert infraction_coefficient(counts, 1.0) == pytest.approx(0.5 * 0.8 * 0.7)  # stop 0.8, yield 0.7
    # min-speed and outside-lanes are not in I
    assert infraction_coefficient({"min_speed_infractions": 5, "outside_route_lanes": 3}, 2.0) == 1.0
    assert infraction_coefficient({"red_light": 1}, 0.0) is None
    assert infraction_coefficient({"red_light": 1}, None) is None
    assert infraction_coefficient({"collisions_vehicle": 1}, 1.0, penalty_scale=0.2) == pytest.approx(0.12)
    assert infraction_coefficient({"collisions_vehicle": 2}, 2.0, formula="lb2.1") == pytest.approx(1 / 1.7)


def test_penalty_scale_multiplies_each_base_penalty():
    scaled = base_penalties("lb2.0", 0.2)
    assert scaled["collisions_pedestrian"] == pytest.approx(0.1)
    assert scaled["collisions_vehicle"] == pytest.approx(0.12)
    assert scaled["stop_infraction"] == pytest.approx(0.16)
    assert base_penalties("lb2.1", 2.0)["stop_infraction"] == pytest.approx(0.5)
    with pytest.raises(MetricsError, match="above 1"):
        base_penalties("lb2.0", 2.0)
    with pytest.raises(MetricsError, match="> 0"):
        base_penalties("lb2.0", 0.0)
    with pytest.raises(MetricsError, match="unknown formula"):
        base_penalties("lb3.0")


# --- a leaderboard checkpoint ----------------------------------------------------------------------


def test_checkpoint_routes_recomputed_and_recorded_side_by_side():
    result = compute_metrics([CHECKPOINT])
    assert result.routes.height == 4
    first = _route(result, "RouteScenario_0_rep0")
    assert first["is"] == pytest.approx(0.6 * 0.7 * (1 - 0.3 * 0.2) * 0.95)  # = 0.37506
    assert first["is_recorded"] == 0.37506 and first["is_mismatch"] is False
    assert first["ds"] == pytest.approx(37.506) and first["ds_mismatch"] is False
    assert first["km"] == pytest.approx(2.0)
    assert first["per_km_red_light"] == pytest.approx(0.5)
    assert first["per_km_min_speed_infractions"] == pytest.approx(0.5)
    assert first["coefficient"] == pytest.approx(math.sqrt(0.6 * 0.7))
    assert first["ds_norm"] == pytest.approx(100 * math.sqrt(0.42))
    blocked = _route(result, "RouteScenario_1_rep0")
    assert blocked["km"] == pytest.approx(2.0)  # 50% of 4 km
    assert blocked["is"] == pytest.approx(0.64) and blocked["coefficient"] == pytest.approx(0.8)
    assert blocked["ds_norm"] == pytest.approx(40.0)
    x_max, ds_max = early_termination(4.0, 0.8)
    assert blocked["x_max"] == pytest.approx(x_max) and blocked["ds_max"] == pytest.approx(ds_max)
    assert blocked["stop_pays"] is False  # 0.8 > e^(-1/4) = 0.7788: finishing pays
    assert blocked["stop_pays"] == (stop_threshold(4.0) > 0.8)


def test_zero_km_leaves_the_coefficient_null():
    never = _route(compute_metrics([CHECKPOINT]), "RouteScenario_2_rep0")
    assert never["km"] == 0.0
    assert never["coefficient"] is None and never["ds_norm"] is None and never["per_km_red_light"] is None
    assert never["is"] == 1.0 and never["is_mismatch"] is False


def test_a_recorded_score_that_ignores_an_infraction_is_a_mismatch():
    result = compute_metrics([CHECKPOINT])
    wrong = _route(result, "RouteScenario_3_rep0")
    assert wrong["is"] == pytest.approx(0.65) and wrong["is_recorded"] == 1.0
    assert wrong["is_mismatch"] is True and wrong["ds_mismatch"] is True
    assert result.mismatches == 1
    summary = result.summary.to_dicts()[0]
    assert summary["is_mismatches"] == 1
    assert "RouteScenario_3_rep0" in result.format()
    assert "score check: 1 of 4 routes differ" in result.format()


def test_means_and_pooled_values():
    summary = compute_metrics([CHECKPOINT]).summary.to_dicts()[0]
    assert summary["routes"] == 4
    assert summary["rc_mean"] == pytest.approx(62.5)
    assert summary["ds_recorded_mean"] == pytest.approx((37.506 + 32.0 + 0.0 + 100.0) / 4)
    assert summary["ds_mean"] == pytest.approx((37.506 + 32.0 + 0.0 + 65.0) / 4)
    assert summary["km_total"] == pytest.approx(5.0)
    assert summary["route_length_km_total"] == pytest.approx(10.0)
    assert summary["rc_pooled"] == pytest.approx(50.0)
    log = (math.log(0.6) + math.log(0.7) + 2 * math.log(0.8) + math.log(0.65)) / 5.0
    assert summary["coefficient_pooled"] == pytest.approx(math.exp(log))
    assert summary["ds_norm_pooled"] == pytest.approx(50.0 * math.exp(log))
    x_max, ds_max = early_termination(2.5, math.exp(log))  # the mean route length, 10 km / 4
    assert summary["x_max"] == pytest.approx(x_max) and summary["ds_max"] == pytest.approx(ds_max)
    # the mean I leaves out the 0 km route (its I is undefined)
    assert summary["coefficient_mean"] == pytest.approx((math.sqrt(0.42) + 0.8 + 0.65) / 3)


def test_penalty_scale_changes_i_and_ds_norm_only():
    plain, scaled = compute_metrics([CHECKPOINT]), compute_metrics([CHECKPOINT], penalty_scale=0.2)
    first = _route(scaled, "RouteScenario_0_rep0")
    assert first["coefficient"] == pytest.approx(math.sqrt(0.12 * 0.14))
    assert first["is"] == _route(plain, "RouteScenario_0_rep0")["is"]


def test_formula_lb21():
    result = compute_metrics([CHECKPOINT], formula="lb2.1")
    first = _route(result, "RouteScenario_0_rep0")
    assert first["is"] == pytest.approx(0.95 / (1 + 0.7 + 0.4 + 0.4 * (1 - 0.8)))
    assert first["is_mismatch"] is True  # the record was scored by Leaderboard 2.0
    assert first["coefficient"] == pytest.approx(1 / (1 + (0.7 + 0.4) / 2))
    blocked = _route(result, "RouteScenario_1_rep0")
    assert blocked["is"] == pytest.approx(1 / 1.5)
    assert blocked["x_max"] == 1.0 and blocked["stop_pays"] is False  # stopping early never pays
    assert blocked["ds_max"] == pytest.approx(100 / (1 + (1 / 0.8 - 1) * 4.0))
    text = result.format()
    assert "formula lb2.1" in text and "never pays" in text
    assert json.loads(result.to_json())["formula"] == "lb2.1"


def test_records_without_route_length_give_null_distance_metrics(tmp_path):
    document = json.loads(CHECKPOINT.read_text())
    for record in document["_checkpoint"]["records"]:
        record["meta"].pop("route_length")
    path = tmp_path / "no_length.json"
    path.write_text(json.dumps(document))
    result = compute_metrics([path])
    first = _route(result, "RouteScenario_0_rep0")
    assert first["km"] is None and first["coefficient"] is None and first["x_max"] is None
    assert first["is"] == pytest.approx(0.37506)  # needs no length
    assert any("lack meta.route_length" in note for note in result.notes)
    assert result.summary["coefficient_pooled"].item() is None
    assert "early termination: needs route lengths" in result.format()


def test_not_a_checkpoint_names_the_file(tmp_path):
    path = tmp_path / "other.json"
    path.write_text(json.dumps({"records": []}))
    with pytest.raises(DatacurError, match="other.json: not a leaderboard checkpoint"):
        compute_metrics([path])
    broken = tmp_path / "broken.json"
    broken.write_text("{not json")
    with pytest.raises(DatacurError, match="broken.json: not a leaderboard checkpoint"):
        compute_metrics([broken])
    bad_record = tmp_path / "bad_record.json"
    bad_record.write_text(json.dumps({"_checkpoint": {"records": [3]}}))
    with pytest.raises(DatacurError, match="bad_record.json: record 0"):
        compute_metrics([bad_record])


def test_bad_options():
    with pytest.raises(MetricsError, match="grouping"):
        compute_metrics([CHECKPOINT], by="weather")
    with pytest.raises(MetricsError, match="formula"):
        compute_metrics([CHECKPOINT], formula="lb1.0")


# --- Bench2Drive merged.json ------------------------------------------------------------------------


def test_bench2drive_merged_json_groups_and_min_speed_rule(tmp_path):
    result = compute_metrics([MERGED], by="scenario")
    assert result.sources[0]["kind"] == "bench2drive"
    assert result.mismatches == 0  # Bench2Drive's leaderboard leaves min-speed out of IS
    assert any("Bench2Drive" in note for note in result.notes)
    groups = {row["scenario"]: row for row in result.groups.to_dicts()}
    assert set(groups) == {"HazardAtSideLane", "ParkingExit"}
    hazard = groups["HazardAtSideLane"]
    assert hazard["routes"] == 2
    assert hazard["km_total"] == pytest.approx(0.25 + 0.2)
    assert hazard["coefficient_pooled"] == pytest.approx(math.exp((math.log(0.7) + math.log(0.6)) / 0.45))
    assert hazard["ds_recorded_mean"] == pytest.approx(47.0)
    towns = compute_metrics([MERGED], by="town").groups
    assert towns.sort("town")["routes"].to_list() == [2, 1]
    # the same records in a plain Leaderboard 2.0 checkpoint: min-speed counts, the record differs
    document = json.loads(MERGED.read_text())
    plain = {"_checkpoint": {"records": document["_checkpoint"]["records"]}, "entry_status": "Finished"}
    for record in plain["_checkpoint"]["records"]:
        record.pop("town_name")
    path = tmp_path / "plain.json"
    path.write_text(json.dumps(plain))
    other = compute_metrics([path])
    assert other.sources[0]["kind"] == "leaderboard"
    assert _route(other, "RouteScenario_2273_rep0")["is"] == pytest.approx(0.7 * 0.85)
    assert other.mismatches == 1


def test_several_inputs_are_one_table():
    result = compute_metrics([CHECKPOINT, MERGED])
    assert result.routes.height == 7
    assert set(result.routes["source_kind"]) == {"leaderboard", "bench2drive"}
    assert result.summary["routes"].item() == 7


# --- a dataset root and a manifest ------------------------------------------------------------------


def _dataset(root: Path) -> Path:
    write_route(root, "Accident/Town12_Rep0_10_route0_01_01_00_00_00", results=results())
    crashed = results("Completed", 60.0, collisions_vehicle=1)
    write_route(root, "Accident/Town13_Rep0_11_route1_01_01_00_00_00", results=crashed)
    blocked = results("Failed - Agent got blocked", 35.0, red_light=1)
    blocked["scores"] = {"score_route": 50.0, "score_penalty": 0.7, "score_composed": 35.0}
    write_route(root, "ParkingExit/Town12_Rep0_12_route2_01_01_00_00_00", results=blocked)
    write_route(root, "ParkingExit/Town12_Rep0_13_route3_01_01_00_00_00")  # no results.json.gz
    return root


def test_dataset_root(tmp_path):
    root = _dataset(tmp_path / "data")
    result = compute_metrics([root], by="town")
    assert result.routes.height == 3
    assert result.mismatches == 0
    crashed = _route(result, "Accident/Town13_Rep0_11_route1_01_01_00_00_00")
    assert crashed["scenario"] == "Accident" and crashed["town"] == "Town13"
    assert crashed["km"] == pytest.approx(0.1)  # results(): route_length 100 m
    assert crashed["coefficient"] == pytest.approx(0.6**10)
    blocked = _route(result, "ParkingExit/Town12_Rep0_12_route2_01_01_00_00_00")
    assert blocked["km"] == pytest.approx(0.05) and blocked["is"] == pytest.approx(0.7)
    assert {row["town"]: row["routes"] for row in result.groups.to_dicts()} == {"Town12": 2, "Town13": 1}
    assert any("1 route without a results record is left out" in note for note in result.notes)


def test_a_folder_without_results_is_an_error(tmp_path):
    write_route(tmp_path, "Accident/Town12_Rep0_10_route0_01_01_00_00_00")
    with pytest.raises(MetricsError, match="no readable results.json.gz"):
        compute_metrics([tmp_path])


def test_synthetic_dataset_scores_agree_with_its_records(tmp_path):
    datacur.synthesize(tmp_path / "synth", routes=16, seed=3)
    result = compute_metrics([tmp_path / "synth"])
    assert result.routes.height >= 10
    assert result.mismatches == 0  # min-speed percentages parsed from the messages
    assert result.routes["km"].null_count() == 0
    assert result.routes.filter(pl.col("n_min_speed_infractions") > 0).height > 0


def test_manifest_routes_table(tmp_path):
    root = _dataset(tmp_path / "data")
    manifest = tmp_path / "m.parquet"
    index_dataset([root], manifest, workers=1)
    result = compute_metrics([manifest], by="scenario")
    assert result.routes.height == 3 and result.sources[0]["kind"] == "manifest"
    crashed = _route(result, "Accident/Town13_Rep0_11_route1_01_01_00_00_00")
    assert crashed["is"] == pytest.approx(0.6) and crashed["is_mismatch"] is False
    # the routes table keeps meta.route_length (100 m), so km and I are as from the dataset root
    assert crashed["km"] == pytest.approx(0.1)
    assert crashed["coefficient"] == pytest.approx(0.6**10)
    assert not any("route_length" in note for note in result.notes)
    # the library call the report uses: the metadata's routes table straight in
    table = route_metrics(read_metadata(manifest)["routes"])
    assert table.height == 3 and table["is"].to_list() == result.routes["is"].to_list()
    overall = group_metrics(table)
    assert overall.height == 1 and overall["routes"].item() == 3
    assert group_metrics(table, "town").height == 2


def test_manifest_entry_with_min_speed_count_has_no_recomputed_is():
    entry = {
        "route": "A/Town12_Rep0_1_x",
        "has_results": True,
        "status": "Completed",
        "score": 80.0,
        "score_route": 100.0,
        "score_penalty": 0.8,
        "infractions": {"min_speed_infractions": 1},
    }
    table = route_metrics([entry, {"route": "B", "has_results": False}])
    assert table.height == 1
    assert table["is"].item() is None and table["is_mismatch"].item() is None


def test_json_is_plain_data():
    document = json.loads(compute_metrics([CHECKPOINT], by="route").to_json())
    assert {"formula", "penalty_scale", "penalties", "by", "inputs", "routes", "groups", "summary"} <= set(
        document
    )
    assert document["groups"] is None and len(document["routes"]) == 4
    assert document["inputs"][0]["entry_status"] == "Finished"
    assert document["penalties"]["stop_infraction"] == 0.8
    assert document["routes"][2]["coefficient"] is None
    assert "min_speed_messages" not in document["routes"][0]
