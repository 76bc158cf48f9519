"""The synthetic PDM-Lite generator: layout, every real key and type, faults, determinism, realism."""

from __future__ import annotations

import gzip
import json
import re
import zlib
from pathlib import Path

import numpy as np
import orjson
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from datacur.errors import DatacurError, OutputError
from datacur.synth import ALL_FOLDERS, FAULT_KINDS, synthesize
from datacur.synth.motion import DT
from datacur.synth.routes import SCENARIOS, TOWNS, plan_routes, simulate

SAMPLES = Path(__file__).resolve().parent / "data" / "pdm-lite"
ROUTE_NAME = re.compile(r"^(FAILED_)?(Town\d+(HD)?)_Rep(\d+)_\d+_\d+_route\d+_\d{2}_\d{2}_\d{2}_\d{2}_\d{2}$")
NULLABLE = {
    "speed_reduced_by_obj_type": str,
    "speed_reduced_by_obj_id": int,
    "speed_reduced_by_obj_distance": float,
    "vehicle_affecting_id": int,
    "walker_affecting_id": int,
    "walker_close_id": int,
}
CLASSES = np.array([0.0, 4.0, 8.0, 10.0, 13.88888888, 16.0, 17.77777777, 20.0])
SMALL = {"frames": (30, 70), "sensors": ()}


def _load(path: Path):
    return orjson.loads(gzip.decompress(path.read_bytes()))


def _measurements(root: Path, route: str) -> list[dict]:
    files = sorted((root / route / "measurements").glob("*.json.gz"))
    return [_load(path) for path in files]


def _tree(root: Path) -> dict[str, bytes]:
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    """A moderately sized clean dataset (measurements and boxes only) and its summary."""
    root = tmp_path_factory.mktemp("synth") / "data"
    summary = synthesize(root, routes=40, seed=3, faults=False, sensors=())
    return root, summary


def test_same_seed_same_bytes_other_seed_differs(tmp_path):
    options = {"frames": (20, 40), "sensors": ("boxes", "rgb", "lidar")}
    first = synthesize(tmp_path / "a", routes=5, seed=11, faults=True, **options)
    second = synthesize(tmp_path / "b", routes=5, seed=11, faults=True, **options)
    synthesize(tmp_path / "c", routes=5, seed=12, faults=True, **options)
    tree_a, tree_b, tree_c = (_tree(tmp_path / name) for name in "abc")
    assert tree_a == tree_b
    assert first.routes == second.routes and first.faults == second.faults
    assert tree_a != tree_c


def test_every_real_key_with_its_type(dataset):
    root, summary = dataset
    sample = json.loads((SAMPLES / "measurements_real_frame.json").read_text())
    frames = [m for route in summary.routes for m in _measurements(root, route.route)]
    assert len(frames) == summary.frames
    seen_typed = {key: False for key in sample}
    for frame in frames:
        assert list(frame) == list(sample)  # the same 34 keys in the same order
        for key, value in frame.items():
            expected = NULLABLE.get(key, type(sample[key]))
            if value is None:
                assert key in NULLABLE, key
                continue
            assert type(value) is expected, (key, value)
            seen_typed[key] = True
        for key in ("pos_global", "target_point", "target_point_next", "aim_wp"):
            assert len(frame[key]) == 2 and all(type(v) is float for v in frame[key])
        for key in ("route", "route_original"):
            assert 1 <= len(frame[key]) <= 20
            assert all(len(p) == 2 and all(type(v) is float for v in p) for p in frame[key])
        assert len(frame["ego_matrix"]) == 4 and all(len(row) == 4 for row in frame["ego_matrix"])
    assert all(seen_typed.values()), [key for key, seen in seen_typed.items() if not seen]


def test_boxes_have_the_real_keys(tmp_path):
    root = tmp_path / "d"
    summary = synthesize(root, routes=8, seed=3, faults=False, frames=(100, 200), sensors=("boxes",))
    sample = {
        box["class"]: box for box in json.loads((SAMPLES / "boxes_real_frame_partial.json").read_text())
    }
    classes, states = set(), set()
    for route in summary.routes:
        for path in sorted((root / route.route / "boxes").glob("*.json.gz")):
            boxes = _load(path)
            assert boxes[0]["class"] == "ego_car" and set(boxes[0]) == set(sample["ego_car"])
            for box in boxes[1:]:
                classes.add(box["class"])
                assert {"class", "extent", "position", "yaw", "distance", "id"} <= set(box)
                assert 0.0 <= box["distance"] < 64.0
                if box["class"] == "car":
                    assert list(box) == list(sample["car"])
                if box["class"] == "traffic_light":
                    assert {"state", "affects_ego"} <= set(box)
                    states.add(box["state"])
    assert classes <= {"car", "walker", "static", "traffic_light", "stop_sign"}
    assert states == {"Red", "Green"}  # red while the ego stops for it, green once it drives on
    assert {"car", "traffic_light"} <= classes


def test_layout_and_folder_names(tmp_path):
    summary = synthesize(tmp_path / "d", routes=30, seed=5, faults=False, nested=0.3, **SMALL)
    root = tmp_path / "d"
    depths = set()
    for route in summary.routes:
        parts = route.route.split("/")
        depths.add(len(parts))
        assert parts[-2] == route.scenario in SCENARIOS
        match = ROUTE_NAME.match(parts[-1])
        assert match, parts[-1]
        assert match.group(2) == route.town in TOWNS and int(match.group(4)) == route.repetition
        assert bool(match.group(1)) == route.failed_folder
        assert (root / route.route / "measurements").is_dir()
    assert depths == {2, 3}
    assert any(route.failed_folder for route in summary.routes)
    assert {".DS_Store", "notes.txt"} <= {Path(p).name for p in summary.strays}
    assert all((root / stray).is_file() for stray in summary.strays)


def test_results_mix_and_consistency(tmp_path):
    summary = synthesize(tmp_path / "d", routes=20, seed=2, faults=False, **SMALL)
    statuses = set()
    for route in summary.routes:
        record = _load(tmp_path / "d" / route.route / "results.json.gz")
        assert list(record) == [
            "timestamp",
            "index",
            "route_id",
            "status",
            "num_infractions",
            "infractions",
            "scores",
            "meta",
        ]
        assert record["status"] == route.status
        assert len(record["infractions"]) == 12
        assert record["num_infractions"] == sum(len(v) for v in record["infractions"].values())
        scores = record["scores"]
        assert scores["score_composed"] == pytest.approx(scores["score_route"] * scores["score_penalty"])
        only_min_speed = record["num_infractions"] == len(record["infractions"]["min_speed_infractions"])
        if record["status"] == "Perfect":
            assert record["num_infractions"] == 0 and scores["score_composed"] == 100.0
        kind = record["status"]
        if kind == "Completed":
            kind += " (min speed)" if only_min_speed else " (other infraction)"
        statuses.add(kind)
        assert set(record["meta"]) == {"route_length", "duration_game", "duration_system"}
    assert {
        "Perfect",
        "Completed (min speed)",
        "Completed (other infraction)",
        "Failed - Agent timed out",
        "Failed - Simulation crashed",
        "Failed",
    } <= statuses


def test_faults_injected_and_only_with_faults(tmp_path):
    summary = synthesize(tmp_path / "f", routes=6, seed=4, faults=True, frames=(30, 60), sensors=("rgb",))
    root = tmp_path / "f"
    assert {fault.kind for fault in summary.faults} == set(FAULT_KINDS)
    for fault in summary.faults:
        route = root / fault.route
        if fault.kind == "empty_route":
            assert route.is_dir() and not [p for p in route.rglob("*") if p.is_file()]
            continue
        if fault.kind == "missing_results":
            assert not (route / "results.json.gz").exists()
            continue
        path = route / "measurements" / f"{fault.frame:04d}.json.gz"
        if fault.kind == "missing_measurements":
            assert not path.exists() and (route / "rgb" / f"{fault.frame:04d}.jpg").is_file()
        elif fault.kind == "empty_file":
            assert path.stat().st_size == 0
        elif fault.kind == "truncated_gzip":
            with pytest.raises((EOFError, OSError, zlib.error)):
                gzip.decompress(path.read_bytes())
        elif fault.kind == "bad_json":
            with pytest.raises(orjson.JSONDecodeError):
                orjson.loads(gzip.decompress(path.read_bytes()))

    clean = synthesize(tmp_path / "c", routes=6, seed=4, faults=False, frames=(30, 60), sensors=("rgb",))
    assert clean.faults == []
    for route in clean.routes:
        assert len(_measurements(tmp_path / "c", route.route)) == len(route.frame_indices) > 0
        assert (tmp_path / "c" / route.route / "results.json.gz").is_file()


def test_frames_on_disk_match_the_summary(tmp_path):
    summary = synthesize(tmp_path / "d", routes=5, seed=8, faults=True, frames=(20, 40))
    for route in summary.routes:
        assert set(route.frames) == set(ALL_FOLDERS)
        for folder, indices in route.frames.items():
            names = sorted(p.name for p in (tmp_path / "d" / route.route / folder).iterdir())
            suffix = (
                ".json.gz" if folder in ("measurements", "boxes") else Path(names[0]).suffix if names else ""
            )
            assert names == [f"{i:04d}{suffix}" for i in indices]
    assert summary.frames == sum(len(route.frame_indices) for route in summary.routes)


def test_sensor_placeholders_have_valid_magic(tmp_path):
    summary = synthesize(tmp_path / "d", routes=1, seed=0, faults=False, frames=(5, 5))
    route = tmp_path / "d" / summary.routes[0].route
    assert (route / "rgb" / "0000.jpg").read_bytes()[:3] == b"\xff\xd8\xff"
    assert (route / "depth_augmented" / "0004.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (route / "lidar" / "0002.laz").read_bytes()[:4] == b"LASF"


def _hard_class(frame: dict) -> int:
    if frame["brake"]:
        return 0
    return 1 + min(int(np.searchsorted(CLASSES[1:], frame["target_speed"] - 0.001)), 6)


def _label_changes(frames: list[dict]) -> np.ndarray:
    speed = np.array([0.0 if f["brake"] else f["target_speed"] for f in frames])
    points = np.array([(f["route"] + [f["route"][-1]] * 10)[:10] for f in frames])
    angle = np.degrees(np.arctan2(points[..., 1], points[..., 0]))
    change = np.ones(len(frames), bool)
    delta = (angle[1:] - angle[:-1] + 180.0) % 360.0 - 180.0
    change[1:] = (np.abs(np.diff(speed)) > 0.1) | (np.abs(delta).max(axis=1) > 0.5)
    return change


def test_class_mix_and_label_change_rate_are_realistic(dataset):
    root, summary = dataset
    classes, changes = [], []
    for route in summary.routes:
        frames = _measurements(root, route.route)
        classes += [_hard_class(f) for f in frames]
        changes.append(_label_changes(frames))
    share = np.bincount(classes, minlength=8) / len(classes)
    change = np.concatenate(changes).mean()
    target = np.array([0.43, 0.10, 0.18, 0.15, 0.03, 0.03, 0.03, 0.05])
    assert np.abs(share - target).max() < 0.06, share
    assert share[0] > 0.35 and share[4:7].min() > 0.003
    assert 0.33 < change < 0.48


def test_route_labels_follow_the_pose(dataset):
    root, summary = dataset
    for route in summary.routes[:8]:
        frames = _measurements(root, route.route)
        last = frames[-1]
        assert len(last["route"]) < 10  # the route list shrinks at the route end
        for prev, frame in zip(frames, frames[1:], strict=False):
            points = np.array(frame["route"])
            first = np.hypot(*points[0])
            assert 2.3 <= first < 3.7 if not frame["changed_route"] else 1.5 < first < 5.0
            gaps = np.hypot(*np.diff(np.array(frame["route_original"]), axis=0).T)
            assert np.all(np.abs(gaps - 1.0) < 0.01)  # 1 m apart along the planned route
            if not frame["changed_route"]:
                assert points[:10] == pytest.approx(np.array(frame["route_original"])[:10])
            matrix = np.array(frame["ego_matrix"])
            assert matrix[:2, 3] == pytest.approx(frame["pos_global"])
            assert np.arctan2(matrix[1, 0], matrix[0, 0]) == pytest.approx(frame["theta"])
            assert -np.pi <= frame["theta"] <= np.pi and frame["target_speed"] >= 0.0
            if frame["brake"]:
                assert frame["target_speed"] == 0.0
                assert any(
                    frame[k] for k in ("vehicle_hazard", "light_hazard", "walker_hazard", "stop_sign_hazard")
                )
            moved = np.hypot(*np.subtract(frame["pos_global"], prev["pos_global"]))
            stretch = 1.3 if frame["changed_route"] else 1.02  # lateral error and bypass add distance
            assert moved <= max(prev["speed"], frame["speed"]) * DT * stretch + 0.01
            if prev["speed"] == frame["speed"] == 0.0 and prev["brake"] and frame["brake"]:
                assert frame["route"] == prev["route"]  # standing still: identical labels


def test_bad_arguments(tmp_path):
    with pytest.raises(DatacurError, match="routes"):
        synthesize(tmp_path / "a", routes=0)
    with pytest.raises(DatacurError, match="frames"):
        synthesize(tmp_path / "a", frames=(10, 5))
    with pytest.raises(DatacurError, match="sensor"):
        synthesize(tmp_path / "a", sensors=("radar",))
    with pytest.raises(DatacurError, match="nested"):
        synthesize(tmp_path / "a", nested=1.5)
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x.txt").write_text("x")
    with pytest.raises(OutputError, match="not an empty directory"):
        synthesize(tmp_path / "full", routes=1)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), frames=st.integers(1, 300))
def test_simulation_invariants(seed, frames):
    spec = plan_routes(np.random.default_rng(seed), 1, (frames, frames), 0.0)[0]
    sim = simulate(spec, np.random.default_rng([seed, 1]), np.random.default_rng([seed, 2]))
    drive, pose = sim.drive, sim.pose
    assert len(drive.s) == frames
    assert np.all(np.diff(drive.s) >= 0) and np.all(drive.speed >= 0) and np.all(drive.target_speed >= 0)
    assert np.all(drive.target_speed <= 20.0 + 1e-9)
    assert np.all((pose.route_len >= 1) & (pose.route_len <= 20))
    standing = np.flatnonzero(np.diff(drive.s) == 0) + 1
    np.testing.assert_array_equal(pose.route[standing], pose.route[standing - 1])
    assert np.all(np.isfinite(pose.x) & np.isfinite(pose.theta))


def test_adding_routes_leaves_the_first_ones_unchanged(tmp_path):
    few = synthesize(tmp_path / "few", routes=3, seed=6, faults=False, frames=(20, 40), sensors=("boxes",))
    more = synthesize(tmp_path / "more", routes=6, seed=6, faults=False, frames=(20, 40), sensors=("boxes",))
    assert more.routes[:3] == few.routes
    for route in few.routes:
        assert _tree(tmp_path / "few" / route.route) == _tree(tmp_path / "more" / route.route)


def test_waiting_and_creeping_look_like_the_real_expert(dataset):
    root, summary = dataset
    creeping = waiting = 0
    for route in summary.routes:
        frames = _measurements(root, route.route)
        for frame in frames:
            standing = frame["speed"] < 0.1
            if standing and not frame["brake"] and 0.0 < frame["target_speed"] <= 4.0:
                creeping += 1  # the real sample's case: standing, small target, no brake
            if standing and frame["brake"]:
                waiting += 1
                assert frame["throttle"] == 0.0 and frame["control_brake"]
            if frame["light_hazard"] or frame["stop_sign_hazard"]:
                assert frame["brake"]
            if frame["vehicle_hazard"]:
                assert frame["vehicle_affecting_id"] is not None
    assert waiting > 0.25 * summary.frames and creeping > 0.002 * summary.frames


def test_files_are_laid_out_as_the_collector_writes_them(tmp_path):
    """PDM-Lite's data agent writes measurements and boxes with indent=4 (the real samples' layout)
    and gzip's default level 9; results.json.gz with indent=2. The index's read cost (inflate,
    decode) depends on these bytes, so the benchmarks read what a real collection holds."""
    from datacur.synth.writing import pretty_json

    root = tmp_path / "d"
    summary = synthesize(root, routes=1, seed=3, faults=False, frames=(2, 2), sensors=("boxes",))
    route = root / summary.routes[0].route
    for folder, sample in (
        ("measurements", "measurements_real_frame.json"),
        ("boxes", "boxes_real_frame_partial.json"),
    ):
        data = (route / folder / "0000.json.gz").read_bytes()
        assert data[8] == 2  # gzip's XFL byte: 2 = the slowest, best compression (level 9)
        text = gzip.decompress(data).decode()
        assert text == json.dumps(json.loads(text), indent=4)
        real = (SAMPLES / sample).read_text()
        assert real.rstrip() == json.dumps(json.loads(real), indent=4)  # the real frame's layout
    results = gzip.decompress((route / "results.json.gz").read_bytes()).decode()
    assert results == json.dumps(json.loads(results), indent=2)
    record = {"a": [[1.5, -2.0], []], "b": {"c": None, "d": "x"}, "e": {}, "f": True, "g": [{"h": [1]}]}
    for indent in (2, 4):
        assert pretty_json(record, indent).decode() == json.dumps(record, indent=indent)
    with pytest.raises(ValueError, match="indent"):
        pretty_json(record, 3)
