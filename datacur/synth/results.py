"""The per-route leaderboard record (results.json.gz) of a synthetic route."""

from __future__ import annotations

from typing import Any

import numpy as np

from datacur.scanners.pdm_lite_schema import INFRACTION_KINDS
from datacur.synth.motion import DT
from datacur.synth.routes import RouteSpec, Simulation

PENALTY = {
    "collisions_vehicle": 0.6,
    "collisions_layout": 0.65,
    "collisions_pedestrian": 0.5,
    "red_light": 0.7,
}


def _at(rng: np.random.Generator, sim: Simulation) -> str:
    t = int(rng.integers(0, len(sim.pose.x)))
    return f"(x={sim.pose.x[t]:.3f}, y={sim.pose.y[t]:.3f}, z=0.032)"


def results_record(spec: RouteSpec, sim: Simulation, rng: np.random.Generator) -> dict[str, Any]:
    """A results.json.gz record whose status, infractions and scores agree with each other."""
    infractions: dict[str, list[str]] = {kind: [] for kind in INFRACTION_KINDS}
    penalty = 1.0
    completion = 100.0 if not spec.status.startswith("Failed") else round(float(rng.uniform(4.0, 96.0)), 3)
    outcome = spec.outcome
    if outcome == "min_speed":
        for _ in range(int(rng.integers(1, 3))):
            share = float(rng.uniform(40.0, 95.0))
            infractions["min_speed_infractions"].append(
                f"Average agent speed is {share:.2f}% of the surrounding traffic's one"
            )
            penalty *= 0.7 + 0.3 * share / 100.0
    elif outcome == "collision":
        kind = str(rng.choice(["collisions_vehicle", "collisions_layout", "collisions_pedestrian"]))
        other = {"collisions_vehicle": "vehicle.tesla.model3", "collisions_layout": "static.prop.streetbarrier",
                 "collisions_pedestrian": "walker.pedestrian.0012"}[kind]  # fmt: skip
        infractions[kind].append(
            f"Agent collided against object with type={other} and id={int(rng.integers(300, 2000))} at {_at(rng, sim)}"
        )
        penalty *= PENALTY[kind]
    elif outcome == "timeout":
        infractions["route_timeout"].append("Route timeout.")
    elif outcome == "blocked":
        infractions["vehicle_blocked"].append(f"Agent got blocked at {_at(rng, sim)}")
    elif outcome == "deviation":
        infractions["route_dev"].append(f"Agent deviated from the route at {_at(rng, sim)}")
    penalty = round(penalty, 6)
    duration_game = round(len(sim.drive.s) * DT, 3)
    month, day, hour, minute, second = spec.stamp
    return {
        "timestamp": f"2024-{month:02d}-{day:02d} {hour:02d}:{minute:02d}:{second:02d}",
        "index": spec.route_index,
        "route_id": f"RouteScenario_{spec.xml_stem.split('_')[0]}_rep{spec.repetition}",
        "status": spec.status,
        "num_infractions": sum(len(messages) for messages in infractions.values()),
        "infractions": infractions,
        "scores": {
            "score_route": completion,
            "score_penalty": penalty,
            "score_composed": round(completion * penalty, 6),
        },
        "meta": {
            "route_length": round(sim.route_length / (completion / 100.0), 3),
            "duration_game": duration_game,
            "duration_system": round(duration_game * float(rng.uniform(3.0, 9.0)), 3),
        },
    }
