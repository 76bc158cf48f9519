"""Hand-built PDM-Lite route folders from the real sample frame, for exact scanner tests."""

from __future__ import annotations

import copy
import gzip
import json
from pathlib import Path

SAMPLE = Path(__file__).resolve().parent / "data" / "pdm-lite" / "measurements_real_frame.json"


def sample_measurements() -> dict:
    return json.loads(SAMPLE.read_text())


def write_route(
    root: Path,
    route_path: str,
    frames: int = 5,
    results: dict | None = None,
    sensors: tuple[str, ...] = ("rgb", "lidar"),
    **overrides,
) -> Path:
    """A route folder with `frames` valid measurements (the real sample, speed = frame index)."""
    folder = root / route_path
    (folder / "measurements").mkdir(parents=True)
    for sensor in sensors:
        (folder / sensor).mkdir()
    for index in range(frames):
        measurements = copy.deepcopy(sample_measurements())
        measurements.update(speed=float(index), **overrides)
        write_json_gz(folder / "measurements" / f"{index:04d}.json.gz", measurements)
        for sensor in sensors:
            suffix = ".laz" if sensor == "lidar" else ".jpg"
            (folder / sensor / f"{index:04d}{suffix}").write_bytes(
                b"\xff\xd8\xff" if suffix == ".jpg" else b"LASF"
            )
    if results is not None:
        write_json_gz(folder / "results.json.gz", results)
    return folder


def write_json_gz(path: Path, document) -> None:
    path.write_bytes(gzip.compress(json.dumps(document).encode(), mtime=0))


def results(status: str = "Perfect", score: float = 100.0, **infractions: int) -> dict:
    lists = {kind: [f"{kind} {i}" for i in range(n)] for kind, n in infractions.items()}
    return {
        "index": 0,
        "route_id": "0",
        "status": status,
        "num_infractions": sum(infractions.values()),
        "infractions": lists,
        "scores": {"score_route": 100.0, "score_penalty": score / 100, "score_composed": score},
        "meta": {"route_length": 100.0, "duration_game": 60.0, "duration_system": 120.0},
    }
