"""Expert style (datacur.style): reaction episodes, onset / stopping distances, deceleration, the
summary per kind, and the report's "Expert style" section, on hand-built routes."""

from __future__ import annotations

import polars as pl
import pytest
from factories import ROUTE, SCHEMA, route_rows, write

from datacur.errors import ManifestError
from datacur.report import build_context
from datacur.report.style_section import expert_style_section, pick_examples
from datacur.style import STOP_SPEED, reaction_episodes, style_manifest_file, style_summary

REACTION_SCHEMA = {
    **SCHEMA,
    "reaction_kind": pl.String,
    "reaction_object_id": pl.Int64,
    "reaction_distance": pl.Float64,
    "reaction_points": pl.Int32,
}
OTHER = "PedestrianCrossing/Town13_Rep0_7_0_route7_11_27_14_03_59"


def frames(*routes: list[dict]) -> pl.DataFrame:
    return pl.DataFrame([row for rows in routes for row in rows], schema=REACTION_SCHEMA)


def reacting(route=ROUTE, frames=10, **columns) -> list[dict]:
    """route_rows with no reaction unless given (reaction_* as scalars, lists or {frame: value})."""
    defaults = {f"reaction_{name}": None for name in ("kind", "object_id", "distance", "points")}
    return route_rows(route, frames, **(defaults | columns))


def episodes_of(frame: pl.DataFrame, fps: float = 4.0) -> list[tuple]:
    found = reaction_episodes(frame, fps)
    return list(found.select("route", "kind", "object_id", "start_frame", "end_frame", "frames").iter_rows())


def test_a_run_of_frames_on_one_object_is_one_episode():
    rows = reacting(
        frames=8,
        reaction_kind={f: "walker" for f in range(2, 6)},
        reaction_object_id={f: 7 for f in range(2, 6)},
    )
    assert episodes_of(frames(rows)) == [(ROUTE, "walker", 7, 2, 5, 4)]


def test_a_frame_gap_an_id_change_or_a_kind_change_ends_an_episode():
    rows = reacting(
        frames=[0, 1, 2, 4, 5, 6, 7, 8, 9],  # frame 3 is missing
        reaction_kind=["vehicle"] * 6 + ["static", "static", "walker"],
        reaction_object_id=[1, 1, 1, 1, 2, 2, 2, 2, 2],
    )
    assert episodes_of(frames(rows)) == [
        (ROUTE, "vehicle", 1, 0, 2, 3),
        (ROUTE, "vehicle", 1, 4, 4, 1),  # the gap split object 1
        (ROUTE, "vehicle", 2, 5, 6, 2),  # another id
        (ROUTE, "static", 2, 7, 8, 2),  # another kind (ids of different kinds are different actors)
        (ROUTE, "walker", 2, 9, 9, 1),
    ]


def test_episodes_of_several_objects_and_routes_in_any_row_order():
    first = reacting(frames=6, reaction_kind="traffic_light", reaction_object_id=None)  # null ids: one run
    second = reacting(
        OTHER,
        frames=6,
        reaction_kind={0: "walker", 1: "walker", 3: "vehicle", 4: "vehicle"},
        reaction_object_id={0: 5, 1: 5, 3: 9, 4: 9},
    )
    frame = frames(second, first).sample(fraction=1.0, shuffle=True, seed=1)
    assert episodes_of(frame) == [
        (ROUTE, "traffic_light", None, 0, 5, 6),
        (OTHER, "walker", 5, 0, 1, 2),
        (OTHER, "vehicle", 9, 3, 4, 2),
    ]


def approach(
    route=ROUTE, speeds=(8.0, 8.0, 6.0, 3.0, 0.0, 0.0, 0.0, 2.0), start=1, points=None
) -> list[dict]:
    """The ego brakes for walker 3 from frame `start` on: 1 m travelled per m/s, stops at frame 4."""
    distances = [30.0, 28.0, 26.0, 24.5, 24.0, 24.0, 24.0, 23.5]
    n = len(speeds)
    return reacting(
        route,
        frames=n,
        speed=list(speeds),
        reaction_kind={f: "walker" for f in range(start, n)},
        reaction_object_id={f: 3 for f in range(start, n)},
        reaction_distance={f: distances[f] for f in range(start, n)},
        reaction_points=points or {f: 0 if f < 3 else 40 for f in range(start, n)},
    )


def test_onset_and_stopping_distance_and_peak_deceleration():
    [episode] = reaction_episodes(frames(approach()), 4.0).to_dicts()
    assert episode["onset_distance"] == 28.0 and episode["onset_speed"] == 8.0
    assert episode["stop_frame"] == 4 and episode["stop_distance"] == 24.0  # speed 3.0 -> 0.0 at frame 4
    assert episode["peak_deceleration"] == pytest.approx(12.0)  # (3.0 - 0.0) * 4 Hz
    assert (episode["frames_with_points"], episode["unseen_frames"], episode["hidden_at_onset"]) == (
        7,
        2,
        True,
    )
    [slower] = reaction_episodes(frames(approach()), 2.0).to_dicts()
    assert slower["peak_deceleration"] == pytest.approx(6.0)  # the frame rate scales it


def test_standing_from_before_the_onset_is_no_stop_and_a_halt_below_the_threshold_is():
    standing = approach(speeds=(0.0,) * 8)
    assert reaction_episodes(frames(standing), 4.0)["stop_distance"].to_list() == [None]
    creeping = approach(speeds=(1.0, 1.0, 0.5, STOP_SPEED, STOP_SPEED / 2, 0.0, 0.0, 0.0))
    [episode] = reaction_episodes(frames(creeping), 4.0).to_dicts()
    assert episode["stop_frame"] == 4  # 0.1 is not below the threshold, 0.05 is
    accelerating = approach(speeds=(1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0))
    [episode] = reaction_episodes(frames(accelerating), 4.0).to_dicts()
    assert episode["stop_distance"] is None and episode["peak_deceleration"] == 0.0


def test_a_missing_previous_frame_gives_no_deceleration():
    rows = [row for row in approach() if row["frame"] != 3]  # 6.0 at frame 2, 0.0 at frame 4: no pair
    found = reaction_episodes(frames(rows), 4.0).to_dicts()
    assert [e["peak_deceleration"] for e in found] == [pytest.approx(8.0), 0.0]  # (8 - 6) * 4, then none
    assert found[1]["stop_distance"] is None  # the halt at frame 4 has no previous frame to halt from


def test_summary_quantiles_per_kind_pedestrians_first_and_per_scenario():
    routes = [
        approach(f"Crossing/Town12_Rep0_{i}_0_route{i}_11_27_14_03_59", start=1 + i % 2) for i in range(5)
    ]
    cars = reacting(
        OTHER,
        frames=4,
        reaction_kind="vehicle",
        reaction_object_id=1,
        reaction_distance=[10.0, 9.0, 8.0, 7.0],
    )
    summary = style_summary(reaction_episodes(frames(cars, *routes), 4.0))
    assert summary["kind"].to_list() == ["walker", "vehicle"]
    walker = summary.row(0, named=True)
    onsets = sorted([28.0, 26.0, 28.0, 26.0, 28.0])
    assert walker["episodes"] == 5 and walker["onset_p50"] == 28.0
    assert walker["onset_p10"] == pytest.approx(pl.Series(onsets).quantile(0.1, "linear"))
    assert walker["stops"] == 5 and walker["stop_p90"] == 24.0
    assert walker["unseen_share"] == pytest.approx((3 * 2 + 2 * 1) / (3 * 7 + 2 * 6))
    assert walker["hidden_at_onset_share"] == 1.0
    vehicle = summary.row(1, named=True)
    assert vehicle["stops"] == 0 and vehicle["stop_p50"] is None and vehicle["unseen_share"] is None
    by = style_summary(reaction_episodes(frames(cars, *routes), 4.0), by="scenario")
    assert by.select("kind", "scenario", "episodes").rows() == [
        ("walker", "Crossing", 5),
        ("vehicle", "PedestrianCrossing", 1),
    ]


def test_file_verb_format_json_and_errors(tmp_path):
    path = write(frames(approach(), reacting(OTHER, frames=3)), tmp_path / "m.parquet")
    result = style_manifest_file(path, by="scenario")
    document = result.to_dict()
    assert document["fps"] == 4.0 and document["episodes"] == 1 and document["reaction_frames"] == 7
    [walker] = document["kinds"]
    assert walker["scenario"] == "Accident" and walker["stop_distance"]["p50"] == 24.0
    assert walker["unseen_share"] == pytest.approx(2 / 7, abs=1e-4)  # JSON values have 4 decimals
    text = result.format()
    assert "walker" in text and "24.0 / 24.0 / 24.0" in text and "28.6%" in text
    plain = write(frames(reacting(frames=3)), tmp_path / "plain.parquet")
    assert "no reaction episodes" in style_manifest_file(plain).format()
    old = write(frames(reacting(frames=3)).drop("reaction_points"), tmp_path / "old.parquet")
    with pytest.raises(ManifestError, match="needs column.* reaction_points.*re-index"):
        style_manifest_file(old)
    with pytest.raises(ValueError, match="by must be one of"):
        style_manifest_file(path, by="weather")
    empty = write(frames(reacting(frames=3)).head(0), tmp_path / "empty.parquet")
    with pytest.raises(ManifestError, match="no rows"):
        style_manifest_file(empty)


# --- the report section ------------------------------------------------------------------------------


def test_report_section_draws_distributions_and_two_example_episodes(tmp_path):
    hidden = approach()
    seen = approach(OTHER, points={f: 40 for f in range(1, 8)})
    path = write(frames(hidden, seen), tmp_path / "m.parquet")
    section = expert_style_section(build_context(path))
    assert section.title == "Expert style"
    assert "Onset and stopping distances per object kind" in section.body
    assert "Unseen reactions per scenario" in section.body and "Example episodes" in section.body
    assert section.body.count("<img") == 4  # distances, unseen per scenario, two timelines
    picked = pick_examples(reaction_episodes(frames(hidden, seen), 4.0))
    assert [(e["route"], e["hidden_at_onset"]) for e in picked] == [(ROUTE, True), (OTHER, False)]


def test_report_section_without_reaction_columns_says_so(tmp_path):
    path = write(frames(reacting(frames=3)).drop("reaction_kind"), tmp_path / "m.parquet")
    section = expert_style_section(build_context(path))
    assert "Not available" in section.body and "reaction_kind" in section.body
