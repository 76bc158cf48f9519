"""Where a synthetic dataset is damaged the way real collections are: which routes and frames."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Damage to one frame's measurements file.
FRAME_FAULTS = ("truncated_gzip", "empty_file", "bad_json", "missing_measurements")
#: Damage to a whole route: a folder with no frames at all, a route without results.json.gz.
ROUTE_FAULTS = ("empty_route", "missing_results")
FAULT_KINDS = FRAME_FAULTS + ROUTE_FAULTS


@dataclass(frozen=True)
class Fault:
    """One injected fault: route folder (relative path), frame index (None for a route fault), kind."""

    route: str
    frame: int | None
    kind: str


@dataclass
class FaultPlan:
    """Faults by route number: frame faults as frame -> kind, and the route-level kinds."""

    frames: dict[int, dict[int, str]]
    routes: dict[int, set[str]]

    def frame_faults(self, number: int) -> dict[int, str]:
        return self.frames.get(number, {})

    def has(self, number: int, kind: str) -> bool:
        return kind in self.routes.get(number, set())


def plan_faults(rng: np.random.Generator, frames_per_route: list[int], enabled: bool) -> FaultPlan:
    """At least one fault of each kind (about one per 20 routes), placed deterministically by `rng`.

    The empty route needs a second route to exist, so a one-route dataset gets only the others.
    """
    plan = FaultPlan(frames={}, routes={})
    routes = len(frames_per_route)
    if not enabled or routes == 0:
        return plan
    count = max(1, routes // 20)
    numbers = list(range(routes))
    if routes >= 2:
        empty = [int(n) for n in rng.choice(numbers, size=min(count, routes - 1), replace=False)]
        for number in empty:
            plan.routes.setdefault(number, set()).add("empty_route")
        numbers = [n for n in numbers if n not in empty]
    for number in rng.choice(numbers, size=min(count, len(numbers)), replace=False):
        plan.routes.setdefault(int(number), set()).add("missing_results")
    for kind in FRAME_FAULTS:
        for _ in range(count):
            number = int(rng.choice(numbers))
            taken = plan.frames.setdefault(number, {})
            free = [f for f in range(frames_per_route[number]) if f not in taken]
            if free:
                taken[int(rng.choice(free))] = kind
    return plan
