"""Test data builders, in one place: hand-built manifests (route_rows, manifest, synthetic, write) and
PDM-Lite route folders built from the real sample frame (write_route, results, ...)."""

from __future__ import annotations

import copy
import gzip
import json
import math
from pathlib import Path

import numpy as np
import polars as pl
import pyarrow as pa

from datacur.manifest import lineage_step, new_metadata, write_manifest

# --- manifests ------------------------------------------------------------------------------------

ROUTE = "Accident/Town12_Rep0_1044_0_route0_11_27_14_03_59"
CHECKPOINTS = pl.List(pl.Array(pl.Float64, 2))
STRAIGHT = [[float(i + 1), 0.0] for i in range(10)]


def at_angle(degrees: float, points: int = 10) -> list[list[float]]:
    """`points` checkpoints all at `degrees` (x forward, y right), 1 m apart from 2.5 m."""
    radians = math.radians(degrees)
    return [[(2.5 + i) * math.cos(radians), (2.5 + i) * math.sin(radians)] for i in range(points)]


def route_rows(route: str = ROUTE, frames=10, **columns) -> list[dict]:
    """Rows of one route: `frames` (count or list of indices); each column a scalar, a list (one
    value per frame; for `checkpoints` a list is the points of every frame) or a dict {frame: value}
    overriding the default for those frames."""
    frames = list(range(frames)) if isinstance(frames, int) else list(frames)
    name = route.rsplit("/", 1)[-1]
    town = next((part for part in name.split("_") if part.startswith("Town")), None)
    rep = next((int(part[3:]) for part in name.split("_") if part.startswith("Rep")), None)
    defaults = {
        "root": "/data",
        "scenario": route.rsplit("/", 1)[0] if "/" in route else None,
        "town": town,
        "repetition": rep,
        "valid": True,
        "speed": 5.0,
        "target_speed": 5.0,
        "brake": False,
        "checkpoints": STRAIGHT,
        "route_status": "Perfect",
        "route_score": 100.0,
        "route_completion": 100.0,
        "num_infractions": 0,
        "infractions_min_speed_infractions": 0,
    }
    rows = []
    for position, frame in enumerate(frames):
        row = {"route": route, "frame": frame}
        for key, default in {**defaults, **columns}.items():
            value = columns.get(key, default)
            if isinstance(value, dict):
                value = value.get(frame, defaults.get(key))
            elif isinstance(value, list) and key != "checkpoints":  # checkpoints: a list is the points
                value = value[position]
            row[key] = value
        row["error"] = None if row["valid"] else "measurements/0000.json.gz: bad gzip"
        rows.append(row)
    return rows


SCHEMA = {
    "root": pl.String,
    "route": pl.String,
    "scenario": pl.String,
    "town": pl.String,
    "repetition": pl.Int32,
    "frame": pl.Int32,
    "valid": pl.Boolean,
    "error": pl.String,
    "speed": pl.Float64,
    "target_speed": pl.Float64,
    "brake": pl.Boolean,
    "checkpoints": CHECKPOINTS,
    "route_status": pl.String,
    "route_score": pl.Float64,
    "route_completion": pl.Float64,
    "num_infractions": pl.Int32,
    "infractions_min_speed_infractions": pl.Int32,
}


def manifest(*routes: list[dict]) -> pl.DataFrame:
    """A manifest frame from route_rows() lists."""
    rows = [row for rows in routes for row in rows]
    return pl.DataFrame(rows, schema=SCHEMA)


def synthetic(routes: int = 20, frames: int = 200, seed: int = 0, points: int = 10) -> pl.DataFrame:
    """A random manifest built with numpy: piecewise-constant target speeds, braking stretches,
    slowly turning paths with jitter, a few invalid frames, gaps, short point lists and bad routes."""
    rng = np.random.default_rng(seed)
    n = routes * frames
    route_index = np.repeat(np.arange(routes), frames)
    frame = np.tile(np.arange(frames), routes)
    keep = rng.random(n) > 0.02  # gaps: missing frame indices
    route_index, frame = route_index[keep], frame[keep]
    n = len(frame)

    def stretches(p_change: float, values: np.ndarray) -> np.ndarray:
        """Piecewise-constant: a new value where a change happens (prob. p_change), else the last."""
        fresh = pl.Series(np.where(rng.random(n) < p_change, values, np.nan)).fill_nan(None)
        return fresh.forward_fill().fill_null(values[0]).to_numpy()

    target = stretches(0.15, rng.choice([0.0, 4.0, 8.0, 12.5], n))
    brake = stretches(0.08, rng.choice([0.0, 0.0, 1.0], n)) > 0.5
    heading = np.cumsum(np.where(rng.random(n) < 0.2, rng.normal(0, 2, n), 0.0))
    bend = stretches(0.1, rng.normal(0, 0.5, n))
    lengths = np.where(rng.random(n) < 0.05, rng.integers(0, 10, n), points + 5)
    starts = np.concatenate([[0], np.cumsum(lengths)])
    total = int(starts[-1])
    owner = np.repeat(np.arange(n), lengths)
    step = np.arange(total) - starts[owner]
    angle = np.radians(heading[owner] + bend[owner] * step)
    distance = 2.5 + step
    flat = np.stack([distance * np.cos(angle), distance * np.sin(angle)], axis=1).ravel()
    points_array = pa.FixedSizeListArray.from_arrays(pa.array(flat), 2)
    checkpoints = pa.ListArray.from_arrays(pa.array(starts, type=pa.int32()), points_array)
    names = np.array([f"Scenario{r % 3}/Town{12 + r % 2}_Rep{r % 2}_{r}_route{r}" for r in range(routes)])
    status = np.array(["Perfect", "Completed", "Failed - Agent crashed", "Perfect"])[np.arange(routes) % 4]
    valid = rng.random(n) > 0.01
    return pl.DataFrame(
        {
            "root": pl.Series(["/data"] * n),
            "route": names[route_index],
            "scenario": np.array([f"Scenario{r % 3}" for r in range(routes)])[route_index],
            "town": np.array([f"Town{12 + r % 2}" for r in range(routes)])[route_index],
            "repetition": pl.Series(route_index % 2, dtype=pl.Int32),
            "frame": pl.Series(frame, dtype=pl.Int32),
            "valid": valid,
            "error": pl.select(
                pl.when(pl.lit(pl.Series(valid))).then(None).otherwise(pl.lit("bad gzip"))
            ).to_series(),
            "speed": target,
            "target_speed": target,
            "brake": brake,
            "checkpoints": pl.Series(checkpoints).cast(CHECKPOINTS),
            "route_status": status[route_index],
            "route_score": np.where(route_index % 4 == 1, 80.0, 100.0),
            "route_completion": np.where(route_index % 5 == 4, 60.0, 100.0),
            "num_infractions": pl.Series(np.where(route_index % 4 == 1, 2, 0), dtype=pl.Int32),
            "infractions_min_speed_infractions": pl.Series(
                np.where(route_index % 8 == 1, 2, 0), dtype=pl.Int32
            ),
        }
    )


def write(frame: pl.DataFrame, path: Path) -> Path:
    """`frame` as a manifest file with index-like metadata."""
    routes = [{"route": route} for route in frame["route"].unique(maintain_order=True).to_list()]
    metadata = new_metadata(
        "pdm-lite", ["/data"], 4.0, routes, [lineage_step("index", {}, None, frame.height)]
    )
    return write_manifest(frame, path, metadata)


def damage(path: Path, target: Path) -> Path:
    """A copy of the Parquet file `path` at `target` with the middle half of its data pages
    scrambled and its footer intact: the schema and metadata read, the rows do not."""
    data = bytearray(path.read_bytes())
    footer = int.from_bytes(data[-8:-4], "little")
    start, stop = 4, len(data) - 8 - footer
    for i in range(start + (stop - start) // 4, start + 3 * (stop - start) // 4):
        data[i] ^= 0x5A
    target.write_bytes(bytes(data))
    return target


# --- PDM-Lite route folders -----------------------------------------------------------------------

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


# --- indexed manifests on disk ----------------------------------------------------------------------


def docs_manifests(tmp_path_factory, name: str = "docs") -> dict[str, Path]:
    """A small synthetic dataset, its manifest and its filtered manifest, as the docs' examples use
    them: {"RAW": manifest, "FILTERED": filtered manifest, "ROOT": dataset root}."""
    from datacur.filtering import filter_manifest_file
    from datacur.indexing import index_dataset
    from datacur.synth import synthesize

    root = tmp_path_factory.mktemp(name) / "data"
    synthesize(root, routes=6, seed=1, faults=True, frames=(30, 60), sensors=("rgb", "lidar"))
    raw = root.parent / "raw.parquet"
    index_dataset([root], raw, workers=1)
    filtered, _ = filter_manifest_file(raw, root.parent / "filtered.parquet")
    return {"RAW": raw, "FILTERED": Path(filtered), "ROOT": root}
