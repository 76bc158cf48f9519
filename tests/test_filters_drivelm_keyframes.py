"""drivelm-routes and drivelm-keyframes: DriveLM-CARLA's rule (vqa_dataset/extract_keyframes.py),
clause by clause on hand-built routes, and against a line-by-line transcription of its loop."""

from __future__ import annotations

import math

import numpy as np
import polars as pl
import pytest
from factories import SCHEMA, route_rows

from datacur.filtering import filter_manifest
from datacur.filters.drivelm_keyframes import HAZARDS, keyframe_mask
from datacur.filters.hashing import retention_mask

ROUTE = "S/Town12_Rep0_1_r"
EXTRA = {
    "boxes_path": pl.String,
    "measurements_path": pl.String,
    "steer": pl.Float64,
    "control_brake": pl.Boolean,
    **{hazard: pl.Boolean for hazard in HAZARDS},
}


def frames(*routes: list[dict]) -> pl.DataFrame:
    rows = [row for rows in routes for row in rows]
    return pl.DataFrame(rows, schema_overrides={**SCHEMA, **EXTRA}, infer_schema_length=None)


def drive(
    route: str = ROUTE,
    n: int = 16,
    boxes: set[int] | None = None,
    measurements: set[int] | None = None,
    **columns,
) -> list[dict]:
    """A route of `n` frames, standing still with nothing happening, unless `columns` say otherwise."""
    have_boxes = set(range(n)) if boxes is None else boxes
    have_measurements = set(range(n)) if measurements is None else measurements
    defaults = {
        "speed": 0.0,
        "steer": 0.0,
        "control_brake": False,
        **dict.fromkeys(HAZARDS, False),
        "boxes_path": {i: (f"{route}/boxes/{i:04d}.json.gz" if i in have_boxes else None) for i in range(n)},
        "measurements_path": {
            i: (f"{route}/measurements/{i:04d}.json.gz" if i in have_measurements else None) for i in range(n)
        },
    }
    for key, value in columns.items():  # a dict overrides the default on those frames only
        if isinstance(value, dict) and not isinstance(defaults.get(key), dict):
            base = defaults.get(key)
            value = [value.get(i, base) for i in range(n)] if key in defaults else value
        defaults[key] = value
    return route_rows(route, n, **defaults)


def keyframes(frame: pl.DataFrame) -> list[int]:
    mask = keyframe_mask(frame)
    return frame.filter(mask["keyframe"])["frame"].to_list()


# --- the deterministic rule, clause by clause ----------------------------------------------------------


def test_nothing_happening_is_no_keyframe():
    assert keyframes(frames(drive())) == []


def test_the_first_processed_frame_compares_against_zeros_and_false():
    assert keyframes(frames(drive(speed=1.5))) == [10]  # |1.5 - 0| > 1, then no change
    assert keyframes(frames(drive(speed=1.0))) == []  # exactly 1.0 is not above the threshold
    assert keyframes(frames(drive(steer=0.2))) == [10]
    assert keyframes(frames(drive(steer=0.1))) == []
    assert keyframes(frames(drive(light_hazard=True))) == [10]
    assert keyframes(frames(drive(control_brake=True))) == [10]  # differs from False, at speed 0


@pytest.mark.parametrize("hazard", HAZARDS)
def test_a_hazard_flip_is_a_keyframe_both_ways(hazard):
    flags = {i: i in (12, 13) for i in range(16)}
    assert keyframes(frames(drive(**{hazard: flags}))) == [12, 14]


def test_steer_and_speed_changes_above_their_thresholds():
    assert keyframes(frames(drive(steer={12: 0.15, 13: 0.3}))) == [12, 13, 14]  # 0.15 ->0.3 > 0.1 too
    assert keyframes(frames(drive(speed={12: 0.9, 13: 2.0}))) == [13, 14]


def test_braking_while_moving_is_a_keyframe_on_every_frame():
    """speed > 1 and control_brake: every such frame, not only the flip."""
    assert keyframes(frames(drive(speed=3.0, control_brake={i: i >= 12 for i in range(16)}))) == [
        10,
        12,
        13,
        14,
        15,
    ]
    # 10: |3 - 0| > 1; 12: brake differs (and moving); 13-15: moving and braking


def test_the_previous_frame_is_the_previous_processed_one():
    """Frame 12 has no boxes and 13 no measurements: 14 compares against 11, not 13."""
    steer = {12: 0.5, 13: 0.5, 14: 0.05}
    frame = frames(drive(steer=steer, boxes=set(range(16)) - {12}, measurements=set(range(16)) - {13}))
    assert keyframes(frame) == []
    # against t-1 it would have changed: prove the frames are there and differ
    assert frame.filter(pl.col("frame") == 13)["steer"].item() == 0.5
    steer = {11: 0.5, 12: 0.0, 13: 0.0, 14: 0.5}
    frame = frames(drive(steer=steer, boxes=set(range(16)) - {12}, measurements=set(range(16)) - {13}))
    assert keyframes(frame) == [11, 15]  # 14 equals 11; 15 drops back to 0


def test_frames_below_skip_first_are_never_processed_nor_compared_with():
    """A change at frame 9 is not seen; frame 10 compares against zeros."""
    assert keyframes(frames(drive(speed={i: 5.0 for i in range(10)}))) == []
    assert keyframes(frames(drive(speed={i: 5.0 for i in range(11)}))) == [10, 11]


# --- the filter: words, the random share, broken routes -------------------------------------------


def decide(frame: pl.DataFrame, chain: list | None = None) -> pl.DataFrame:
    decided, _ = filter_manifest(frame, chain or ["drivelm-keyframes:keep_random=0"], keep_all=True)
    return decided


def test_drop_words():
    frame = frames(drive(boxes=set(range(16)) - {12}, measurements=set(range(16)) - {13}, steer={14: 0.5}))
    words = dict(zip(decide(frame)["frame"], decide(frame)["drop_rule"].fill_null("kept"), strict=True))
    assert words[3] == "skip_window" and words[12] == "no_boxes" and words[13] == "no_measurements"
    assert words[11] == "not_keyframe" and words[14] == "kept"
    assert decide(frame).filter(pl.col("frame") == 14)["keep_reason"].item() == "keyframe"


@pytest.mark.parametrize(
    "broken",
    [
        {"valid": {12: False}},
        {"steer": {12: None}},
        {"control_brake": {15: None}},
        {"walker_hazard": {10: None}},
    ],
)
def test_a_processed_frame_that_cannot_be_read_drops_the_whole_route(broken):
    """The original's exception inside its per-route try loses the route's keyframes."""
    frame = frames(drive(speed=3.0, **broken), drive("S/Town12_Rep0_2_r", speed=3.0))
    decided = decide(frame)
    assert not decided.filter(pl.col("route") == ROUTE)["kept"].any()
    assert set(decided.filter(pl.col("route") == ROUTE)["drop_rule"]) == {"unreadable_route"}
    assert decided.filter(pl.col("route") != ROUTE)["kept"].sum() == 1  # frame 10: 3 m/s against 0


def test_an_unreadable_frame_that_is_not_processed_does_not_drop_the_route():
    frame = frames(drive(speed=3.0, valid={5: False}, steer={13: None}, measurements=set(range(16)) - {13}))
    assert decide(frame)["kept"].sum() == 1


def test_the_random_share_is_the_seeded_hash_and_zero_switches_it_off():
    frame = frames(drive(n=400))
    none = decide(frame, ["drivelm-keyframes:keep_random=0"])
    assert none["kept"].sum() == 0
    decided = decide(frame, ["drivelm-keyframes"])
    expected = retention_mask(frame["route"], frame["frame"], 0, 0.05) & (frame["frame"] >= 10).to_numpy()
    assert decided["kept"].to_list() == expected.tolist()
    assert set(decided.filter(pl.col("kept"))["keep_reason"]) == {"random"}
    assert 5 <= decided["kept"].sum() <= 40


# --- the route rule ---------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("columns", "word"),
    [
        ({}, None),
        ({"route_status": None, "route_score": None}, "no_results"),
        ({"route_score": None}, "no_results"),
        ({"route_status": "Failed - Agent crashed"}, "failed_status"),
        ({"route_status": "Failed"}, "failed_status"),
        (
            {"route_status": "Failed - Simulation crashed", "route_score": 40.0},
            "failed_status",
        ),  # status first
        (
            {
                "route_status": "Completed",
                "route_score": 70.0,
                "num_infractions": 2,
                "infractions_min_speed_infractions": 2,
            },
            None,
        ),
        ({"route_score": 70.0, "num_infractions": 2, "infractions_min_speed_infractions": 1}, "infractions"),
        (
            {
                "route_score": 70.0,
                "route_completion": 99.0,
                "num_infractions": 1,
                "infractions_min_speed_infractions": 1,
            },
            "infractions",
        ),
        (
            {
                "route_score": 70.0,
                "route_completion": 100.0 - 5e-8,
                "num_infractions": 1,
                "infractions_min_speed_infractions": 1,
            },
            None,
        ),
        (
            {
                "route_score": 70.0,
                "route_completion": 100.0 - 2e-7,
                "num_infractions": 1,
                "infractions_min_speed_infractions": 1,
            },
            "infractions",
        ),
        (
            {
                "route_score": 70.0,
                "route_completion": None,
                "num_infractions": 0,
                "infractions_min_speed_infractions": 0,
            },
            "infractions",
        ),
        ({"route_status": "Failed - Agent timed out", "route_score": 100.0}, None),  # not one of the four
    ],
)
def test_route_validity(columns, word):
    route = "S/FAILED_Town12_Rep0_1_r"  # no FAILED_ folder rule in DriveLM's
    decided, _ = filter_manifest(frames(drive(route, n=3, **columns)), ["drivelm-routes"], keep_all=True)
    assert set(decided["drop_rule"].to_list()) == {word}
    if word is None:
        assert decided["kept"].all()


def test_isclose_tolerance_is_pythons():
    assert math.isclose(100.0 - 5e-8, 100) and not math.isclose(100.0 - 2e-7, 100)


# --- against the original's loop ----------------------------------------------------------------------


def original_keyframes(route_rows_: list[dict], skip_first: int = 10) -> list[int]:
    """extract_keyframes.process_route's deterministic part, transcribed (the random choice left out)."""
    keys = list(HAZARDS)
    prev_key_states = [False] * len(keys)
    prev_steer, prev_brake, prev_speed = 0, 0, 0
    found = []
    for row in sorted(route_rows_, key=lambda r: r["frame"]):
        if row["boxes_path"] is None:  # only boxes files are iterated
            continue
        if row["frame"] < skip_first:
            continue
        if row["measurements_path"] is None:
            continue
        key_states = [row[key] for key in keys]
        steer, brake, speed = row["steer"], row["control_brake"], row["speed"]
        is_keyframe = (
            key_states != prev_key_states
            or abs(steer - prev_steer) > 0.1
            or abs(speed - prev_speed) > 1.0
            or brake != prev_brake
            or (speed > 1 and brake)
        )
        if is_keyframe:
            found.append(row["frame"])
        prev_key_states = key_states
        prev_steer, prev_brake, prev_speed = steer, brake, speed
    return found


@pytest.mark.parametrize("seed", range(5))
def test_the_deterministic_part_equals_the_original(seed):
    rng = np.random.default_rng(seed)
    routes = []
    for r in range(4):
        n = int(rng.integers(5, 80))

        def sticky(p: float, n: int = n) -> list[bool]:
            return [bool(x) for x in np.cumsum(rng.random(n) < p) % 2]

        routes.append(
            drive(
                f"S/Town12_Rep0_{r}_r",
                n,
                boxes={i for i in range(n) if rng.random() > 0.05},
                measurements={i for i in range(n) if rng.random() > 0.05},
                speed=list(np.round(np.abs(np.cumsum(rng.normal(0, 0.6, n))), 1)),
                steer=list(np.round(rng.normal(0, 0.08, n), 2)),
                control_brake=sticky(0.1),
                light_hazard=sticky(0.05),
                walker_hazard=sticky(0.05),
                stop_sign_hazard=sticky(0.05),
            )
        )
    frame = frames(*reversed(routes))  # row order does not matter
    mask = keyframe_mask(frame)
    ours = frame.with_columns(mask["keyframe"]).filter(pl.col("keyframe"))
    for rows in routes:
        route = rows[0]["route"]
        assert ours.filter(pl.col("route") == route)["frame"].sort().to_list() == original_keyframes(rows)
