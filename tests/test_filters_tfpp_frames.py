"""tfpp-routes and tfpp-frames: TF++'s Leaderboard 2.0 loader, clause by clause, on hand-built routes."""

from __future__ import annotations

import polars as pl
import pytest
from factories import SCHEMA, route_rows

from datacur.filtering import filter_manifest
from datacur.filters.tfpp_frames import lidar_gap_routes

EXTRA = {"lidar_path": pl.String}


def frames(*routes: list[dict]) -> pl.DataFrame:
    rows = [row for rows in routes for row in rows]
    return pl.DataFrame(rows, schema_overrides={**SCHEMA, **EXTRA}, infer_schema_length=None)


def lidar_route(
    route: str, frames_: int | list[int] = 30, lidar: list[int] | None = None, **columns
) -> list[dict]:
    """A route whose frames all have a LiDAR file, or only the frames in `lidar`."""
    indices = list(range(frames_)) if isinstance(frames_, int) else frames_
    have = set(indices if lidar is None else lidar)
    paths = {i: (f"{route}/lidar/{i:04d}.laz" if i in have else None) for i in indices}
    return route_rows(route, indices, lidar_path=paths, **columns)


def decide(frame: pl.DataFrame, chain: list) -> pl.DataFrame:
    decided, _ = filter_manifest(frame, chain, keep_all=True)
    return decided


def kept_frames(decided: pl.DataFrame, route: str | None = None) -> list[int]:
    rows = decided.filter(pl.col("kept") & (pl.col("route") == route if route else pl.lit(True)))
    return rows["frame"].to_list()


# --- tfpp-routes ------------------------------------------------------------------------------------


def test_repetitions_below_num_repetitions_are_kept():
    frame = frames(*(lidar_route(f"S/Town12_Rep{r}_1_route0", 12) for r in range(3)))
    decided = decide(frame, ["tfpp-routes"])
    assert decided.filter(pl.col("kept"))["route"].unique().to_list() == ["S/Town12_Rep0_1_route0"]
    assert set(decided.filter(~pl.col("kept"))["drop_rule"]) == {"repetition"}
    two = decide(frame, ["tfpp-routes:num_repetitions=2"])
    assert sorted(two.filter(pl.col("kept"))["route"].unique()) == [
        "S/Town12_Rep0_1_route0",
        "S/Town12_Rep1_1_route0",
    ]


def test_validation_towns_by_the_number_in_the_folder_name():
    frame = frames(lidar_route("S/Town12_Rep0_1_r", 12), lidar_route("S/Town13_Rep0_1_r", 12))
    train = decide(frame, ["tfpp-routes:val_towns=13"])
    assert train.filter(pl.col("kept"))["route"].unique().to_list() == ["S/Town12_Rep0_1_r"]
    assert set(train.filter(~pl.col("kept"))["drop_rule"]) == {"validation_town"}
    validation = decide(frame, ["tfpp-routes:val_towns=13,validation=true"])
    assert validation.filter(pl.col("kept"))["route"].unique().to_list() == ["S/Town13_Rep0_1_r"]
    assert set(validation.filter(~pl.col("kept"))["drop_rule"]) == {"training_town"}
    assert kept_frames(decide(frame, ["tfpp-routes"])) == list(range(12)) * 2  # default: no validation towns


def test_a_folder_name_without_the_patterns_is_dropped_and_the_scenario_folder_is_not_read():
    frame = frames(
        lidar_route("Town12_Rep0/odd_name", 12),
        lidar_route("S/Rep0_noTown_Rep0", 12),
        lidar_route("S/Town12_1", 12),
    )
    decided = decide(frame, ["tfpp-routes"])
    assert not decided["kept"].any()
    assert set(decided["drop_rule"]) == {"unparsed_name"}


# --- tfpp-frames ------------------------------------------------------------------------------------


def test_default_range_is_every_frame_from_10_on():
    decided = decide(frames(lidar_route("S/Town12_Rep0_1_r", 30)), ["tfpp-frames"])
    assert kept_frames(decided) == list(range(10, 30))
    assert set(decided.filter(~pl.col("kept"))["drop_rule"]) == {"skip_window"}
    assert set(decided.filter(pl.col("kept"))["keep_reason"]) == {"passed"}


def test_the_waypoint_head_drops_the_last_pred_len_frames_and_seq_len_the_last_seq_len_minus_1():
    frame = frames(lidar_route("S/Town12_Rep0_1_r", 30))
    assert kept_frames(decide(frame, ["tfpp-frames:use_wp_gru=true"])) == list(range(10, 22))
    assert kept_frames(decide(frame, ["tfpp-frames:use_wp_gru=true,pred_len=4"])) == list(range(10, 26))
    assert kept_frames(decide(frame, ["tfpp-frames:seq_len=3"])) == list(range(10, 28))
    assert kept_frames(decide(frame, ["tfpp-frames:pred_len=4"])) == list(range(10, 30))  # no head, no effect
    words = decide(frame, ["tfpp-frames:use_wp_gru=true"]).filter(pl.col("frame") >= 22)["drop_rule"]
    assert set(words) == {"past_last_frame"}


def test_sampling_rate_keeps_indices_divisible_by_it():
    decided = decide(frames(lidar_route("S/Town12_Rep0_1_r", 30)), ["tfpp-frames:train_sampling_rate=4"])
    assert kept_frames(decided) == [12, 16, 20, 24, 28]
    assert decided.filter(pl.col("frame") == 13)["drop_rule"].item() == "sampling_rate"


def test_a_route_without_lidar_files_is_dropped():
    decided = decide(frames(lidar_route("S/Town12_Rep0_1_r", 20, lidar=[])), ["tfpp-frames"])
    assert not decided["kept"].any() and set(decided["drop_rule"]) == {"no_lidar"}


def test_the_range_comes_from_the_count_of_lidar_files_so_a_gap_shifts_it():
    """LiDAR files 0..9 and 11..20 (20 files): the loader trains on range(10, 20), which includes the
    missing frame 10 and leaves out frame 20."""
    route = "S/Town12_Rep0_1_r"
    indices = list(range(21))
    frame = frames(lidar_route(route, indices, lidar=[i for i in indices if i != 10]))
    decided = decide(frame, ["tfpp-frames"])
    assert kept_frames(decided) == list(range(10, 20))
    by_frame = dict(zip(decided["frame"], decided["keep_reason"].fill_null("-").to_list(), strict=True))
    assert by_frame[10] == "missing_lidar"
    assert {by_frame[i] for i in range(11, 20)} == {"lidar_gap"}
    assert decided.filter(pl.col("frame") == 20)["drop_rule"].item() == "past_last_frame"
    gaps = lidar_gap_routes(frame)
    assert gaps.to_dicts() == [
        {"route": route, "lidar_files": 20, "last_lidar_frame": 20, "missing_lidar_frames": [10]}
    ]


def test_a_gap_with_no_row_at_all_still_shifts_the_range():
    """Frame 12 is missing from every folder (no row): n = 29, the range ends at 29, frame 29 is
    left out; the route is reported."""
    route = "S/Town12_Rep0_1_r"
    frame = frames(lidar_route(route, [i for i in range(30) if i != 12]))
    decided = decide(frame, ["tfpp-frames"])
    assert kept_frames(decided) == [i for i in range(10, 29) if i != 12]
    assert lidar_gap_routes(frame)["missing_lidar_frames"].to_list() == [[12]]
    assert lidar_gap_routes(frames(lidar_route(route, 30))).is_empty()


def test_lidar_files_beyond_the_other_sensors_count_too():
    """Rows with measurements but no LiDAR at the end: n counts LiDAR files only."""
    route = "S/Town12_Rep0_1_r"
    decided = decide(frames(lidar_route(route, 30, lidar=list(range(25)))), ["tfpp-frames"])
    assert kept_frames(decided) == list(range(10, 25))


def test_an_invalid_frame_in_the_range_is_kept_and_marked():
    """The loader reads no measurement before training, so an unreadable one is in its range."""
    frame = frames(lidar_route("S/Town12_Rep0_1_r", 20, valid={15: False}))
    decided = decide(frame, ["tfpp-frames"])
    assert 15 in kept_frames(decided)
    assert decided.filter(pl.col("frame") == 15)["keep_reason"].item() == "invalid"


@pytest.mark.parametrize(
    "spec", ["tfpp-frames:seq_len=0", "tfpp-frames:train_sampling_rate=0", "tfpp-routes:num_repetitions=0"]
)
def test_bad_parameters_are_refused(spec):
    from datacur.errors import PluginError

    with pytest.raises(PluginError, match="parameter"):
        decide(frames(lidar_route("S/Town12_Rep0_1_r", 12)), [spec])
