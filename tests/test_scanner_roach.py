"""The Roach scanner on generated Roach-layout episodes (tests/roach_episodes.py)."""

from __future__ import annotations

import math
import os

import h5py
import numpy as np
import pytest
from click.testing import CliRunner
from conftest import check_manifest
from roach_episodes import episode_stat, simulate, write_dataset, write_episode, write_stats

from datacur.cli import cli
from datacur.errors import PluginError
from datacur.indexing import detect_format, index_dataset
from datacur.manifest import read_manifest
from datacur.scanners.bench2drive_scan import derive_labels
from datacur.scanners.roach import SCANNER, route_fields


def scan(root, name="expert/0000.h5", **params):
    scanner = SCANNER.configure({**SCANNER.options, **params}, [root])
    return scanner.scan_route(root, root / name)


def truth(drive, frames=None):
    """Checkpoints and target speeds from the drive's true world poses (compass = yaw + pi/2)."""
    frames = np.arange(len(drive)) if frames is None else np.asarray(frames)
    return derive_labels(
        frames,
        drive.x[frames],
        drive.y[frames],
        drive.yaw[frames] + math.pi / 2,
        drive.speed[frames],
        drive.brake[frames] > 0.5,
        10.0,
    )


def test_one_row_per_step_with_the_episode_values(tmp_path):
    drive = simulate(300, seed=3)
    write_episode(tmp_path / "expert" / "0000.h5", drive, geo_ref=(0.0, 0.0))
    result = scan(tmp_path)
    rows = result.table.to_pylist()
    assert len(rows) == 300 and [r["frame"] for r in rows] == list(range(300))
    assert all(r["valid"] for r in rows)  # the image datasets are unreadable: none was read
    row = rows[120]
    assert row["route"] == "expert/0000.h5" and row["carla_frame"] == 5120
    assert row["throttle"] == pytest.approx(drive.throttle[120], abs=1e-6)
    assert row["steer"] == pytest.approx(drive.steer[120], abs=1e-6)
    assert row["speed"] == pytest.approx(drive.speed[120], abs=1e-5)
    assert row["command"] == drive.command[120]
    assert row["compass"] == pytest.approx((drive.yaw[120] + math.pi / 2) % (2 * math.pi), abs=1e-6)
    assert row["central_rgb_path"] == "expert/0000.h5#/step_120/obs/central_rgb/data"
    assert row["left_rgb_path"] is None
    assert row["derived_labels"] == "target_speed,checkpoints"
    assert row["route_status"] is None and row["route_score"] is None  # no statistics given
    stopped = [r for r in rows if r["brake"]]
    assert stopped and all(r["target_speed"] == 0.0 for r in stopped)
    assert result.info["frames"] == 300 and result.info["error"] is None


def test_derived_labels_match_the_true_poses(tmp_path):
    drive = simulate(300, seed=1)
    write_episode(tmp_path / "expert" / "0000.h5", drive, geo_ref=(0.0, 0.0))
    rows = scan(tmp_path).table.to_pylist()
    checkpoints, target_speed = truth(drive)
    got = np.array([r["checkpoints"] for r in rows])
    np.testing.assert_allclose(got, checkpoints, atol=0.02)  # GNSS float32 near (0, 0): centimetres
    np.testing.assert_allclose([r["target_speed"] for r in rows], target_speed, atol=1e-5)
    curve = rows[int(0.3 * 300)]["checkpoints"]
    assert curve[10][1] < -0.5  # a left curve ahead: points to the left (y right is positive)


def test_projection_scales_longitude_by_the_cosine_of_the_latitude(tmp_path):
    # At 49 deg N (CARLA's towns' geo-reference), float32 GNSS resolves ~0.4 m north-south.
    drive = simulate(300, seed=2)
    write_episode(tmp_path / "expert" / "0000.h5", drive, geo_ref=(49.0, 8.0))
    rows = scan(tmp_path).table.to_pylist()
    x = np.array([r["x"] for r in rows])
    y = np.array([r["y"] for r in rows])
    np.testing.assert_allclose(x - x[0], drive.x - drive.x[0], atol=0.5)
    np.testing.assert_allclose(y - y[0], drive.y - drive.y[0], atol=0.5)
    checkpoints, _ = truth(drive)
    error = np.abs(np.array([r["checkpoints"] for r in rows]) - checkpoints)
    assert np.median(error) < 0.3 and error.max() < 2.0  # the quantised track, resampled by arc length


def test_gaps_in_the_steps_are_kept_and_one_second_is_ten_steps(tmp_path):
    drive = simulate(120, seed=0)
    steps = [*range(0, 50), *range(60, 120)]
    write_episode(tmp_path / "expert" / "0000.h5", drive, steps=steps, geo_ref=(0.0, 0.0))
    rows = scan(tmp_path).table.to_pylist()
    assert [r["frame"] for r in rows] == steps
    _, target = truth(drive, steps)
    np.testing.assert_allclose([r["target_speed"] for r in rows], target, atol=1e-5)
    assert rows[45]["target_speed"] == pytest.approx(0.0 if drive.brake[45] else drive.speed[49], abs=1e-5)


def test_images_are_never_read(tmp_path):
    """The generator's image datasets fail when read; reading one fails, scanning does not."""
    path = write_episode(tmp_path / "expert" / "0000.h5", simulate(30))
    with h5py.File(path) as file, pytest.raises(OSError):
        file["step_3/obs/central_rgb/data"][0, 0]
    assert all(scan(tmp_path).table["valid"].to_pylist())


def test_corrupt_steps_become_invalid_rows(tmp_path):
    path = write_episode(tmp_path / "expert" / "0000.h5", simulate(60), images="none")
    with h5py.File(path, "a") as file:
        del file["step_5/supervision/action"]
        del file["step_7/obs/gnss/imu"]
        file["step_7/obs/gnss/imu"] = np.arange(7, dtype=np.int64)
        file["step_9/obs/speed/speed"][0] = np.nan
        del file["step_11/obs/gnss/gnss"]
        file["step_11/obs/gnss/gnss"] = np.zeros(2, np.float32)
    rows = {r["frame"]: r for r in scan(tmp_path).table.to_pylist()}
    assert len(rows) == 60
    assert (rows[5]["error_kind"], rows[5]["error"]) == ("missing_dataset", "step_5: no supervision/action")
    assert rows[7]["error_kind"] == "bad_dtype" and "obs/gnss/imu has dtype int64" in rows[7]["error"]
    assert rows[9]["error_kind"] == "non_finite" and "obs/speed/speed" in rows[9]["error"]
    assert rows[11]["error_kind"] == "bad_shape"
    assert not any(rows[f]["valid"] for f in (5, 7, 9, 11))
    assert rows[6]["valid"] and rows[6]["target_speed"] is not None


def test_truncated_and_foreign_files_are_route_errors_and_the_rest_is_indexed(tmp_path):
    write_dataset(tmp_path / "data", episodes=3, steps=80)
    broken = tmp_path / "data" / "expert" / "0001.h5"
    size = broken.stat().st_size
    with open(broken, "r+b") as handle:
        handle.truncate(size // 2)
    (tmp_path / "data" / "expert" / "0002.h5").write_bytes(b"not an hdf5 file")
    out = tmp_path / "m.parquet"
    summary = index_dataset([tmp_path / "data"], out, fmt="roach", workers=1)
    assert summary.routes == 3 and summary.route_errors == 2 and summary.frames == 80
    check_manifest(out)
    frame = read_manifest(out)
    assert frame["route"].unique().to_list() == ["expert/0000.h5"]
    from datacur.manifest import read_metadata

    errors = {r["route"]: r["error"] for r in read_metadata(out)["routes"]}
    assert "expert/0002.h5: not a readable HDF5 file" in errors["expert/0002.h5"]
    assert errors["expert/0001.h5"] is not None and errors["expert/0000.h5"] is None


def test_auto_detection_and_stats_through_the_format_spec(tmp_path):
    root = tmp_path / "data"
    write_dataset(root, episodes=2, steps=60)
    assert detect_format(root) == "roach"
    stats = write_stats(
        root / "outputs" / "ep_stat_buffer_0.json", [episode_stat(), episode_stat(False, 0.6)]
    )
    out = tmp_path / "m.parquet"
    index_dataset([root], out, fmt=f"roach:stats={stats}", workers=1)
    frame = read_manifest(out)
    firsts = frame.group_by("route", maintain_order=True).first()
    assert firsts["route_status"].to_list() == ["Perfect", "Failed"]
    assert firsts["route_score"].to_list() == [100.0, pytest.approx(36.0)]
    assert firsts["route_completion"].to_list() == [100.0, 60.0]
    from datacur.manifest import read_metadata

    assert read_metadata(out)["lineage"][-1]["parameters"]["scanner_params"]["stats"] == str(stats)
    shifted = index_dataset(
        [root], tmp_path / "s.parquet", fmt=f"roach:stats={stats},first_episode=1", workers=1
    )
    assert shifted.routes == 2
    firsts = read_manifest(tmp_path / "s.parquet").group_by("route", maintain_order=True).first()
    assert firsts["route_status"].to_list() == [None, "Perfect"]  # entry 0 is episode 1


def test_route_fields_count_infractions_from_rates():
    fields = route_fields(episode_stat(True, 0.6, collisions_vehicle=4.0, red_light=2.0))  # 0.5 km
    assert fields["route_status"] == "Completed" and fields["route_score"] == pytest.approx(60.0)
    assert fields["infractions_collisions_vehicle"] == 2 and fields["infractions_red_light"] == 1
    assert fields["num_infractions"] == 3 and fields["infractions_min_speed_infractions"] == 0
    assert route_fields(episode_stat(False, timeout=1.0))["route_status"] == "Failed - Agent timed out"
    assert route_fields(None) == {"route_status": None, "route_score": None}


def test_bad_stats_files_are_plugin_errors(tmp_path):
    with pytest.raises(PluginError, match="cannot read it"):
        SCANNER.configure({**SCANNER.options, "stats": str(tmp_path / "missing.json")}, [tmp_path])
    (tmp_path / "bad.json").write_text('{"a": 1, "b": 2}')
    with pytest.raises(PluginError, match=r"expected \{\"hero\""):
        SCANNER.configure({**SCANNER.options, "stats": str(tmp_path / "bad.json")}, [tmp_path])


def run(*args):
    return CliRunner().invoke(cli, list(map(str, args)))


def test_cli_index_filter_weights_report_on_a_roach_manifest(tmp_path):
    root = tmp_path / "data"
    write_dataset(root, episodes=3, steps=200)
    stats = write_stats(tmp_path / "stats.json", [episode_stat()] * 3)
    raw, kept = tmp_path / "raw.parquet", tmp_path / "kept.parquet"
    result = run("index", root, "-o", raw, "--workers", "1", "--format", f"roach:stats={stats}")
    assert result.exit_code == 0, result.output
    assert "indexed 3 routes, 600 frames (0 invalid)" in result.output
    result = run("filter", raw, "-o", kept, "--filter", "recipe")
    assert result.exit_code == 0, result.output
    kept_frame = read_manifest(kept)
    assert 0 < kept_frame.height < 600 and set(kept_frame["keep_reason"]) <= {"label_change", "random"}
    assert run("weights", kept, "-o", tmp_path / "w.json").exit_code == 0
    result = run("report", raw, "--compare", kept, "-o", tmp_path / "r.html")
    assert result.exit_code == 0, result.output
    assert os.path.getsize(tmp_path / "r.html") > 10_000


def test_cli_bad_scanner_parameters_are_usage_errors(tmp_path):
    root = tmp_path / "data"
    write_dataset(root, episodes=1, steps=20)
    result = run("index", root, "-o", tmp_path / "m.parquet", "--format", "roach:stats=/no/such.json")
    assert result.exit_code == 2 and "cannot read it" in result.output
    result = run("index", root, "-o", tmp_path / "m.parquet", "--format", "roach:colour=red")
    assert result.exit_code == 2 and "scanner 'roach' has no parameter 'colour'" in result.output
    result = run("index", root, "-o", tmp_path / "m.parquet", "--format", "pdm-lite:x=1")
    assert result.exit_code == 2 and "scanner 'pdm-lite' has no parameter 'x'" in result.output
