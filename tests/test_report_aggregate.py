"""Unit tests of the report's aggregations, on small frames built in memory with known answers."""

from __future__ import annotations

import numpy as np
import polars as pl
import pyarrow as pa
import pytest

from datacur.labels import SPEED_CLASSES
from datacur.manifest import new_metadata, write_manifest
from datacur.report import aggregate, changes

SCENARIOS = (
    "Accident",
    "HighwayCutIn",
    "SignalizedJunctionLeftTurn",
    "noScenarios",
    "ParkingExit",
    "YieldToEmergencyVehicle",
)
TOWNS = ("Town12", "Town13", "Town15", "Town03")
STATUSES = ("Perfect", "Perfect", "Completed", "Failed - Agent timed out", "Failed - Simulation crashed")


def manifest_frame(
    routes: int = 12, frames: int = 80, seed: int = 0, invalid_share: float = 0.02
) -> tuple[pl.DataFrame, dict]:
    """A PDM-Lite-like manifest frame (vectorised, fast at 1M rows) and matching metadata.

    Target speeds are piecewise constant with stops (brake) and checkpoints bend slowly, so the
    label-change share is realistic; a few frames are invalid with an error kind.
    """
    rng = np.random.default_rng(seed)
    route_ids = np.repeat(np.arange(routes), frames)
    frame_index = np.tile(np.arange(frames), routes)
    n = routes * frames
    scenario = np.array(SCENARIOS)[np.arange(routes) % len(SCENARIOS)]
    town = np.array(TOWNS)[(np.arange(routes) // 2) % len(TOWNS)]
    names = np.array(
        [
            f"{s}/{t}_Rep0_{i}_route{i}_01_01_00_00_00"
            for i, (s, t) in enumerate(zip(scenario, town, strict=True))
        ]
    )
    status = np.array(STATUSES)[np.arange(routes) % len(STATUSES)]
    score = np.where(status == "Perfect", 100.0, np.where(status == "Completed", 80.0, 30.0))
    collisions = np.where(status == "Completed", 1, 0)
    # piecewise-constant target speed: a new level every ~12 frames, some at a stop
    segment = rng.integers(0, 1 << 30, size=n) % 12 == 0
    segment[frame_index == 0] = True
    levels = rng.choice(
        [0.0, 3.0, 6.5, 8.0, 11.0, 14.0, 20.0], size=n, p=[0.3, 0.1, 0.2, 0.15, 0.1, 0.05, 0.1]
    )
    segment_id = np.cumsum(segment) - 1
    target = levels[np.flatnonzero(segment)][segment_id]
    brake = target == 0.0
    speed = np.clip(target + rng.normal(0, 0.6, n), 0, None)
    curvature = np.sin(frame_index / 9.0 + route_ids) * 0.01 * (rng.random(n) < 0.6)
    points = 10
    x = np.tile(np.arange(1, points + 1, dtype=float) + 1.5, n)
    y = (curvature[:, None] * (np.arange(1, points + 1) ** 2)[None, :]).ravel()
    flat = np.column_stack([x, y]).ravel()
    checkpoints = pa.ListArray.from_arrays(
        np.arange(0, n * points + 1, points, dtype=np.int32),
        pa.FixedSizeListArray.from_arrays(pa.array(flat), 2),
    )
    valid = rng.random(n) >= invalid_share
    kind = np.where(rng.random(n) < 0.5, "missing_file", "bad_json")
    frame = pl.DataFrame(
        {
            "root": "/data",
            "route": names[route_ids],
            "scenario": scenario[route_ids],
            "town": town[route_ids],
            "repetition": np.zeros(n, dtype=np.int32),
            "frame": frame_index.astype(np.int32),
            "valid": valid,
            "error_kind": kind,
            "speed": speed,
            "target_speed": target,
            "brake": brake,
            "checkpoints": pl.from_arrow(checkpoints),
            "route_status": status[route_ids],
            "route_score": score[route_ids],
            "num_infractions": collisions[route_ids].astype(np.int32),
            "infractions_collisions_vehicle": collisions[route_ids].astype(np.int32),
            "infractions_min_speed_infractions": np.zeros(n, dtype=np.int32),
            "vehicle_hazard": brake & (rng.random(n) < 0.5),
            "light_hazard": brake & (rng.random(n) < 0.3),
            "walker_hazard": np.zeros(n, dtype=bool),
            "stop_sign_hazard": np.zeros(n, dtype=bool),
            "junction": rng.random(n) < 0.2,
            "measurements_path": [
                f"{r}/measurements/{f:04d}.json.gz"
                for r, f in zip(names[route_ids], frame_index, strict=True)
            ]
            if n <= 200_000
            else None,
        }
    )
    frame = frame.with_columns(
        pl.when(pl.col("valid")).then(pl.col("target_speed")).alias("target_speed"),
        pl.when(~pl.col("valid")).then(pl.col("error_kind")).alias("error_kind"),
        pl.when(~pl.col("valid")).then(pl.col("error_kind") + ": broken file").alias("error"),
    )
    route_entries = [
        {
            "route": str(names[i]),
            "root": "/data",
            "scenario": str(scenario[i]),
            "town": str(town[i]),
            "status": str(status[i]),
            "score": float(score[i]),
            "num_infractions": int(collisions[i]),
            "infractions": {"collisions_vehicle": int(collisions[i])},
            "frames": frames,
            "failed_folder": False,
            "error": None,
        }
        for i in range(routes)
    ]
    route_entries.append(
        {
            "route": "Accident/FAILED_Town12_Rep0_99_route99",
            "root": "/data",
            "frames": 0,
            "error": "empty route folder",
        }
    )
    lineage = [{"command": "index", "parameters": {"roots": ["/data"]}, "rows_in": None, "rows_out": n}]
    return frame, new_metadata("pdm-lite", ["/data"], 4.0, route_entries, lineage)


def write_test_manifest(path, **options):
    frame, metadata = manifest_frame(**options)
    write_manifest(frame, path, metadata)
    return path


@pytest.fixture
def sample():
    return manifest_frame()


def test_status_group():
    statuses = pl.Series(
        ["Perfect", "Completed", "Failed - Agent timed out", "Failed", None, "Something else"]
    )
    groups = pl.select(aggregate.status_group(pl.lit(statuses))).to_series().to_list()
    assert groups == ["Perfect", "Completed", "Failed", "Failed", "no results", "other"]


def test_overview_counts(sample):
    frame, metadata = sample
    routes = aggregate.route_table(frame, metadata)
    summary = aggregate.overview(frame, metadata, routes)
    assert summary["frames"] == 12 * 80
    assert summary["valid"] + summary["invalid"] == summary["frames"]
    assert summary["invalid"] == int((~frame["valid"]).sum())
    assert summary["routes"] == 13  # 12 with frames + the empty FAILED_ folder from the metadata
    assert summary["routes_with_frames"] == 12
    assert summary["scenarios"] == len(SCENARIOS)
    assert summary["towns"] == len(TOWNS)
    assert summary["hours"] == pytest.approx(960 / 4.0 / 3600)
    assert summary["disk_bytes"] is None
    assert summary["kind"] == "raw"


def test_disk_bytes_from_a_column_or_metadata():
    frame = pl.DataFrame({"rgb_bytes": [10, 20, None], "lidar_bytes": [1, 2, 3]})
    assert aggregate.disk_bytes(frame, {}) == 36
    assert aggregate.disk_bytes(frame, {"disk_bytes": 5}) == 5


def test_route_table_joins_metadata_and_frames(sample):
    frame, metadata = sample
    routes = aggregate.route_table(frame, metadata)
    empty = routes.filter(pl.col("route").str.contains("FAILED_"))
    assert empty.height == 1
    row = empty.row(0, named=True)
    assert row["frames_in_manifest"] == 0
    assert row["scenario"] == "Accident"  # from the route path
    assert row["town"] == "Town12"
    assert row["failed_folder"] is True
    assert row["status_group"] == "no results"
    assert int(routes["frames_in_manifest"].sum()) == frame.height


def test_route_table_without_metadata_routes(sample):
    frame, metadata = sample
    routes = aggregate.route_table(frame, {**metadata, "routes": []})
    assert routes.height == 12
    assert set(routes["status"]) == set(STATUSES)


def test_status_breakdown_and_infractions(sample):
    frame, metadata = sample
    routes = aggregate.route_table(frame, metadata)
    statuses = dict(aggregate.status_breakdown(routes).select("status", "routes").iter_rows())
    assert statuses == {
        "Perfect": 6,  # routes 0, 1, 5, 6, 10, 11
        "Completed": 2,
        "Failed - Agent timed out": 2,
        "Failed - Simulation crashed": 2,
        "(no results file)": 1,
    }
    infractions = aggregate.infraction_totals(routes)
    assert infractions.row(0, named=True) == {"kind": "collisions_vehicle", "count": 2, "routes": 2}
    assert int(infractions["count"].sum()) == 2


def test_policy_drops_counts_reasons():
    reasons = pl.DataFrame(
        {"route": ["a", "b", "c", "d"], "drop_reason": [None, "no_results", "infractions", "no_results"]}
    )
    drops = aggregate.policy_drops(reasons)
    assert drops.rows() == [("no_results", 2, ["b", "d"]), ("infractions", 1, ["c"])]


def test_scenario_town_counts_sum_to_frames(sample):
    frame, _ = sample
    counts = aggregate.scenario_town_counts(frame)
    assert int(counts["frames"].sum()) == frame.height
    totals = counts.unique("scenario", maintain_order=True)["scenario_frames"].to_list()
    assert totals == sorted(totals, reverse=True)


def test_class_histograms_known_values():
    frame = pl.DataFrame(
        {
            "valid": [True, True, True, True, False],
            "target_speed": [3.0, 4.0, 25.0, 7.0, 5.0],
            "brake": [False, False, False, True, False],
        }
    )
    hist = aggregate.class_histograms(frame)
    assert hist["hard"].to_list() == [1, 2, 0, 0, 0, 0, 0, 1]  # brake -> 0; 3.0 and 4.0 -> 1; 25 -> 7
    assert hist["two_hot"].to_list() == pytest.approx([1.25, 1.75, 0, 0, 0, 0, 0, 1.0])
    assert hist["hard_share"].sum() == pytest.approx(1.0)
    assert hist["two_hot_share"].sum() == pytest.approx(1.0)
    assert hist["speed"].to_list() == list(SPEED_CLASSES)


def test_speed_target_histogram_counts_valid_frames(sample):
    frame, _ = sample
    counts, target_edges, speed_edges = aggregate.speed_target_histogram(frame, bins=20)
    labelled = frame.filter(pl.col("valid") & pl.col("target_speed").is_not_null())
    assert counts.shape == (20, 20)
    assert counts.sum() == labelled.height
    assert target_edges[0] == 0.0 and speed_edges[-1] >= 20.0


def test_flag_rates():
    frame = pl.DataFrame(
        {
            "valid": [True, True, True, False],
            "brake": [True, False, None, True],
            "junction": [True, True, True, True],
        }
    )
    rates = {r["flag"]: r for r in aggregate.flag_rates(frame).iter_rows(named=True)}
    assert set(rates) == {"brake", "junction"}
    assert rates["brake"]["frames"] == 1 and rates["brake"]["known"] == 2
    assert rates["brake"]["share"] == pytest.approx(0.5)
    assert rates["junction"]["share"] == pytest.approx(1.0)


def test_label_problem_counts():
    frame = pl.DataFrame(
        {
            "valid": [True, True, True, True],
            "target_speed": [-1.0, None, 2.0, None],
            "brake": [False, False, False, True],
        }
    )
    assert aggregate.label_problem_counts(frame) == {
        "missing_brake": 0,
        "missing_target_speed": 1,
        "negative_target_speed": 1,
    }


def test_per_scenario_share():
    frame = pl.DataFrame({"scenario": ["a", "a", "b", "b", "b", None]})
    mask = pl.Series([True, False, True, True, True, False])
    table = aggregate.per_scenario_share(frame, mask, "hits")
    assert table.rows() == [("b", 3, 3, 1.0), ("a", 2, 1, 0.5), ("(none)", 1, 0, 0.0)]


def test_lineage_table():
    metadata = {
        "lineage": [
            {"command": "index", "parameters": {"roots": ["/d"]}, "rows_in": None, "rows_out": 10},
            {
                "command": "filter",
                "parameters": {"seed": 0, "filters": [{"name": "valid"}]},
                "rows_in": 10,
                "rows_out": 4,
            },
        ]
    }
    table = aggregate.lineage_table(metadata)
    assert table["command"].to_list() == ["index", "filter"]
    assert table["parameters"][1] == "seed=0, filters=[{name: valid}]"
    assert table["rows_out"].to_list() == [10, 4]
    assert aggregate.lineage_table({}).height == 0


# --- changes ------------------------------------------------------------------------------------


def test_kept_in_matches_rows_of_the_other_manifest():
    base = pl.DataFrame({"route": ["a", "a", "a", "b"], "frame": [0, 1, 2, 0]})
    other = pl.DataFrame({"route": ["a", "b"], "frame": [2, 0]})
    assert changes.kept_in(base, other).to_list() == [False, False, True, True]
    keep_all = pl.DataFrame(
        {"route": ["a", "a", "a", "b"], "frame": [0, 1, 2, 0], "kept": [True, False, False, True]}
    )
    assert changes.kept_in(base, keep_all).to_list() == [True, False, False, True]


def test_kept_share_by_and_by_class():
    base = pl.DataFrame(
        {
            "scenario": ["x", "x", "y", "y"],
            "valid": [True, True, True, False],
            "target_speed": [0.0, 9.0, 9.0, None],
            "brake": [True, False, False, False],
        }
    )
    kept = pl.Series([True, False, True, True])
    assert changes.kept_share_by(base, kept, "scenario").rows() == [("x", 2, 1, 0.5), ("y", 2, 2, 1.0)]
    by_class = changes.kept_share_by_class(base, kept)
    assert by_class["frames"].to_list() == [1, 0, 0, 2, 0, 0, 0, 0]  # 9.0 -> class 3 (10 m/s)
    assert by_class["kept"].to_list() == [1, 0, 0, 1, 0, 0, 0, 0]
    assert by_class["share"][3] == pytest.approx(0.5)


def test_checkpoint_angle_of_the_tenth_point_pads_short_lists():
    frame = pl.DataFrame({"checkpoints": [[[1.0, 1.0]] * 12, [[1.0, 0.0], [0.0, 2.0]], []]})
    angle = frame.select(changes.checkpoint_angle(dtype=frame.schema["checkpoints"]))["checkpoint_angle"]
    assert angle[0] == pytest.approx(45.0)
    assert angle[1] == pytest.approx(90.0)  # fewer than 10 points: the last one
    assert angle[2] is None


def test_timeline_and_example_routes(sample):
    frame, _ = sample
    examples = changes.example_routes(frame, 3)
    assert len(examples) == 3
    scenarios = {frame.filter(pl.col("route") == e["route"])["scenario"][0] for e in examples}
    assert len(scenarios) == 3  # one per scenario
    mask = pl.Series(np.zeros(frame.height, dtype=bool))
    line = changes.timeline(frame, examples[0], mask, None)
    assert line.height == 80
    assert line["frame"].to_list() == list(range(80))
    braking = frame.filter((pl.col("route") == examples[0]["route"]) & pl.col("brake"))
    assert (
        line.filter(pl.col("frame").is_in(braking["frame"].to_list()))["effective_target_speed"] == 0
    ).all()


def test_waterfall_from_filter_lineage():
    step = {
        "command": "filter",
        "rows_in": 100,
        "rows_out": 40,
        "steps": [
            {"name": "valid", "rows_in": 100, "dropped": 5, "reasons": {"invalid": 5}},
            {"name": "label-change", "rows_in": 95, "dropped": 55, "reasons": {"redundant": 55}},
        ],
    }
    table = changes.waterfall({"lineage": [{"command": "index"}, step]})
    assert table.rows() == [("valid", 100, 5, "invalid 5", 95), ("label-change", 95, 55, "redundant 55", 40)]
    fallback = changes.waterfall({"lineage": [{"command": "filter", "rows_in": 10, "rows_out": 7}]})
    assert fallback.rows() == [("filter", 10, 3, "", 7)]
    assert changes.waterfall({"lineage": [{"command": "index"}]}) is None


def test_keep_reasons():
    frame = pl.DataFrame(
        {
            "kept": [True, True, False, False],
            "keep_reason": ["label_change", "random", None, None],
            "drop_reason": [None, None, "valid", "label-change"],
        }
    )
    table = changes.keep_reasons(frame)
    assert sorted(table.rows()) == [
        ("dropped", "label-change", 1),
        ("dropped", "valid", 1),
        ("kept", "label_change", 1),
        ("kept", "random", 1),
    ]


def test_error_kinds_with_examples(sample):
    frame, metadata = sample
    kinds = changes.error_kinds(frame, examples=2)
    invalid = frame.filter(~pl.col("valid"))
    assert int(kinds["frames"].sum()) == invalid.height
    assert set(kinds["kind"]) == set(invalid["error_kind"])
    for row in kinds.iter_rows(named=True):
        assert 1 <= len(row["example"]) <= 2
        assert all(" · frame " in e and row["kind"] in e for e in row["example"])
    routes = aggregate.route_table(frame, metadata)
    assert changes.route_errors(routes).rows() == [
        ("Accident/FAILED_Town12_Rep0_99_route99", "empty route folder")
    ]


def test_drop_reasons_from_a_keep_all_manifest_and_re_derived_from_the_lineage_agree(tmp_path):
    from datacur.filtering import filter_manifest_file
    from datacur.report import load

    manifest = write_test_manifest(tmp_path / "m.parquet", routes=15, frames=40, invalid_share=0.1)
    base, _ = load(manifest)
    keep_all, keep_all_meta = load(filter_manifest_file(manifest, tmp_path / "k.parquet", keep_all=True)[0])
    filtered, filtered_meta = load(filter_manifest_file(manifest, tmp_path / "f.parquet")[0])
    told = changes.drop_reasons(base, keep_all, keep_all_meta)
    derived = changes.drop_reasons(base, filtered, filtered_meta)
    kept = changes.kept_in(base, filtered)
    assert told.is_null().to_list() == derived.is_null().to_list() == kept.to_list()
    early = told.str.starts_with("valid") | told.str.starts_with("route-policy")
    assert early.sum() > 0 and (~early).sum() > 0
    assert (told.filter(early) == derived.filter(early)).all()
    assert set(told.filter(~early).drop_nulls()) <= {"skip-first (skip_window)", "label-change (redundant)"}
    assert set(derived.filter(~early).drop_nulls()) == {"skip-first, label-change"}
    assert set(told.filter(~base["valid"])) == {"valid (invalid)"}
    # without a lineage to re-derive from, a dropped frame is only "not in the after-manifest"
    alone = changes.drop_reasons(base, filtered, {})
    assert set(alone.drop_nulls()) == {"not in the after-manifest"}


def test_dominant_reason_per_scenario():
    frame = pl.DataFrame({"scenario": ["x", "x", "x", "y", "y", "z"]})
    reasons = pl.Series(["a (r)", "a (r)", "b", None, "b", None])
    table = changes.dominant_reason(frame, reasons, "scenario").sort("scenario")
    assert table.rows() == [("x", "a (r)", pytest.approx(2 / 3)), ("y", "b", 1.0)]


def test_route_disk_bytes_sums_the_routes_that_have_it():
    routes = [{"route": "a", "disk_bytes": 10}, {"route": "b", "disk_bytes": 0}, {"route": "c"}]
    assert aggregate.route_disk_bytes({"routes": routes}) == (10, 2, 3)
    assert aggregate.route_disk_bytes({"routes": routes[2:]}) == (None, 0, 1)
    assert aggregate.route_disk_bytes({}) == (None, 0, 0)
    frame = pl.DataFrame({"rgb_bytes": [10, 20, None]})
    assert aggregate.disk_bytes(frame, {"routes": routes}) == 10  # the routes' sizes come first
    assert aggregate.disk_bytes(frame, {"routes": routes[2:]}) == 30
