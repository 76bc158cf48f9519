"""Roach-layout episodes for the tests (docs/formats/roach-hdf5.md): one HDF5 file per episode,
`step_N` groups with the writer's dataset names and dtypes, from a simulated drive in CARLA's world.

The motion is a bicycle-like drive at 10 Hz: accelerate, cruise, a curve, a stop (braking), drive
on. Positions are turned into GNSS with CARLA's own transform (`_location_to_gps` of the
leaderboard: a Mercator projection around the map's geo-reference), the compass is CARLA's
(0 = north, clockwise, = yaw + pi/2).

Image datasets hold no pixels the scanner may read: by default they are external storage pointing
at a file that does not exist, so reading one fails (a scanner that loads images cannot pass).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

EARTH_RADIUS = 6378137.0
#: The geo-reference of CARLA's towns' OpenDRIVE files (`+lat_0=49 +lon_0=8`): not zero, so the
#: projection's cos(latitude) matters; there float32 GNSS resolves ~0.4 m north-south.
LAT_REF, LON_REF = 49.0, 8.0
IMAGE_SHAPE = (256, 900, 3)


@dataclass
class Drive:
    """Ground truth of one simulated episode, per step: CARLA world x, y (m), yaw (rad), speed (m/s),
    the expert's throttle, steer, brake, and the command."""

    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray
    speed: np.ndarray
    throttle: np.ndarray
    steer: np.ndarray
    brake: np.ndarray
    command: np.ndarray

    def __len__(self) -> int:
        return len(self.x)


def simulate(steps: int = 300, seed: int = 0) -> Drive:
    """A plausible drive: speed up to ~8 m/s, a left curve, a stop of 3 s, then on."""
    rng = np.random.default_rng(seed)
    dt = 0.1
    x, y, yaw, speed = 10.0, -20.0, math.radians(35.0), 0.0
    rows = []
    for step in range(steps):
        stopping = 0.55 * steps <= step < 0.55 * steps + 30
        target = 0.0 if stopping else 8.0 + rng.normal(0, 0.1)
        turn_rate = math.radians(-12.0) if 0.25 * steps <= step < 0.4 * steps else 0.0  # left: yaw down
        brake = 1.0 if stopping and speed > 0.0 else 0.0
        throttle = 0.0 if brake else float(np.clip((target - speed) * 0.5, 0.0, 0.75))
        steer = float(np.clip(turn_rate * 2.0, -1.0, 1.0))
        command = 1 if turn_rate else 4
        rows.append((x, y, yaw, speed, throttle, steer, brake, command))
        accel = -6.0 if brake else 3.0 * throttle - 0.2
        speed = max(0.0, speed + accel * dt)
        yaw += turn_rate * dt
        x += speed * dt * math.cos(yaw)
        y += speed * dt * math.sin(yaw)
    columns = [np.array(c) for c in zip(*rows, strict=True)]
    return Drive(*columns)


def to_gps(
    x: np.ndarray, y: np.ndarray, lat_ref: float = LAT_REF, lon_ref: float = LON_REF
) -> tuple[np.ndarray, np.ndarray]:
    """CARLA's location -> (latitude, longitude) in degrees (leaderboard `_location_to_gps`)."""
    scale = math.cos(math.radians(lat_ref))
    mx = scale * math.radians(lon_ref) * EARTH_RADIUS + x
    my = scale * EARTH_RADIUS * math.log(math.tan(math.radians(90.0 + lat_ref) / 2)) - y
    lon = np.degrees(mx / (EARTH_RADIUS * scale))
    lat = np.degrees(2 * np.arctan(np.exp(my / (EARTH_RADIUS * scale)))) - 90.0
    return lat, lon


def write_episode(
    path: Path,
    drive: Drive,
    steps: list[int] | None = None,
    images: str = "external",
    first_carla_frame: int = 5000,
    geo_ref: tuple[float, float] = (LAT_REF, LON_REF),
) -> Path:
    """`drive` as a Roach episode file; `steps` the step numbers to save (default: all, in order).

    images: "external" (unreadable pixels, see the module doc), "zeros" (small real arrays) or "none".
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    lat, lon = to_gps(drive.x, drive.y, *geo_ref)
    compass = (drive.yaw + math.pi / 2) % (2 * math.pi)
    forward = drive.speed  # no side slip in this simulation
    with h5py.File(path, "w") as file:
        for step in range(len(drive)) if steps is None else steps:
            group = file.create_group(f"step_{step}")
            group.attrs["critical"] = bool(drive.brake[step] > 0)
            rgb = group.create_group("obs/central_rgb")
            rgb.create_dataset("frame", data=np.int64(first_carla_frame + step))
            if images == "external":
                missing = path.parent / f".pixels-never-written-{path.stem}-{step}"
                rgb.create_dataset(
                    "data",
                    shape=IMAGE_SHAPE,
                    dtype=np.uint8,
                    external=[(str(missing), 0, int(np.prod(IMAGE_SHAPE)))],
                )
            elif images == "zeros":
                rgb.create_dataset("data", data=np.zeros((8, 16, 3), np.uint8))
            gnss = group.create_group("obs/gnss")
            gnss.create_dataset("gnss", data=np.array([lat[step], lon[step], 0.3], np.float32))
            imu = [0.0, 0.0, 9.81, 0.0, 0.0, 0.0, compass[step]]
            gnss.create_dataset("imu", data=np.array(imu, np.float32))
            target = min(step + 40, len(drive) - 1)
            gnss.create_dataset("target_gps", data=np.array([lat[target], lon[target], 0.0], np.float32))
            gnss.create_dataset("command", data=np.array([drive.command[step]], np.int8))
            speed = group.create_group("obs/speed")
            for name in ("speed", "speed_xy", "forward_speed"):
                speed.create_dataset(name, data=np.array([forward[step]], np.float32))
            supervision = group.create_group("supervision")
            action = [drive.throttle[step], drive.steer[step], drive.brake[step]]
            supervision.create_dataset("action", data=np.array(action, np.float32))
            supervision.create_dataset("speed", data=np.array([forward[step]], np.float32))
    return path


def write_dataset(
    root: Path, episodes: int = 2, steps: int = 300, geo_ref: tuple[float, float] = (LAT_REF, LON_REF)
) -> list[Drive]:
    """`root/expert/0000.h5 ...` with one simulated drive each; returns the drives."""
    drives = [simulate(steps, seed=index) for index in range(episodes)]
    for index, drive in enumerate(drives):
        write_episode(root / "expert" / f"{index:04d}.h5", drive, geo_ref=geo_ref)
    return drives


def write_stats(path: Path, episodes: list[dict]) -> Path:
    """An `ep_stat_buffer_<env_idx>.json` as Roach's data_collect.py writes it: {"hero": [stat, ...]}."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"hero": episodes}, indent=4, sort_keys=True))
    return path


def episode_stat(completed: bool = True, score: float = 1.0, **rates: float) -> dict:
    """One episode's statistics, with the writer's keys (infractions are counts per km completed)."""
    stat = {
        "score_route": 1.0 if completed else 0.6,
        "score_penalty": score,
        "score_composed": (1.0 if completed else 0.6) * score,
        "length": 300,
        "reward": 120.5,
        "timeout": 0.0,
        "is_route_completed": float(completed),
        "is_route_completed_nocrash": float(completed),
        "route_completed_in_km": 0.5,
        "route_length_in_km": 0.5 if completed else 0.8,
        "percentage_outside_lane": 0.0,
        "percentage_wrong_lane": 0.0,
        "collisions_layout": 0.0,
        "collisions_vehicle": 0.0,
        "collisions_pedestrian": 0.0,
        "collisions_others": 0.0,
        "red_light": 0.0,
        "light_passed": 1,
        "encounter_light": 1,
        "stop_infraction": 0.0,
        "stop_passed": 0,
        "encounter_stop": 0,
        "route_dev": 0.0,
        "vehicle_blocked": 0.0,
    }
    stat.update(rates)
    return stat
