import gzip
import json
import math
import os
from pathlib import Path

import numpy as np
import pytest
from factories import results, sample_measurements, write_json_gz, write_route
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from datacur.scanners.pdm_lite import SCANNER
from datacur.scanners.pdm_lite_schema import pdm_lite_schema
from datacur.scanners.walk import disk_path

ROUTE = "Accident/Town12_Rep3_1044_0_route0_11_27_14_03_59"
KEYS = ["speed", "target_speed", "brake", "route", "pos_global", "steer", "command", "target_point"]


def scan(root, route=ROUTE):
    result = SCANNER.scan_route(root, root / route)
    return result.table.to_pylist(), result.info


def as_float32(points):
    """[x, y] points as the manifest stores them: each coordinate rounded to the nearest float32."""
    return np.asarray(points, dtype=np.float64).astype(np.float32).tolist()


def test_valid_route_has_all_columns_and_labels(tmp_path):
    write_route(tmp_path, ROUTE, frames=3, results=results("Completed", 70.0, collisions_vehicle=1))
    rows, info = scan(tmp_path)
    assert [r["frame"] for r in rows] == [0, 1, 2]
    first = rows[0]
    sample = sample_measurements()
    assert first["valid"] and first["error"] is None
    assert (first["route"], first["scenario"], first["town"], first["repetition"]) == (
        ROUTE,
        "Accident",
        "Town12",
        3,
    )
    assert first["target_speed"] == sample["target_speed"] and first["brake"] is False
    # float32 points (manifest schema version 2): each coordinate is the nearest float32 of the JSON value
    assert first["checkpoints"] == as_float32(sample["route"]) and len(first["checkpoints"]) == 20
    assert first["checkpoints"] != sample["route"]  # the sample's coordinates are not float32 values
    assert (first["x"], first["y"]) == tuple(sample["pos_global"])
    assert first["target_point"] == as_float32(sample["target_point"]) and first["command"] == 4
    assert first["route_status"] == "Completed" and first["route_score"] == 70.0
    assert first["infractions_collisions_vehicle"] == 1 and first["num_infractions"] == 1
    assert first["measurements_path"] == f"{ROUTE}/measurements/0000.json.gz"
    assert first["rgb_path"] == f"{ROUTE}/rgb/0000.jpg" and first["depth_path"] is None
    assert info["frames"] == 3 and info["invalid_frames"] == 0 and info["status"] == "Completed"
    assert SCANNER.scan_route(tmp_path, tmp_path / ROUTE).table.schema == pdm_lite_schema()


@pytest.mark.parametrize(
    ("content", "kind", "message"),
    [
        (b"", "empty_file", "empty file"),
        (gzip.compress(b'{"speed": 1.0', mtime=0), "bad_json", "bad JSON"),
        (gzip.compress(b'{"speed": 1.0}' * 50, mtime=0)[:30], "truncated_gzip", "truncated gzip"),
        (b"this is not gzip", "bad_gzip", "not a gzip file"),
        (b"\x1f\x8b\x08\x00" + b"\xff" * 40, "bad_gzip", "corrupt gzip data"),
        # the gzip trailer's size is only a hint: 0, too large or too small, the file is still checked
        (b"\x1f\x8b\x08\x00" + b"\x00" * 20, "bad_gzip", "corrupt gzip data"),
        (gzip.compress(b'{"speed": 1.0}', mtime=0)[:-4] + b"\xff" * 4, "bad_gzip", "incorrect length check"),
        (gzip.compress(b'{"speed": 1.0}', mtime=0)[:-4] + b"\x01\x00\x00\x00", "bad_gzip", "length check"),
        (
            gzip.compress(b'{"speed": 1.0}', mtime=0)[:-8] + b"\x00" * 4 + b"\x0e\x00\x00\x00",
            "bad_gzip",
            "data check",
        ),
        (gzip.compress(b"[1, 2]", mtime=0), "bad_fields", "Expected `object`, got `array`"),
        (
            gzip.compress(b'{"speed": 1.0}', mtime=0),
            "bad_fields",
            "missing key(s): target_speed, brake, route",
        ),
    ],
)
def test_each_broken_file_is_an_invalid_row_with_its_error(tmp_path, content, kind, message):
    folder = write_route(tmp_path, ROUTE, frames=4, results=results())
    (folder / "measurements" / "0002.json.gz").write_bytes(content)
    rows, info = scan(tmp_path)
    assert len(rows) == 4
    assert [r["valid"] for r in rows] == [True, True, False, True]
    assert rows[2]["error_kind"] == kind and message in rows[2]["error"]
    assert rows[2]["target_speed"] is None and rows[2]["rgb_path"].endswith("0002.jpg")
    assert info["invalid_frames"] == 1 and info["error_kinds"] == {kind: 1}


def test_bad_route_points_are_invalid_not_a_crash(tmp_path):
    write_route(tmp_path, ROUTE, frames=2, results=results(), route=[[1.0, 2.0, 3.0]])
    rows, _ = scan(tmp_path)
    assert not rows[0]["valid"] and rows[0]["error_kind"] == "bad_fields"
    assert "Expected `array` of length 2 - at `$.route[0]`" in rows[0]["error"]


def test_missing_measurements_frame_seen_in_other_sensors_is_kept(tmp_path):
    folder = write_route(tmp_path, ROUTE, frames=3, results=results())
    (folder / "measurements" / "0001.json.gz").unlink()
    (folder / "rgb" / "0007.jpg").write_bytes(b"\xff\xd8\xff")
    rows, _ = scan(tmp_path)
    assert [r["frame"] for r in rows] == [0, 1, 2, 7]
    assert rows[1]["error_kind"] == "missing_file" and "rgb, lidar" in rows[1]["error"]
    assert rows[3]["error"] == "no measurements file (frame seen in rgb)"
    assert [r["measurements_path"] for r in rows] == [
        f"{ROUTE}/measurements/{n:04d}.json.gz" if n in (0, 2) else None for n in (0, 1, 2, 7)
    ]
    assert [r["rgb_path"] for r in rows] == [f"{ROUTE}/rgb/{n:04d}.jpg" for n in (0, 1, 2, 7)]


def test_odd_value_types_become_null_not_a_crash(tmp_path):
    write_route(tmp_path, ROUTE, frames=2, results=results(), steer="left", command=None)
    rows, _ = scan(tmp_path)
    assert rows[0]["valid"] and rows[0]["steer"] is None and rows[0]["command"] is None


def test_routes_without_results_or_frames(tmp_path):
    write_route(tmp_path, ROUTE, frames=2)
    rows, info = scan(tmp_path)
    assert (
        rows[0]["route_status"] is None and info["error"] == "no results.json.gz" and not info["has_results"]
    )
    empty = tmp_path / "Accident" / "FAILED_Town01_Rep0_x_route1_01_01_00_00_00"
    empty.mkdir()
    rows, info = scan(tmp_path, empty.relative_to(tmp_path).as_posix())
    assert rows == [] and info["error"] == "empty route folder" and info["failed_folder"]


def test_unreadable_results_is_reported(tmp_path):
    folder = write_route(tmp_path, ROUTE, frames=1)
    (folder / "results.json.gz").write_bytes(b"garbage")
    _, info = scan(tmp_path)
    assert info["error"].startswith("results.json.gz: not a gzip file")


@pytest.mark.parametrize(
    ("record", "problems"),
    [
        ({}, "no status; no scores; no infractions"),
        (
            {"status": 5, "scores": "high", "infractions": [], "num_infractions": "many"},
            "status is 5, not a string; scores is 'high', not an object; infractions is [], not an object; "
            "num_infractions is 'many', not an integer",
        ),
        (
            results() | {"scores": {"score_composed": "100"}, "infractions": {"collisions_layout": 2}},
            "scores.score_composed is '100', not a number; infractions.collisions_layout is 2, not a list",
        ),
    ],
)
def test_results_with_missing_or_wrongly_typed_fields_are_a_route_error(tmp_path, record, problems):
    """Not silently zero infractions and a null status: the route names what is wrong, has_results is
    false, and the fields that do parse are kept."""
    folder = write_route(tmp_path, ROUTE, frames=2)
    write_json_gz(folder / "results.json.gz", record)
    rows, info = scan(tmp_path)
    assert info["error"] == f"results.json.gz: bad fields: {problems}" and not info["has_results"]
    assert len(rows) == 2 and all(row["valid"] for row in rows)  # the frames are fine
    if isinstance(record.get("status"), str):
        assert info["status"] == record["status"]  # what parses is kept


def test_a_record_as_the_leaderboard_writes_it_has_no_problems():
    from datacur.route_records import record_problems

    checkpoint = json.loads((Path(__file__).parent / "data" / "leaderboard" / "checkpoint.json").read_text())
    records = checkpoint["_checkpoint"]["records"]
    assert records and all(record_problems(record) == [] for record in records)
    assert record_problems(results(collisions_vehicle=2)) == []


def test_find_routes_at_any_depth_ignoring_stray_files(tmp_path):
    write_route(tmp_path, ROUTE, frames=1, results=results())
    write_route(tmp_path, "set_b/Accident/Town01_Rep0_9_0_route2_01_01_00_00_00", frames=1)
    write_route(tmp_path, "HighwayCutIn/some_renamed_folder", frames=1)  # found by its contents
    (tmp_path / "Accident" / "Town02_Rep0_x_route9_01_01_00_00_00").mkdir()  # found by its name
    (tmp_path / "Accident" / ".DS_Store").write_text("x")
    (tmp_path / "notes.txt").write_text("x")
    (tmp_path / ".git" / "objects").mkdir(parents=True)
    (tmp_path / "Empty_scenario_folder").mkdir()
    found = [p.relative_to(tmp_path).as_posix() for p in SCANNER.find_routes(tmp_path)]
    assert found == [
        "Accident/Town02_Rep0_x_route9_01_01_00_00_00",
        ROUTE,
        "HighwayCutIn/some_renamed_folder",
        "set_b/Accident/Town01_Rep0_9_0_route2_01_01_00_00_00",
    ]
    assert SCANNER.detect(tmp_path) and not SCANNER.detect(tmp_path / "Empty_scenario_folder")


def test_fingerprint_changes_when_a_file_changes(tmp_path):
    folder = write_route(tmp_path, ROUTE, frames=2, results=results())
    before = SCANNER.fingerprint(folder)
    assert SCANNER.fingerprint(folder) == before
    write_json_gz(
        folder / "measurements" / "0001.json.gz", {**sample_measurements(), "speed": 99.0, "pad": "x" * 9}
    )
    assert SCANNER.fingerprint(folder) != before
    changed = SCANNER.fingerprint(folder)
    (folder / "rgb" / "0009.jpg").write_bytes(b"\xff\xd8\xff")
    assert SCANNER.fingerprint(folder) != changed


def test_the_scan_records_the_same_fingerprint_as_fingerprint(tmp_path):
    folder = write_route(tmp_path, ROUTE, frames=3, results=results())
    (folder / "measurements" / "0001.json.gz").write_bytes(b"")
    (folder / "rgb" / "0005.jpg").write_bytes(b"\xff\xd8\xff")
    _, info = scan(tmp_path)
    assert info["fingerprint"] == SCANNER.fingerprint(folder)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    content=st.one_of(
        st.binary(max_size=200),
        st.binary(max_size=200).map(lambda b: gzip.compress(b, mtime=0)),
        st.recursive(
            st.none() | st.booleans() | st.floats(allow_nan=False) | st.integers(-(2**70), 2**70) | st.text(),
            lambda inner: (
                st.lists(inner, max_size=4) | st.dictionaries(st.sampled_from(KEYS), inner, max_size=6)
            ),
            max_leaves=20,
        ).map(lambda doc: gzip.compress(json.dumps(doc).encode(), mtime=0)),
    )
)
def test_any_file_content_is_a_row_never_a_crash(tmp_path, content):
    folder = tmp_path / ROUTE
    if not folder.exists():
        write_route(tmp_path, ROUTE, frames=2, results=results())
    (folder / "measurements" / "0001.json.gz").write_bytes(content)
    rows, info = scan(tmp_path)
    assert [r["frame"] for r in rows] == [0, 1] and rows[0]["valid"]
    assert rows[1]["valid"] or (rows[1]["error"] and rows[1]["error_kind"])
    assert info["invalid_frames"] == (0 if rows[1]["valid"] else 1)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    document=st.recursive(
        st.none() | st.booleans() | st.floats(allow_nan=False) | st.integers() | st.text(max_size=5),
        lambda inner: (
            st.lists(inner, max_size=3)
            | st.dictionaries(
                st.sampled_from(
                    [
                        "status",
                        "scores",
                        "infractions",
                        "num_infractions",
                        "score_composed",
                        "collisions_vehicle",
                        "min_speed_infractions",
                    ]
                ),
                inner,
                max_size=5,
            )
        ),
        max_leaves=15,
    )
)
@example({"status": "Perfect", "infractions": {"collisions_vehicle": 5}, "scores": {"score_composed": "x"}})
@example([1, 2])
def test_any_results_file_keeps_the_route_frames(tmp_path, document):
    folder = tmp_path / ROUTE
    if not folder.exists():
        write_route(tmp_path, ROUTE, frames=2)
    write_json_gz(folder / "results.json.gz", document)
    rows, info = scan(tmp_path)
    assert [r["frame"] for r in rows] == [0, 1] and all(r["valid"] for r in rows)
    assert info["frames"] == 2


# --- names that are not UTF-8 (stored escaped, walk.manifest_text) -------------------------------


def test_a_stray_file_with_a_non_utf8_name_does_not_lose_the_route(tmp_path):
    folder = write_route(tmp_path, ROUTE, frames=3, results=results())
    clean = SCANNER.fingerprint(folder)
    for sensor in ("measurements", "rgb"):  # a stray in measurements/ and in a sensor folder
        with open(os.fsencode(folder / sensor) + b"/stray\xff\xfe.tmp", "wb") as handle:
            handle.write(b"x")
    rows, info = scan(tmp_path)
    assert [r["frame"] for r in rows] == [0, 1, 2] and all(r["valid"] for r in rows)  # strays ignored
    assert info["undecodable_names"] == 2 and info["error"] is None
    assert info["fingerprint"] == SCANNER.fingerprint(folder) != clean  # the stray is part of it


def test_a_route_folder_with_a_non_utf8_name_keeps_its_frames(tmp_path):
    folder = write_route(tmp_path, ROUTE, frames=2, results=results())
    odd = os.fsencode(tmp_path) + b"/Acc\xe9dent/Town12_Rep3_\xff\\x_route0"  # Latin-1 bytes, a backslash
    os.makedirs(os.path.dirname(odd))
    os.rename(folder, odd)
    route_dir = Path(os.fsdecode(odd))
    result = SCANNER.scan_route(tmp_path, route_dir)
    rows, info = result.table.to_pylist(), result.info
    route = "Acc\\xe9dent/Town12_Rep3_\\xff\\\\x_route0"
    assert [(r["route"], r["frame"], r["valid"]) for r in rows] == [(route, 0, True), (route, 1, True)]
    assert rows[0]["scenario"] == "Acc\\xe9dent" and rows[0]["repetition"] == 3
    assert info["route"] == route and info["undecodable_names"] == 2 and info["error"] is None
    assert rows[0]["rgb_path"] == f"{route}/rgb/0000.jpg"
    assert (
        os.fsencode(disk_path(rows[0]["rgb_path"]))
        == odd[len(os.fsencode(tmp_path)) + 1 :] + b"/rgb/0000.jpg"
    )
    assert (tmp_path / disk_path(rows[1]["measurements_path"])).is_file()


# --- non-finite numbers (NaN, Infinity, as json.dump and ujson.dump write them) ------------------


@pytest.mark.parametrize(
    ("key", "value"),
    [
        ("speed", math.nan),
        ("target_speed", math.inf),
        ("brake", math.nan),
        ("route", [[1.0, 0.5], [2.0, -math.inf]]),
    ],
)
def test_a_non_finite_label_is_an_invalid_row_naming_the_key(tmp_path, key, value):
    folder = write_route(tmp_path, ROUTE, frames=3, results=results())
    write_json_gz(folder / "measurements" / "0001.json.gz", {**sample_measurements(), key: value})
    rows, info = scan(tmp_path)
    assert [r["valid"] for r in rows] == [True, False, True]
    assert rows[1]["error_kind"] == "non_finite"
    assert rows[1]["error"] == f"measurements/0001.json.gz: non-finite number in {key}"
    assert info["error_kinds"] == {"non_finite": 1}


def test_a_non_finite_value_that_is_not_a_label_is_kept(tmp_path):
    folder = write_route(tmp_path, ROUTE, frames=2, results=results())
    document = {
        **sample_measurements(),
        "steer": math.nan,
        "angle": -math.inf,
        "target_point": [math.inf, 1.0],
    }
    raw = json.dumps(document).encode()
    assert b"NaN" in raw and b"-Infinity" in raw  # what Python's json.dump (and ujson.dump) write
    write_json_gz(folder / "measurements" / "0000.json.gz", document)
    rows, _ = scan(tmp_path)
    assert rows[0]["valid"] and rows[0]["error"] is None
    assert math.isnan(rows[0]["steer"]) and rows[0]["angle"] == -math.inf
    assert rows[0]["target_point"] == [math.inf, 1.0]
    assert rows[0]["speed"] == sample_measurements()["speed"]
    assert rows[0]["checkpoints"] == as_float32(sample_measurements()["route"])


def test_nan_in_results_is_read(tmp_path):
    write_route(tmp_path, ROUTE, frames=1, results={**results(), "scores": {"score_composed": math.nan}})
    rows, info = scan(tmp_path)
    assert info["has_results"] and info["status"] == "Perfect" and math.isnan(rows[0]["route_score"])


def test_nan_in_otherwise_broken_json_is_still_bad_json(tmp_path):
    folder = write_route(tmp_path, ROUTE, frames=1, results=results())
    (folder / "measurements" / "0000.json.gz").write_bytes(gzip.compress(b'{"speed": NaN, ', mtime=0))
    rows, _ = scan(tmp_path)
    assert rows[0]["error_kind"] == "bad_json"


# --- disk footprint ------------------------------------------------------------------------------


def test_disk_bytes_counts_every_frame_file_and_the_results(tmp_path):
    folder = write_route(tmp_path, ROUTE, frames=3, results=results())
    (folder / "rgb" / "0001.jpg").write_bytes(b"x" * 1000)  # sizes differ per file
    (folder / "lidar" / "0005.laz").write_bytes(b"y" * 77)  # a frame seen in lidar only
    (folder / "rgb" / "notes.txt").write_bytes(b"z" * 5000)  # not a frame file: not counted
    (folder / "measurements" / "0002.json.gz").write_bytes(b"")  # a broken frame file still counts
    _, info = scan(tmp_path)
    expected = sum(
        path.stat().st_size for path in folder.rglob("*") if path.is_file() and path.name != "notes.txt"
    )
    assert info["disk_bytes"] == expected


# --- reaction columns (docs/manifest.md, "Reaction columns") ---------------------------------------

SAMPLES = Path(__file__).resolve().parent / "data"
REAL_BOXES = json.loads((SAMPLES / "pdm-lite" / "boxes_real_frame_partial.json").read_text())
REACTION = ("reaction_kind", "reaction_object_id", "reaction_distance", "reaction_points")


def _sample_type_ids() -> set[str]:
    """Every CARLA type id in the real samples (measurements, boxes, Bench2Drive anno)."""
    anno = json.loads((SAMPLES / "bench2drive" / "anno_real_frame_excerpt.json").read_text())
    boxes = [*REAL_BOXES, *anno["bounding_boxes"]]
    return {sample_measurements()["speed_reduced_by_obj_type"]} | {
        b["type_id"] for b in boxes if "type_id" in b
    }


def reactions(tmp_path, boxes=None, frames=1, **overrides):
    """Scan a route whose frames react as `overrides` say; `boxes`: a document (or bytes) per frame."""
    folder = write_route(tmp_path, ROUTE, frames=frames, results=results(), **overrides)
    if boxes is not None:
        (folder / "boxes").mkdir()
        for index, document in enumerate(boxes):
            path = folder / "boxes" / f"{index:04d}.json.gz"
            if isinstance(document, bytes):
                path.write_bytes(document)
            elif document is not None:
                write_json_gz(path, document)
    rows, _ = scan(tmp_path)
    return [{key: row[key] for key in REACTION} for row in rows]


def test_real_sample_frame_reacts_to_the_car_in_its_boxes(tmp_path):
    sample = sample_measurements()
    [row] = reactions(tmp_path, [REAL_BOXES])
    car = next(box for box in REAL_BOXES if box["class"] == "car")
    assert sample["speed_reduced_by_obj_id"] == car["id"]
    assert row == {
        "reaction_kind": "vehicle",
        "reaction_object_id": car["id"],
        "reaction_distance": sample["speed_reduced_by_obj_distance"],
        "reaction_points": car["num_points"],  # 55 LiDAR hits
    }


@pytest.mark.parametrize(
    ("type_id", "kind"),
    [
        ("walker.pedestrian.0012", "walker"),
        ("vehicle.bh.crossbike", "vehicle"),  # bicycles are vehicles in CARLA
        ("static.prop.constructioncone", "static"),
        ("traffic.traffic_light", "traffic_light"),
        ("traffic.stop", "stop_sign"),
        ("traffic.speed_limit.30", None),  # no known family and no hazard flag: no reaction
        (None, None),
    ],
)
def test_kind_of_each_type_id_family(tmp_path, type_id, kind):
    [row] = reactions(tmp_path, speed_reduced_by_obj_type=type_id)
    assert row["reaction_kind"] == kind
    if kind is None:
        assert row == dict.fromkeys(REACTION)


def test_every_type_id_family_in_the_samples_has_a_kind(tmp_path):
    from datacur.scanners.pdm_lite_scan import _type_kind

    found = _sample_type_ids()
    assert found == {"vehicle.lincoln.mkz_2020"}  # the samples hold one family; the others above
    assert {type_id: _type_kind(type_id) for type_id in found} == {"vehicle.lincoln.mkz_2020": "vehicle"}


@pytest.mark.parametrize(
    ("flags", "kind", "object_id"),
    [
        ({"walker_hazard": True, "walker_affecting_id": 77, "vehicle_hazard": True}, "walker", 77),
        ({"vehicle_hazard": True, "vehicle_affecting_id": 216}, "vehicle", 216),
        ({"light_hazard": True}, "traffic_light", None),
        ({"stop_sign_hazard": True}, "stop_sign", None),
    ],
)
def test_hazard_flags_give_the_kind_without_a_type_id(tmp_path, flags, kind, object_id):
    overrides = {"speed_reduced_by_obj_type": None, "speed_reduced_by_obj_id": None} | flags
    [row] = reactions(tmp_path, [REAL_BOXES], speed_reduced_by_obj_distance=None, **overrides)
    assert (row["reaction_kind"], row["reaction_object_id"]) == (kind, object_id)
    if object_id == 216:  # the car of the boxes: its points, and its distance as the measurements have none
        assert row["reaction_points"] == 55 and row["reaction_distance"] == pytest.approx(15.00003, abs=1e-4)


def test_type_id_wins_over_the_flags(tmp_path):
    [row] = reactions(tmp_path, walker_hazard=True, walker_affecting_id=5)
    assert (row["reaction_kind"], row["reaction_object_id"]) == ("vehicle", 216)


def test_points_are_null_when_boxes_are_missing_broken_or_lack_the_id(tmp_path):
    without_car = [box for box in REAL_BOXES if box["class"] != "car"]
    hidden = [dict(box, num_points=0) if box["class"] == "car" else box for box in REAL_BOXES]
    documents = [
        REAL_BOXES,
        None,  # no boxes file for this frame
        b"not gzip",
        gzip.compress(b'[{"id": 216, "num_points":', mtime=0),  # truncated JSON
        {"id": 216},  # not a list
        without_car,  # the id is not in the boxes
        [dict(box, num_points="many") for box in REAL_BOXES],  # not a number
        hidden,  # in the boxes, not seen by the LiDAR
    ]
    rows = reactions(tmp_path, documents, frames=len(documents))
    assert [row["reaction_points"] for row in rows] == [55, None, None, None, None, None, None, 0]
    assert all(
        row["reaction_kind"] == "vehicle" and row["reaction_distance"] == 15.000029563903809 for row in rows
    )


def test_no_boxes_folder_at_all_is_null_points_and_valid_frames(tmp_path):
    rows, info = scan_route_with(tmp_path)
    assert [row["reaction_points"] for row in rows] == [None, None]
    assert all(row["valid"] for row in rows) and info["invalid_frames"] == 0


def scan_route_with(tmp_path):
    write_route(tmp_path, ROUTE, frames=2, results=results())
    return scan(tmp_path)


def test_boxes_are_read_only_for_frames_reacting_to_an_object_with_points(tmp_path):
    # every boxes file counts 9 points for id 216: a frame whose boxes were read would show them
    counted = [dict(box, num_points=9) for box in REAL_BOXES]
    folder = write_route(tmp_path, ROUTE, frames=4, results=results())
    (folder / "boxes").mkdir()
    for index, type_id in enumerate(["vehicle.audi.a2", None, "traffic.traffic_light", "traffic.stop"]):
        path = folder / "measurements" / f"{index:04d}.json.gz"
        write_json_gz(path, sample_measurements() | {"speed_reduced_by_obj_type": type_id})
        write_json_gz(folder / "boxes" / f"{index:04d}.json.gz", counted)
    rows, _ = scan(tmp_path)
    assert [row["reaction_kind"] for row in rows] == ["vehicle", None, "traffic_light", "stop_sign"]
    assert [row["reaction_points"] for row in rows] == [9, None, None, None]
    assert [row["reaction_object_id"] for row in rows] == [216, None, 216, 216]


# --- routes read together (scan_routes, what index workers call): the same rows as one by one ----


def scanned_together(routes, monkeypatch):
    """SCANNER.scan_routes(routes), and how many tables it built."""
    import datacur.scanners.pdm_lite_scan as scan_module

    built = []
    real = scan_module.build_table
    monkeypatch.setattr(scan_module, "build_table", lambda *a: built.append(1) or real(*a))
    return SCANNER.scan_routes(routes), len(built)


def assert_same_scans(together, routes):
    assert len(together) == len(routes)
    for scan_, (root, route_dir) in zip(together, routes, strict=True):
        alone = SCANNER.scan_route(root, route_dir)
        assert scan_.table.schema == alone.table.schema
        assert scan_.table.equals(alone.table), route_dir
        assert scan_.info == alone.info


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_routes_read_together_give_the_rows_each_gives_alone(make_dataset, monkeypatch, seed):
    # short routes (built together), long ones (alone), empty and broken ones (faults), in the
    # order find_routes gives and shuffled
    root = make_dataset(routes=14, seed=seed, faults=True, frames=(1, 150))
    routes = [(root, route) for route in SCANNER.find_routes(root)]
    for order in (routes, list(np.random.default_rng(seed).permutation(len(routes)))):
        chosen = order if order is routes else [routes[i] for i in order]
        together, tables = scanned_together(chosen, monkeypatch)
        assert tables < len(chosen)  # some were built together
        assert_same_scans(together, chosen)


def test_odd_values_of_one_route_read_together_stay_in_their_rows(tmp_path, monkeypatch):
    # a value that does not fit its column becomes null in its own row, not in the other routes'
    write_route(tmp_path, ROUTE, frames=3, results=results())
    write_route(
        tmp_path, "Accident/Town01_Rep0_odd_route1_01_01_00_00_00", frames=2, steer="left", command=2**70
    )
    write_route(tmp_path, "Town02_Rep1_root_route2_01_01_00_00_00", frames=4, results=results("Failed", 5.0))
    empty = tmp_path / "Accident" / "FAILED_Town01_Rep0_x_route3_01_01_00_00_00"
    empty.mkdir()
    routes = [(tmp_path, route) for route in SCANNER.find_routes(tmp_path)]
    together, tables = scanned_together(routes, monkeypatch)
    assert tables == 1
    assert_same_scans(together, routes)
    rows = {route: scan_.table.to_pylist() for (_, route), scan_ in zip(routes, together, strict=True)}
    odd = rows[tmp_path / "Accident/Town01_Rep0_odd_route1_01_01_00_00_00"]
    assert [(r["steer"], r["command"]) for r in odd] == [(None, None)] * 2
    assert all(r["steer"] is not None for r in rows[tmp_path / ROUTE])
    assert rows[empty] == []
