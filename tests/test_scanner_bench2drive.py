import copy
import gzip
import json
import math
from pathlib import Path

import numpy as np
import polars as pl
import pytest
from conftest import check_manifest

from datacur.indexing import detect_format, index_dataset
from datacur.manifest import read_manifest
from datacur.scanners.bench2drive import SCANNER
from datacur.scanners.bench2drive_scan import derive_labels

SAMPLE = Path(__file__).resolve().parent / "data" / "bench2drive" / "anno_real_frame_excerpt.json"
CLIP = "Accident_Town03_Route156_Weather0"


def write_clip(root: Path, poses: list[tuple[float, float, float, float]], should_brake=None) -> Path:
    """A clip whose frame i has (x, y, yaw in rad, speed) = poses[i]; theta = yaw + pi/2 (IMU compass)."""
    sample = json.loads(SAMPLE.read_text())
    folder = root / CLIP
    (folder / "anno").mkdir(parents=True)
    (folder / "camera" / "rgb_front").mkdir(parents=True)
    for i, (x, y, yaw, speed) in enumerate(poses):
        anno = copy.deepcopy(sample)
        anno.update(
            x=x,
            y=y,
            theta=yaw + math.pi / 2,
            speed=speed,
            should_brake=bool(should_brake and should_brake[i]),
        )
        (folder / "anno" / f"{i:05d}.json.gz").write_bytes(gzip.compress(json.dumps(anno).encode(), mtime=0))
        (folder / "camera" / "rgb_front" / f"{i:05d}.jpg").write_bytes(b"\xff\xd8\xff")
    return folder


def test_straight_drive_gives_points_ahead_on_the_x_axis(tmp_path):
    yaw = math.radians(30)  # heading 30 deg in the world; 1 m per frame
    poses = [(10 + i * math.cos(yaw), 5 + i * math.sin(yaw), yaw, 10.0 + i) for i in range(40)]
    write_clip(tmp_path, poses)
    rows = SCANNER.scan_route(tmp_path, tmp_path / CLIP).table.to_pylist()
    first = rows[0]
    assert first["scenario"] == "Accident" and first["town"] == "Town03" and first["route_id"] == 156
    np.testing.assert_allclose(first["checkpoints"], [[2.5 + k, 0.0] for k in range(20)], atol=1e-9)
    assert first["target_speed"] == pytest.approx(20.0)  # speed 10 frames (1 s) later
    assert rows[-1]["target_speed"] == pytest.approx(49.0)  # the end of the clip: the last speed
    np.testing.assert_allclose(rows[-1]["checkpoints"], [[0.0, 0.0]] * 20, atol=1e-9)  # nothing ahead
    np.testing.assert_allclose(rows[30]["checkpoints"][-1], [9.0, 0.0], atol=1e-9)  # padded with the end
    assert first["rgb_front_path"] == f"{CLIP}/camera/rgb_front/00000.jpg"


def test_a_right_turn_bends_the_points_to_the_right():
    # CARLA's world is left-handed: a right turn increases the yaw.
    angles = np.linspace(0, np.pi / 2, 60)
    radius = 20.0
    x, y = radius * np.sin(angles), radius * (1 - np.cos(angles))
    frames = np.arange(60)
    points, _ = derive_labels(frames, x, y, angles + np.pi / 2, np.ones(60), np.zeros(60, bool), 10.0)
    assert (points[0, 5:, 1] > 0).all()  # y right is positive
    assert points[0, 0, 0] == pytest.approx(2.5, abs=0.05)


def test_should_brake_zeroes_the_target_speed(tmp_path):
    poses = [(float(i), 0.0, 0.0, 5.0) for i in range(15)]
    write_clip(tmp_path, poses, should_brake=[i == 3 for i in range(15)])
    rows = SCANNER.scan_route(tmp_path, tmp_path / CLIP).table.to_pylist()
    assert rows[3]["target_speed"] == 0.0 and rows[3]["brake"] is True and rows[2]["brake"] is False


def test_broken_anno_is_an_invalid_row_and_labels_skip_it(tmp_path):
    folder = write_clip(tmp_path, [(float(i), 0.0, 0.0, float(i)) for i in range(12)])
    (folder / "anno" / "00004.json.gz").write_bytes(b"")
    (folder / "camera" / "rgb_front" / "00020.jpg").write_bytes(b"\xff\xd8\xff")
    rows = SCANNER.scan_route(tmp_path, folder).table.to_pylist()
    assert [r["frame"] for r in rows] == [*range(12), 20]
    assert rows[4]["error_kind"] == "empty_file" and rows[12]["error_kind"] == "missing_file"
    assert rows[0]["target_speed"] == 10.0 and rows[5]["target_speed"] == 11.0


def test_index_detects_and_writes_a_manifest(tmp_path):
    write_clip(tmp_path / "b2d", [(float(i), 0.0, 0.0, 1.0) for i in range(5)])
    assert detect_format(tmp_path / "b2d") == "bench2drive"
    out = tmp_path / "m.parquet"
    index_dataset([tmp_path / "b2d"], out, workers=1)
    frame = read_manifest(out)
    assert frame.height == 5 and frame["valid"].all() and frame["route_status"].null_count() == 5
    assert frame.filter(pl.col("frame") == 0)["checkpoints"].to_list()[0][0] == [2.5, 0.0]
    check_manifest(out)


def test_filter_a_bench2drive_manifest(tmp_path):
    from click.testing import CliRunner

    from datacur.cli import cli

    write_clip(tmp_path / "b2d", [(float(i), 0.0, 0.0, float(i % 7)) for i in range(30)])
    out = tmp_path / "m.parquet"
    index_dataset([tmp_path / "b2d"], out, workers=1)
    refused = CliRunner().invoke(cli, ["filter", str(out), "-o", str(tmp_path / "f.parquet")])
    assert refused.exit_code == 1 and "need --route-policy all" in refused.output
    result = CliRunner().invoke(
        cli, ["filter", str(out), "--route-policy", "all", "-o", str(tmp_path / "f.parquet")]
    )
    assert result.exit_code == 0, result.output
    check_manifest(tmp_path / "f.parquet", "--filtered")
    # a preset that takes --route-policy gives the same advice, and it works
    paper = ["filter", str(out), "--preset", "paper", "-o", str(tmp_path / "p.parquet")]
    refused = CliRunner().invoke(cli, paper)
    assert refused.exit_code == 1 and "need --route-policy all" in refused.output
    assert CliRunner().invoke(cli, [*paper, "--route-policy", "all"]).exit_code == 0
    # one that fixes its route rule says it cannot run here, not to give an option it refuses
    refused = CliRunner().invoke(cli, ["filter", str(out), "--preset", "tfpp-loader"])
    assert refused.exit_code == 1 and refused.output.splitlines() == [
        "error: preset 'tfpp-loader' (its filter 'route-policy') needs column(s) num_infractions, "
        "infractions_min_speed_infractions, "
        "which the manifest lacks; the preset cannot run on this manifest "
        "(`datacur presets tfpp-loader` lists its steps)"
    ]


def test_a_non_finite_label_is_non_finite_and_other_values_keep_nan(tmp_path):
    folder = write_clip(tmp_path, [(float(i), 0.0, 0.0, 5.0) for i in range(3)])
    for frame, extra in ((1, {"speed": math.nan}), (2, {"throttle": math.inf})):
        path = folder / "anno" / f"{frame:05d}.json.gz"
        anno = {**json.loads(gzip.decompress(path.read_bytes())), **extra}
        path.write_bytes(gzip.compress(json.dumps(anno).encode(), mtime=0))  # writes NaN / Infinity
    scan = SCANNER.scan_route(tmp_path, folder)
    rows = scan.table.to_pylist()
    assert [r["valid"] for r in rows] == [True, False, True]
    assert rows[1]["error_kind"] == "non_finite" and rows[1]["error"].endswith("non-finite number in speed")
    assert rows[2]["throttle"] == math.inf
    files = [p for p in folder.rglob("*") if p.is_file()]
    assert scan.info["disk_bytes"] == sum(p.stat().st_size for p in files)
