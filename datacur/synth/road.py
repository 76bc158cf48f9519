"""Random roads for synthetic routes: straights, curves, junctions, and the hazards along them."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from datacur.synth.motion import (
    DS,
    OBSTACLE,
    RED_LIGHT,
    STOP_SIGN,
    VEHICLE,
    WALKER,
    Bools,
    Event,
    Floats,
    Follow,
    Road,
    _smooth,
    cruise_speed,
    integrate_path,
)

KMH = 1 / 3.6
CAR_TYPES = (
    "vehicle.lincoln.mkz_2020",
    "vehicle.tesla.model3",
    "vehicle.audi.a2",
    "vehicle.mercedes.coupe_2020",
    "vehicle.nissan.patrol_2021",
    "vehicle.dodge.charger_2020",
    "vehicle.ford.crown",
    "vehicle.mini.cooper_s_2021",
)
WALKER_TYPES = tuple(f"walker.pedestrian.00{i:02d}" for i in range(1, 20))
OBSTACLE_TYPES = (
    "static.prop.warningconstruction",
    "static.prop.constructioncone",
    "static.prop.trafficwarning",
)


@dataclass(frozen=True)
class Environment:
    """How a kind of road is built: segment lengths, radii, limits and hazard frequencies."""

    name: str
    segment: tuple[float, float]  # length of a road segment between junctions (m)
    radius: tuple[float, float]  # radius range of gentle curves (m)
    limits: tuple[float, ...]  # speed limits (m/s) ...
    limit_weights: tuple[float, ...]  # ... and how often each occurs
    p_junction: float  # a junction follows a segment
    p_light: float  # a junction has a traffic light ...
    p_red: float  # ... that is red when the ego arrives
    p_stop_sign: float
    p_yield: float  # wait for crossing traffic at an unsignalised junction
    p_walker: float  # a pedestrian crosses after a junction
    p_follow: float  # a slower car ahead on a segment
    p_jam: float  # stopped traffic on a segment


URBAN = Environment(
    name="urban",
    segment=(35.0, 110.0),
    radius=(40.0, 250.0),
    limits=(30 * KMH, 40 * KMH, 50 * KMH, 60 * KMH),
    limit_weights=(0.87, 0.03, 0.04, 0.06),
    p_junction=0.85,
    p_light=0.5,
    p_red=0.82,
    p_stop_sign=0.2,
    p_yield=0.35,
    p_walker=0.07,
    p_follow=0.25,
    p_jam=0.3,
)
INTERURBAN = Environment(
    name="interurban",
    segment=(90.0, 260.0),
    radius=(60.0, 500.0),
    limits=(50 * KMH, 55 * KMH, 60 * KMH, 70 * KMH, 80 * KMH),
    limit_weights=(0.2, 0.3, 0.3, 0.12, 0.08),
    p_junction=0.5,
    p_light=0.4,
    p_red=0.6,
    p_stop_sign=0.2,
    p_yield=0.2,
    p_walker=0.03,
    p_follow=0.35,
    p_jam=0.1,
)
HIGHWAY = Environment(
    name="highway",
    segment=(200.0, 600.0),
    radius=(300.0, 1500.0),
    limits=(70 * KMH, 80 * KMH, 90 * KMH, 100 * KMH),
    limit_weights=(0.3, 0.3, 0.2, 0.2),
    p_junction=0.15,
    p_light=0.0,
    p_red=0.0,
    p_stop_sign=0.0,
    p_yield=0.0,
    p_walker=0.0,
    p_follow=0.6,
    p_jam=0.5,
)
ENVIRONMENTS = {env.name: env for env in (URBAN, INTERURBAN, HIGHWAY)}
MAX_TARGET = 20.0  # the expert never targets more than this (m/s)
JUNCTION_SPEED = 6.5  # target speed cap inside junctions (m/s)


class _Builder:
    """Accumulates road segments as per-sample arrays plus events and target points."""

    def __init__(self, rng: np.random.Generator):
        self.rng = rng
        self.curvature: list[Floats] = []
        self.limit: list[Floats] = []
        self.junction: list[Bools] = []
        self.length = 0.0
        self.targets: list[tuple[float, int]] = []
        self.events: list[Event] = []
        self.follows: list[Follow] = []
        self.actor = int(rng.integers(200, 400))

    def add(self, length: float, curvature: float, limit: float, junction: bool) -> None:
        n = max(int(round(length / DS)), 1)
        self.curvature.append(np.full(n, curvature))
        self.limit.append(np.full(n, limit))
        self.junction.append(np.full(n, junction))
        self.length += n * DS

    def next_actor(self) -> int:
        self.actor += int(self.rng.integers(1, 40))
        return self.actor


def _segment(b: _Builder, env: Environment, limit: float) -> None:
    rng = b.rng
    length = rng.uniform(*env.segment)
    curvature = 0.0 if rng.random() < 0.55 else rng.choice([-1, 1]) / rng.uniform(*env.radius)
    start = b.length
    for s in np.arange(start + 50.0, start + length, 60.0):
        b.targets.append((float(s), 4))
    if rng.random() < env.p_follow:
        s0 = start + rng.uniform(0.0, 0.4) * length
        speed = min(limit, MAX_TARGET) * rng.uniform(0.15, 0.8)
        car = str(rng.choice(CAR_TYPES))
        b.follows.append(Follow(s0, s0 + rng.uniform(30, 120), speed, b.next_actor(), car, rng.uniform(0, 6)))
    if rng.random() < env.p_jam:
        s = start + rng.uniform(0.3, 0.9) * length
        wait, creep = int(rng.integers(40, 200)), int(rng.integers(8, 40))
        car = str(rng.choice(CAR_TYPES))
        b.events.append(Event(s, VEHICLE, wait, creep, rng.uniform(0.3, 3.0), b.next_actor(), car))
    b.add(length, curvature, limit, False)


def _junction(b: _Builder, env: Environment, limit: float) -> None:
    rng = b.rng
    turn = rng.choice([1, 2, 3], p=[0.3, 0.3, 0.4])  # RoadOption left, right, straight
    radius = rng.uniform(7.0, 16.0)
    entry = b.length
    b.targets.append((entry, int(turn)))
    control = rng.random()
    if control < env.p_light:
        if rng.random() < env.p_red:
            b.events.append(Event(entry - 1.5, RED_LIGHT, int(rng.integers(60, 240)), 0, 0.0, b.next_actor()))
    elif control < env.p_light + env.p_stop_sign:
        b.events.append(Event(entry - 1.0, STOP_SIGN, int(rng.integers(3, 10)), 0, 0.0, b.next_actor()))
    elif rng.random() < env.p_yield:
        car = str(rng.choice(CAR_TYPES))
        wait, creep = int(rng.integers(6, 40)), int(rng.integers(6, 30))
        b.events.append(Event(entry - 1.0, VEHICLE, wait, creep, rng.uniform(0.8, 3.5), b.next_actor(), car))
    if turn == 3:
        b.add(rng.uniform(15.0, 30.0), 0.0, limit, True)
    else:
        sign = -1.0 if turn == 1 else 1.0  # CARLA yaw grows to the right
        b.add(radius * np.pi / 2, sign / radius, limit, True)
    b.targets.append((b.length, 4))
    if rng.random() < env.p_walker:
        _walker(b, b.length + 4.0, (8, 40))


def _walker(b: _Builder, s: float, wait: tuple[int, int], occluded: bool = False) -> None:
    """A pedestrian crossing at `s`: the ego waits, then creeps on while they clear the lane.
    `occluded`: they step out from behind a parked car (the LiDAR does not see them before)."""
    rng = b.rng
    walker = str(rng.choice(WALKER_TYPES))
    frames, creep = int(rng.integers(*wait)), int(rng.integers(3, 12))
    actor = b.next_actor()
    b.events.append(Event(s, WALKER, frames, creep, rng.uniform(1.0, 3.0), actor, walker, occluded))


def _special(b: _Builder, special: str, at: float, limit: float) -> float | None:
    """The scenario's own hazard near path position `at`; returns where an obstacle is bypassed."""
    rng = b.rng
    if special == "obstacle":
        kind = str(rng.choice(OBSTACLE_TYPES))
        b.events.append(Event(at - 8.0, OBSTACLE, int(rng.integers(30, 150)), 0, 0.0, b.next_actor(), kind))
        return at
    if special in ("walker", "hidden_walker"):
        _walker(b, at, (10, 50), occluded=special == "hidden_walker")
    elif special == "cut_in":
        car = str(rng.choice(CAR_TYPES))
        speed = min(limit, MAX_TARGET) * rng.uniform(0.3, 0.6)
        b.follows.append(Follow(at, at + rng.uniform(60, 160), speed, b.next_actor(), car, rng.uniform(0, 6)))
    elif special == "red_light":
        b.events.append(Event(at, RED_LIGHT, int(rng.integers(40, 160)), 0, 0.0, b.next_actor()))
    return None


def build_road(
    rng: np.random.Generator, length: float, env: Environment, special: str, special_at: float
) -> Road:
    """A random road at least `length` metres long in environment `env`, with its hazards."""
    b = _Builder(rng)
    weights = np.array(env.limit_weights) / sum(env.limit_weights)
    limit = float(rng.choice(env.limits, p=weights))
    b.add(rng.uniform(20.0, 40.0), 0.0, limit, False)
    special_pending, bypass = True, None
    while b.length < length:
        if rng.random() < 0.35:
            limit = float(rng.choice(env.limits, p=weights))
        _segment(b, env, limit)
        if special_pending and b.length > special_at:
            bypass, special_pending = _special(b, special, special_at, limit), False
        if rng.random() < env.p_junction:
            _junction(b, env, limit)
    curvature = _smooth(np.concatenate(b.curvature), int(6.0 / DS))
    limit_arr = np.concatenate(b.limit)
    junction = np.concatenate(b.junction)
    x, y, heading = integrate_path(
        curvature, rng.uniform(-300, 300), rng.uniform(-300, 300), rng.uniform(-np.pi, np.pi)
    )
    shift = np.zeros_like(x)
    cap = np.minimum(limit_arr, MAX_TARGET)
    if bypass is not None:
        grid = np.arange(len(x)) * DS
        ramp_in = np.clip((grid - (bypass - 7.0)) / 15.0, 0, 1)
        ramp_out = np.clip(((bypass + 40.0) - grid) / 15.0, 0, 1)
        profile = np.minimum(ramp_in, ramp_out)
        shift = -3.3 * (0.5 - 0.5 * np.cos(np.pi * profile))  # to the left
        cap = np.where(profile > 0, np.minimum(cap, rng.uniform(4.5, 6.5)), cap)
    cruise = cruise_speed(curvature, cap, junction, JUNCTION_SPEED)
    events = _tidy_events(b.events)
    follows = sorted(b.follows, key=lambda f: f.s0)
    targets = sorted(b.targets)
    return Road(
        x=x,
        y=y,
        heading=heading,
        curvature=curvature,
        limit=limit_arr,
        cruise=cruise,
        junction=junction,
        shift=shift,
        targets=np.array([t for t, _ in targets]),
        target_options=np.array([o for _, o in targets], dtype=np.int64),
        events=events,
        follows=follows,
    )


def _tidy_events(events: list[Event]) -> list[Event]:
    """Events sorted along the path, dropping any within 8 m of the previous one."""
    kept: list[Event] = []
    for event in sorted(events, key=lambda e: e.s):
        if event.s > 8.0 and (not kept or event.s - kept[-1].s > 8.0):
            kept.append(event)
    return kept
