"""What each synthetic route is: scenario, town, folder name, leaderboard outcome, and its simulation."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from datacur.synth.motion import DT, Drive, Pose, Road, drive, pose
from datacur.synth.road import ENVIRONMENTS, build_road

#: Scenario folder -> (road environment, the scenario's own hazard).
SCENARIOS = {
    "Accident": ("urban", "obstacle"),
    "AccidentTwoWays": ("urban", "obstacle"),
    "BlockedIntersection": ("urban", "red_light"),
    "ConstructionObstacle": ("urban", "obstacle"),
    "ConstructionObstacleTwoWays": ("urban", "obstacle"),
    "ControlLoss": ("urban", "none"),
    "DynamicObjectCrossing": ("urban", "hidden_walker"),  # steps out from behind a parked car
    "EnterActorFlow": ("highway", "cut_in"),
    "HardBreakRoute": ("interurban", "cut_in"),
    "HazardAtSideLane": ("interurban", "obstacle"),
    "HighwayCutIn": ("highway", "cut_in"),
    "HighwayExit": ("interurban", "none"),
    "InterurbanActorFlow": ("interurban", "cut_in"),
    "InvadingTurn": ("urban", "none"),
    "MergerIntoSlowTraffic": ("interurban", "cut_in"),
    "NonSignalizedJunctionLeftTurn": ("urban", "none"),
    "NonSignalizedJunctionRightTurn": ("urban", "none"),
    "OppositeVehicleRunningRedLight": ("urban", "red_light"),
    "ParkedObstacle": ("urban", "obstacle"),
    "ParkingCutIn": ("urban", "cut_in"),
    "ParkingExit": ("urban", "none"),
    "PedestrianCrossing": ("urban", "walker"),
    "SignalizedJunctionLeftTurn": ("urban", "red_light"),
    "SignalizedJunctionRightTurn": ("urban", "red_light"),
    "StaticCutIn": ("urban", "cut_in"),
    "VehicleTurningRoute": ("urban", "walker"),
    "YieldToEmergencyVehicle": ("interurban", "cut_in"),
    "noScenarios": ("urban", "none"),
}
TOWNS = (
    "Town01",
    "Town02",
    "Town03",
    "Town04",
    "Town05",
    "Town06",
    "Town07",
    "Town10HD",
    "Town12",
    "Town13",
    "Town15",
)
TOWN_WEIGHTS = (0.04, 0.04, 0.05, 0.06, 0.05, 0.05, 0.03, 0.05, 0.35, 0.2, 0.08)

#: Amplitude range (m) of each of the three sine waves of lateral tracking error.
WOBBLE = (0.008, 0.045)

#: Leaderboard outcomes, dealt from a shuffled deck so every 20 routes hold each one.
STATUS_DECK = (
    ("Perfect", "none"),
    ("Perfect", "none"),
    ("Perfect", "none"),
    ("Perfect", "none"),
    ("Perfect", "none"),
    ("Perfect", "none"),
    ("Perfect", "none"),
    ("Perfect", "none"),
    ("Completed", "min_speed"),
    ("Completed", "min_speed"),
    ("Completed", "min_speed"),
    ("Completed", "min_speed"),
    ("Completed", "collision"),
    ("Completed", "collision"),
    ("Failed - Agent timed out", "timeout"),
    ("Failed - Simulation crashed", "none"),
    ("Failed", "none"),
    ("Failed - Agent got blocked", "blocked"),
    ("Failed - Agent deviated from the route", "deviation"),
    ("Failed - Agent crashed", "none"),
)


@dataclass(frozen=True)
class RouteSpec:
    """The identity and outcome of one synthetic route folder."""

    number: int
    scenario: str
    town: str
    repetition: int
    xml_stem: str
    route_index: int
    stamp: tuple[int, int, int, int, int]  # month, day, hour, minute, second
    status: str
    outcome: str  # which infractions the results hold
    failed_folder: bool
    nested_set: str | None  # extra folder level, e.g. "part2"
    frames: int

    @property
    def folder(self) -> str:
        month, day, hour, minute, second = self.stamp
        name = f"{self.town}_Rep{self.repetition}_{self.xml_stem}_route{self.route_index}"
        name += f"_{month:02d}_{day:02d}_{hour:02d}_{minute:02d}_{second:02d}"
        return f"FAILED_{name}" if self.failed_folder else name

    @property
    def relative(self) -> str:
        parts = [self.nested_set] if self.nested_set else []
        return "/".join([*parts, self.scenario, self.folder])


def plan_routes(
    rng: np.random.Generator, routes: int, frames: tuple[int, int], nested: float
) -> list[RouteSpec]:
    """Specs of `routes` route folders: scenarios, towns, repetitions, outcomes, unique names."""
    names = list(SCENARIOS)
    deck: list[tuple[str, str]] = []
    specs: list[RouteSpec] = []
    base_xml = int(rng.integers(100, 2000))
    month, day = int(rng.integers(1, 13)), int(rng.integers(1, 28))
    clock = int(rng.integers(0, 86400 // 2))
    forced_failed = False
    for number in range(routes):
        if not deck:
            deck = [STATUS_DECK[i] for i in rng.permutation(len(STATUS_DECK))]
        status, outcome = deck.pop()
        scenario = str(names[number % len(names)] if number < len(names) else rng.choice(names))
        town = str(rng.choice(TOWNS, p=np.array(TOWN_WEIGHTS) / sum(TOWN_WEIGHTS)))
        # a few routes are repetitions of the previous route's xml (same road, new run)
        repeat = specs and rng.random() < 0.15 and specs[-1].repetition < 2
        if repeat:
            prev = specs[-1]
            scenario, town, xml_stem, route_index = prev.scenario, prev.town, prev.xml_stem, prev.route_index
            repetition = prev.repetition + 1
        else:
            xml_stem, route_index, repetition = f"{base_xml + number}_{int(rng.integers(0, 3))}", number, 0
        clock += int(rng.integers(120, 1500))
        stamp = (month, day, (clock // 3600) % 24, (clock // 60) % 60, clock % 60)
        failed = status.startswith("Failed") and (not forced_failed or rng.random() < 0.4)
        forced_failed = forced_failed or failed
        nested_set = f"part{int(rng.integers(1, 3))}" if rng.random() < nested else None
        n_frames = int(rng.integers(frames[0], frames[1] + 1))
        if repeat:
            n_frames = specs[-1].frames
        specs.append(
            RouteSpec(
                number, scenario, town, repetition, xml_stem, route_index, stamp, status, outcome, failed,
                nested_set, n_frames,
            )
        )  # fmt: skip
    return specs


@dataclass
class Simulation:
    """Everything the files of one route are written from."""

    road: Road
    drive: Drive
    pose: Pose
    route_end: float
    route_length: float


def simulate(spec: RouteSpec, road_rng: np.random.Generator, rng: np.random.Generator) -> Simulation:
    """Drive one route: a road from `road_rng` (shared by repetitions), behaviour from `rng`."""
    env_name, special = SCENARIOS[spec.scenario]
    if road_rng.random() < 0.1:
        env_name = str(road_rng.choice(list(ENVIRONMENTS), p=[0.6, 0.3, 0.1]))
    env = ENVIRONMENTS[env_name]
    top = max(env.limits)
    length = spec.frames * DT * min(top, 20.0) + 120.0
    special_at = 30.0 + road_rng.uniform(0.15, 0.5) * spec.frames * DT * min(top, 20.0) * 0.45
    road = build_road(road_rng, length, env, special, special_at)
    start = float(rng.uniform(2.0, 6.0))
    motion = drive(road, spec.frames, start, finish_moving=spec.outcome not in ("timeout", "blocked"))
    route_end = float(motion.s[-1] + rng.uniform(3.6, 9.0))
    n_waves = 3
    wobble = (
        rng.uniform(*WOBBLE, n_waves) * rng.choice([0.5, 1.0, 1.5]),
        rng.uniform(8.0, 45.0, n_waves),
        rng.uniform(0, 2 * np.pi, n_waves),
    )
    ego = pose(road, motion, route_end, wobble)
    return Simulation(road, motion, ego, route_end, route_end - start)
