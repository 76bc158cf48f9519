"""Per-frame records of a simulated route: measurements dicts and boxes lists, as PDM-Lite writes them."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from datacur.synth.motion import (
    DS,
    HAZARD_FLAGS,
    OBSTACLE,
    RED_LIGHT,
    STOP_SIGN,
    VEHICLE,
    WALKER,
    Bools,
    Floats,
    sample,
    to_ego,
)
from datacur.synth.routes import Simulation

CAR_EXTENT = [2.44619083404541, 0.9183566570281982, 0.7451388239860535]
WALKER_EXTENT = [0.18767888844013214, 0.18767888844013214, 0.9300000071525574]
COLORS = (([0, 0, 0], "black"), ([255, 255, 255], "white"), ([120, 0, 0], "red"), ([40, 60, 120], "blue"))
#: Where each event's actor stands relative to the ego's stop point: (ahead m, right m).
ACTOR_OFFSET = {
    VEHICLE: (7.5, 0.0),
    OBSTACLE: (9.0, 0.0),
    WALKER: (4.5, 0.0),
    RED_LIGHT: (6.0, 5.0),
    STOP_SIGN: (1.5, 3.5),
}
BOX_RANGE = 64.0
#: Measurement type ids of the traffic-control actors the expert slows down for (CARLA's).
CONTROL_TYPES = {RED_LIGHT: "traffic.traffic_light", STOP_SIGN: "traffic.stop"}
#: The walkers of DynamicObjectCrossing routes (Event.occluded), and the other walkers whose actor id
#: is a multiple of 3, step out from behind a parked car: the LiDAR does not see them (num_points 0)
#: while they wait at the kerb farther than 8 + id % 9 metres away, but the expert already slows
#: down for them, as the default PDM-Lite does.
OCCLUSION = (3, 8.0, 9)

#: Per frame, an actor's (ego x, ego y, ego yaw, distance, world x, world y, world yaw, speed).
Row = tuple[float, float, float, float, float, float, float, float]


def _matrix(x: float, y: float, z: float, yaw: float) -> list[list[float]]:
    c, s = float(np.cos(yaw)), float(np.sin(yaw))
    return [[c, -s, 0.0, float(x)], [s, c, 0.0, float(y)], [0.0, 0.0, 1.0, float(z)], [0.0, 0.0, 0.0, 1.0]]


def _world(sim: Simulation, s: Floats, right: Floats) -> tuple[Floats, Floats, Floats]:
    """World position and heading of the point `right` metres right of the path at `s`."""
    road = sim.road
    heading = sample(road.heading, s)
    x = sample(road.x, s) - np.sin(heading) * right
    y = sample(road.y, s) + np.cos(heading) * right
    return x, y, heading


@dataclass(frozen=True)
class _Actor:
    """One actor of a route: what its boxes need per frame."""

    kind: int
    id: int
    type_id: str
    red: list[bool]  # traffic lights: red while the ego still has to stop for it
    distance: Floats
    show: Bools  # in the boxes of the frame
    hidden: list[bool]  # occluded: in the boxes with num_points 0
    rows: list[Row]


class _Actors:
    """Actors of a route with per-frame world poses, ego-frame positions and visibility."""

    def __init__(self, sim: Simulation, rng: np.random.Generator):
        self.sim = sim
        self.items: list[_Actor] = []
        n = len(sim.drive.s)
        frames = np.arange(n)
        for index, event in enumerate(sim.road.events):
            ahead, right = ACTOR_OFFSET[event.kind]
            active = sim.drive.event == index  # approaching, waiting for or creeping behind it
            s = np.full(n, event.s + ahead)
            pending = frames <= (np.flatnonzero(active).max() if active.any() else -1)
            # static actors stay in view until the ego has passed them; a moving car only while active
            seen = (frames >= np.argmax(active)) & active.any()
            visible = active | (seen & (sim.drive.s < s + 15.0))
            lateral = np.full(n, right)
            speed = np.zeros(n)
            occluded_beyond = None
            if event.kind == WALKER:
                lateral = np.where(sim.drive.waiting & visible, 0.0, 3.5)  # on the road, else at the kerb
                every, nearest, spread = OCCLUSION
                if event.occluded or event.actor_id % every == 0:
                    occluded_beyond = nearest + event.actor_id % spread
            if event.kind == VEHICLE:  # the queue moves off: the car keeps its gap while the ego creeps
                s = np.maximum(s, sim.drive.s + ahead)
                speed = np.where(sim.drive.creeping & active, sim.drive.speed, 0.0)
                visible = active
            type_id = CONTROL_TYPES.get(event.kind, event.type_id)
            self._add(
                event.kind, event.actor_id, type_id, s, lateral, visible, speed, pending, occluded_beyond
            )
        for index, follow in enumerate(sim.road.follows):
            visible = sim.drive.follow == index
            s = sim.drive.s + 5.0 + 1.5 * sim.drive.speed
            self._add(
                VEHICLE, follow.actor_id, follow.type_id, s, np.zeros(n), visible, sim.drive.target_speed
            )
        for _ in range(int(rng.integers(2, 9))):
            s = np.full(n, rng.uniform(0, sim.route_end))
            side = rng.choice([-4.2, 4.2]) + rng.normal(0, 0.2)
            self._add(0, int(rng.integers(400, 900)), str(rng.choice(("vehicle.tesla.model3", "vehicle.audi.a2"))),
                      s, np.full(n, side), np.ones(n, bool), 0.0)  # fmt: skip

    def _add(
        self,
        kind: int,
        actor_id: int,
        type_id: str,
        s: Floats,
        lateral: Floats,
        visible: Bools,
        speed: Floats | float,
        pending: Bools | None = None,
        occluded_beyond: float | None = None,
    ) -> None:
        """One actor; `pending` (traffic lights) is true while the ego still has to stop for it; an
        actor off the road (lateral offset) farther than `occluded_beyond` metres is hidden."""
        ego = self.sim.pose
        speeds = np.broadcast_to(np.asarray(speed, float), s.shape)
        red = np.zeros(s.shape, bool) if pending is None else pending
        x, y, yaw = _world(self.sim, s, lateral)
        ex, ey = to_ego(x, y, ego.x, ego.y, ego.theta)
        ego_yaw = (yaw - ego.theta + np.pi) % (2 * np.pi) - np.pi
        distance = np.hypot(ex, ey)
        show = np.asarray(visible, bool) & (distance < BOX_RANGE) & (ex > -20.0)
        hidden = np.zeros(s.shape, bool)
        if occluded_beyond is not None:
            hidden = (lateral != 0.0) & (distance > occluded_beyond)
        rows: list[Row] = list(zip(ex.tolist(), ey.tolist(), ego_yaw.tolist(), distance.tolist(),
                                   x.tolist(), y.tolist(), yaw.tolist(), speeds.tolist(), strict=True))  # fmt: skip
        self.items.append(
            _Actor(kind, int(actor_id), type_id, red.tolist(), distance, show, hidden.tolist(), rows)
        )


def _box(item: _Actor, t: int, ego_z: float) -> dict[str, Any]:
    ex, ey, yaw, distance, wx, wy, wyaw, speed = item.rows[t]
    kind = item.kind
    points = 0 if item.hidden[t] else int(max(0.0, 4000.0 / (distance + 2.0) ** 1.6))
    common = {"extent": CAR_EXTENT, "position": [ex, ey, 0.0], "yaw": yaw}
    if kind == RED_LIGHT:
        return {"class": "traffic_light", "extent": [0.5, 0.5, 1.5], "position": [ex, ey, 3.0], "yaw": yaw,
                "distance": distance, "state": "Red" if item.red[t] else "Green", "id": item.id, "affects_ego": True}  # fmt: skip
    if kind == STOP_SIGN:
        return {"class": "stop_sign", "extent": [0.4, 0.4, 1.2], "position": [ex, ey, 1.2], "yaw": yaw,
                "distance": distance, "id": item.id, "affects_ego": True}  # fmt: skip
    if kind == WALKER:
        return {"class": "walker", "extent": WALKER_EXTENT, "position": [ex, ey, 0.9], "yaw": yaw,
                "num_points": points, "distance": distance, "speed": 0.0, "id": item.id,
                "matrix": _matrix(wx, wy, ego_z, wyaw)}  # fmt: skip
    if kind == OBSTACLE:
        return {"class": "static", **common, "extent": [0.4, 0.4, 0.5], "num_points": points,
                "distance": distance, "id": item.id, "type_id": item.type_id}  # fmt: skip
    color, color_name = COLORS[item.id % len(COLORS)]
    return {
        "class": "car", "color_rgb": color, "color_name": color_name, "next_action": "LaneFollow",
        "vehicle_cuts_in": False, "road_id": 3 + item.id % 40, "lane_id": -1 if ey > -2.0 else 1,
        "lane_type": 2, "lane_type_str": "Driving", "is_in_junction": False, "junction_id": -1,
        "distance_to_junction": None, "next_junction_id": -1, "next_road_ids": [13], "next_next_road_ids": [15],
        "same_road_as_ego": True, "same_direction_as_ego": abs(yaw) < 1.5, "lane_relative_to_ego": 0,
        "light_state": [], "traffic_light_state": "None", "is_at_traffic_light": False, "base_type": "car",
        "role_name": "scenario" if kind else "background", "number_of_wheels": "4", "type_id": item.type_id,
        **common, "num_points": points, "distance": distance, "speed": speed, "brake": 0.0 if speed > 0 else 1.0,
        "steer": 0.0, "throttle": 0.5 if speed > 0 else 0.0, "id": item.id,
        "matrix": _matrix(wx, wy, ego_z, wyaw),
    }  # fmt: skip


def frame_records(
    sim: Simulation, rng: np.random.Generator, with_boxes: bool = True
) -> tuple[list[dict[str, Any]], list[list[dict[str, Any]]]]:
    """The measurements dict and (if `with_boxes`) the boxes list of every frame of a simulated route."""
    drive, ego, road = sim.drive, sim.pose, sim.road
    n = len(drive.s)
    grid = np.minimum((drive.s / DS).astype(np.int64), len(road.limit) - 1)
    actors = _Actors(sim, rng)
    angle = np.degrees(np.arctan2(ego.aim_wp[:, 1], ego.aim_wp[:, 0])) / 90.0
    steer = np.clip(1.3 * angle, -1.0, 1.0)
    control_brake = drive.brake | (drive.speed - drive.target_speed > 0.8)
    throttle = np.where(
        control_brake, 0.0, np.clip(0.35 + 0.6 * (drive.target_speed - drive.speed), 0.0, 1.0)
    )
    ego_z = float(rng.normal(0.0, 0.02))
    aug_t, aug_r = float(rng.uniform(-1.0, 1.0)), float(rng.uniform(-5.0, 5.0))
    ego_id = int(rng.integers(150, 250))

    cols = {
        "x": ego.x.tolist(), "y": ego.y.tolist(), "theta": ego.theta.tolist(), "speed": drive.speed.tolist(),
        "target_speed": drive.target_speed.tolist(), "limit": road.limit[grid].tolist(),
        "tp": ego.target_point.tolist(), "tpn": ego.target_point_next.tolist(),
        "command": ego.command.tolist(), "next_command": ego.next_command.tolist(), "aim": ego.aim_wp.tolist(),
        "changed": ego.changed_route.tolist(), "steer": steer.tolist(), "throttle": throttle.tolist(),
        "brake": drive.brake.tolist(), "control_brake": control_brake.tolist(),
        "junction": road.junction[grid].tolist(), "hazard": drive.hazard.tolist(), "angle": angle.tolist(),
        "event": drive.event.tolist(), "follow": drive.follow.tolist(),
    }  # fmt: skip
    route = ego.route.tolist()
    original = ego.route_original.tolist()
    lengths = ego.route_len.tolist()
    event_items = {i: actors.items[i] for i in range(len(road.events))}
    follow_items = {i: actors.items[len(road.events) + i] for i in range(len(road.follows))}
    measurements, boxes = [], []
    for t in range(n):
        length = lengths[t]
        flags = dict.fromkeys(("vehicle_hazard", "light_hazard", "walker_hazard", "stop_sign_hazard"), False)
        hazard = cols["hazard"][t]
        if hazard:
            flags[HAZARD_FLAGS[hazard]] = True
        reducer = None
        event_index, follow_index = cols["event"][t], cols["follow"][t]
        event = road.events[event_index] if event_index >= 0 else None
        if event is not None:  # the car, obstacle or walker ahead, or the red light or stop sign
            reducer = event_items[event_index]
        elif follow_index >= 0:
            reducer = follow_items[follow_index]
        near = reducer if reducer is not None and reducer.distance[t] < 40.0 else None
        walker_close = (
            event is not None and event.kind == WALKER and bool(event_items[event_index].distance[t] < 15.0)
        )
        x, y, theta = cols["x"][t], cols["y"][t], cols["theta"][t]
        measurements.append({
            "pos_global": [x, y], "theta": theta, "speed": cols["speed"][t], "target_speed": cols["target_speed"][t],
            "speed_limit": cols["limit"][t], "target_point": cols["tp"][t], "target_point_next": cols["tpn"][t],
            "command": cols["command"][t], "next_command": cols["next_command"][t], "aim_wp": cols["aim"][t],
            "route": route[t][:length], "route_original": original[t][:length], "changed_route": cols["changed"][t],
            "speed_reduced_by_obj_type": near.type_id if near is not None else None,
            "speed_reduced_by_obj_id": near.id if near is not None else None,
            "speed_reduced_by_obj_distance": float(near.distance[t]) if near is not None else None,
            "steer": cols["steer"][t], "throttle": cols["throttle"][t], "brake": cols["brake"][t],
            "control_brake": cols["control_brake"][t], "junction": cols["junction"][t],
            "vehicle_hazard": flags["vehicle_hazard"],
            "vehicle_affecting_id": reducer.id if flags["vehicle_hazard"] and reducer is not None else None,
            "light_hazard": flags["light_hazard"], "walker_hazard": flags["walker_hazard"],
            "walker_affecting_id": event.actor_id if flags["walker_hazard"] and event is not None else None,
            "stop_sign_hazard": flags["stop_sign_hazard"],
            "stop_sign_close": event is not None and event.kind == STOP_SIGN and event.s - float(drive.s[t]) < 10.0,
            "walker_close": walker_close, "walker_close_id": event.actor_id if walker_close and event is not None else None,
            "angle": cols["angle"][t], "augmentation_translation": aug_t, "augmentation_rotation": aug_r,
            "ego_matrix": _matrix(x, y, ego_z, theta),
        })  # fmt: skip
        if not with_boxes:
            continue
        frame_boxes = [{
            "class": "ego_car", "extent": CAR_EXTENT, "position": [0.0, 0.0, 0.0], "yaw": 0.0, "num_points": -1,
            "distance": -1, "speed": cols["speed"][t], "brake": 1.0 if cols["brake"][t] else 0.0, "id": ego_id,
            "matrix": measurements[-1]["ego_matrix"],
        }]  # fmt: skip
        for item in actors.items:
            if item.show[t]:
                frame_boxes.append(_box(item, t, ego_z))
        boxes.append(frame_boxes)
    return measurements, boxes
