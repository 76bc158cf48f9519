"""The driving simulation of one synthetic route: a road, an expert's speed profile, the ego pose.

The road is a path sampled every DS metres (straights, gentle curves and junction turns with
smoothly varying curvature). The expert tracks a target speed (speed limit, curve and junction
slow-downs), brakes for hazards (red lights, stop signs, stopped cars, obstacles, walkers) and waits
at them, follows slower cars and creeps after a wait. The only per-frame Python is the small
longitudinal state machine in `drive`; everything else is vectorised over frames.
World coordinates follow CARLA: x forward at yaw 0, y to the right, yaw in radians.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

Floats = npt.NDArray[np.float64]
Bools = npt.NDArray[np.bool_]

DT = 0.25  # seconds between saved frames (4 Hz)
DS = 0.25  # path grid step in metres
PER_METRE = round(1.0 / DS)  # grid samples per 1 m route waypoint
ROUTE_POINTS = 20
ROUTE_START = 2.5  # the first route point is at least this far ahead

A_LAT = 2.6  # comfortable lateral acceleration for curve speeds (m/s^2)
A_ACC = 2.2  # acceleration when tracking a higher target (m/s^2)
A_DEC = 2.5  # deceleration when tracking a lower target (m/s^2)
A_PLAN = 1.2  # deceleration of the planned approach to a stop (m/s^2)
A_BRAKE = 3.0  # deceleration assumed when deciding to brake (m/s^2)
STOP_GAP = 0.4  # distance to the stop point below which the ego halts
END_MARGIN = 24  # frames a completed route drives after its last wait

#: Hazard kinds, by code: the measurement flag each one sets while the expert brakes for it.
HAZARD_FLAGS = {
    1: "light_hazard",
    2: "stop_sign_hazard",
    3: "vehicle_hazard",
    4: "walker_hazard",
    5: "vehicle_hazard",
}
RED_LIGHT, STOP_SIGN, VEHICLE, WALKER, OBSTACLE = 1, 2, 3, 4, 5


@dataclass
class Event:
    """A reason to stop: the ego halts at `s` (metres along the path) and waits `wait` frames."""

    s: float
    kind: int
    wait: int
    creep: int = 0  # frames of slow creeping after the wait
    creep_speed: float = 1.0
    actor_id: int = 0
    type_id: str = ""
    occluded: bool = False  # a walker hidden behind a parked car until it steps out (records.OCCLUSION)


@dataclass
class Follow:
    """A slower car ahead between path positions s0 and s1: the target speed follows it."""

    s0: float
    s1: float
    speed: float
    actor_id: int
    type_id: str
    phase: float


@dataclass
class Road:
    """The planned path on a DS grid, with per-sample speed limit, junction flag and road option."""

    x: Floats
    y: Floats
    heading: Floats
    curvature: Floats
    limit: Floats
    cruise: Floats  # target speed of free driving at each sample (limit, curves, junctions)
    junction: Bools
    shift: Floats  # lateral shift of the planned route (obstacle bypass), metres to the right
    targets: Floats  # path positions (m) of the sparse target points
    target_options: npt.NDArray[np.int64]  # RoadOption of each target point
    events: list[Event] = field(default_factory=list)
    follows: list[Follow] = field(default_factory=list)


@dataclass
class Drive:
    """Per-frame longitudinal state: path position, speed, target speed, brake and hazard."""

    s: Floats
    speed: Floats
    target_speed: Floats
    brake: Bools
    hazard: npt.NDArray[np.int16]  # hazard code (0 none)
    event: npt.NDArray[np.int16]  # index into road.events of the event ahead (-1 none)
    follow: npt.NDArray[np.int16]  # index into road.follows of the car followed (-1 none)
    waiting: Bools  # standing still at an event
    creeping: Bools


def _smooth(values: Floats, window: int) -> Floats:
    """Moving average with edge padding; keeps the integral (total heading change) of curvature."""
    kernel = np.ones(window) / window
    padded = np.pad(values, (window // 2, window - 1 - window // 2), mode="edge")
    return np.convolve(padded, kernel, mode="valid")


def integrate_path(curvature: Floats, x0: float, y0: float, heading0: float) -> tuple[Floats, Floats, Floats]:
    """Positions and headings of a path with the given curvature per DS sample."""
    heading = heading0 + np.concatenate([[0.0], np.cumsum(curvature[:-1] * DS)])
    mid = heading + 0.5 * curvature * DS
    x = x0 + np.concatenate([[0.0], np.cumsum(np.cos(mid[:-1]) * DS)])
    y = y0 + np.concatenate([[0.0], np.cumsum(np.sin(mid[:-1]) * DS)])
    return x, y, heading


def cruise_speed(curvature: Floats, limit: Floats, junction: Bools, junction_speed: float) -> Floats:
    """Free-driving target speed per sample: the limit, lowered ahead of curves and in junctions."""
    curve = np.sqrt(A_LAT / np.maximum(np.abs(curvature), 1e-4))
    speed = np.minimum(limit, curve)
    speed = np.where(junction, np.minimum(speed, junction_speed), speed)
    preview = 16 * PER_METRE  # slow down this far before a curve or junction
    padded: Floats = np.concatenate([speed, np.full(preview, speed[-1])])
    windows = np.lib.stride_tricks.sliding_window_view(padded, preview + 1)[: len(speed)]
    lowest: Floats = windows.min(axis=1)  # numpy types an axis reduction as Any
    return lowest


def drive(road: Road, frames: int, start_s: float, finish_moving: bool = True) -> Drive:
    """Run the expert's longitudinal behaviour for `frames` frames from rest at `start_s`.

    With `finish_moving`, a wait that would last into the final END_MARGIN frames is cut short, so
    a completed route ends driving towards its destination rather than standing at a red light.
    """
    n_grid = len(road.cruise)
    cruise = road.cruise.tolist()
    events = road.events
    follows = road.follows
    out_s, out_v, out_ts = np.zeros(frames), np.zeros(frames), np.zeros(frames)
    out_brake, out_wait, out_creep = (np.zeros(frames, bool) for _ in range(3))
    out_hazard, out_event, out_follow = (np.zeros(frames, np.int16) for _ in range(3))
    s, v = start_s, 0.0
    ev, wait_left, creep_left, creep_speed, creep_event = 0, -1, 0, 0.0, -1
    fi = 0
    for t in range(frames):
        target = cruise[min(int(s / DS), n_grid - 1)]
        brake, hazard, waiting, creeping, follow = False, 0, False, False, -1
        while fi < len(follows) and follows[fi].s1 < s:
            fi += 1
        if fi < len(follows) and follows[fi].s0 <= s:
            lead = follows[fi]
            lead_speed = lead.speed * (1.0 + 0.25 * math.sin(0.35 * t + lead.phase))
            target = min(target, lead_speed)
            follow = fi
        if creep_left > 0:
            target = min(target, creep_speed)
            creep_left -= 1
            creeping = True
        d, current = 1e9, ev
        if ev < len(events):
            event = events[ev]
            d = event.s - s
            if wait_left >= 0:
                brake, hazard, waiting, target = True, event.kind, True, 0.0
                wait_left -= 1
                if wait_left < 0:
                    ev += 1
                    creep_left, creep_speed, creep_event = event.creep, event.creep_speed, current
            elif d - STOP_GAP < v * v / (2 * A_BRAKE) + 3.0:
                brake, hazard, target = True, event.kind, 0.0
            elif d < 60.0:
                target = min(target, math.sqrt(max(2 * A_PLAN * (d - 3.0), 0.0)) + 0.5)
        out_s[t], out_v[t], out_ts[t] = s, v, target
        out_brake[t], out_hazard[t], out_wait[t], out_creep[t] = brake, hazard, waiting, creeping
        if creeping and not brake:
            out_event[t] = creep_event  # the car or walker that was waited for is still ahead
        else:
            out_event[t] = current if current < len(events) and d < 80.0 else -1
        out_follow[t] = follow
        if brake and not waiting:
            remaining = d - STOP_GAP
            if remaining < 0.3 or v < 0.3:
                v_new = 0.0
                wait_left = events[ev].wait
                if finish_moving:
                    wait_left = min(wait_left, max(2, frames - t - END_MARGIN))
            else:
                a_req = min(max(v * v / (2 * remaining), 0.8), 8.0)
                v_new = max(v - a_req * DT, 0.0)
        elif waiting:
            v_new = 0.0
        else:
            v_new = v + min(max(target - v, -A_DEC * DT), A_ACC * DT)
            v_new = max(v_new, 0.0)
        s += 0.5 * (v + v_new) * DT
        v = v_new
    return Drive(out_s, out_v, out_ts, out_brake, out_hazard, out_event, out_follow, out_wait, out_creep)


def sample(values: Floats, s: Floats) -> Floats:
    """Linear interpolation of a per-sample road array at path positions `s` (metres)."""
    return np.interp(s, np.arange(len(values)) * DS, values)


def to_ego(px: Floats, py: Floats, ex: Floats, ey: Floats, theta: Floats) -> tuple[Floats, Floats]:
    """World points -> ego frame (x forward, y right); arrays broadcast, theta per ego pose."""
    c, s = np.cos(theta), np.sin(theta)
    dx, dy = px - ex, py - ey
    return c * dx + s * dy, -s * dx + c * dy


@dataclass
class Pose:
    """Per-frame ego pose and the ego-frame labels derived from it."""

    x: Floats
    y: Floats
    theta: Floats
    route: Floats  # (frames, 20, 2) ego frame, NaN beyond the route end
    route_original: Floats
    route_len: npt.NDArray[np.int64]  # points per frame (1..20)
    aim_wp: Floats  # (frames, 2)
    target_point: Floats
    target_point_next: Floats
    command: npt.NDArray[np.int64]
    next_command: npt.NDArray[np.int64]
    changed_route: Bools


def pose(road: Road, motion: Drive, route_end: float, wobble: tuple[Floats, ...]) -> Pose:
    """Ego pose with lateral tracking error, and every ego-frame label, vectorised over frames.

    The tracking error is a function of the distance driven, so a standing ego has a constant pose
    and constant labels. `wobble` = (amplitudes, wavelengths, phases) of the lateral error.
    """
    s = motion.s
    amplitude, wavelength, phase = wobble
    arg = 2 * np.pi * s[:, None] / wavelength[None, :] + phase[None, :]
    error = (amplitude * np.sin(arg)).sum(axis=1)
    error_slope = (amplitude * 2 * np.pi / wavelength * np.cos(arg)).sum(axis=1)
    shift = sample(road.shift, s)
    shift_slope = np.gradient(road.shift, DS)
    lateral = error + shift
    slope = error_slope + sample(shift_slope, s)
    heading = sample(road.heading, s)
    px, py = sample(road.x, s), sample(road.y, s)
    ex, ey = px - np.sin(heading) * lateral, py + np.cos(heading) * lateral
    theta = heading + np.arctan(slope)

    first = np.ceil(s + ROUTE_START).astype(np.int64)
    metres = first[:, None] + np.arange(ROUTE_POINTS)[None, :]
    route_len = np.clip(np.floor(route_end).astype(np.int64) - first + 1, 1, ROUTE_POINTS)
    grid = np.minimum(metres * PER_METRE, len(road.x) - 1)
    wx, wy, wh = road.x[grid], road.y[grid], road.heading[grid]
    wshift = road.shift[grid]
    ox, oy = to_ego(wx, wy, ex[:, None], ey[:, None], theta[:, None])
    rx, ry = to_ego(
        wx - np.sin(wh) * wshift, wy + np.cos(wh) * wshift, ex[:, None], ey[:, None], theta[:, None]
    )
    beyond = np.arange(ROUTE_POINTS)[None, :] >= route_len[:, None]
    route = np.where(beyond[..., None], np.nan, np.stack([rx, ry], axis=-1))
    original = np.where(beyond[..., None], np.nan, np.stack([ox, oy], axis=-1))

    lookahead = np.clip(4.0 + 0.45 * motion.speed, 4.0, 11.0)
    a_s = np.minimum(s + lookahead, route_end)
    a_h = sample(road.heading, a_s)
    a_shift = sample(road.shift, a_s)
    aim = to_ego(
        sample(road.x, a_s) - np.sin(a_h) * a_shift,
        sample(road.y, a_s) + np.cos(a_h) * a_shift,
        ex,
        ey,
        theta,
    )

    targets = np.append(road.targets[road.targets < route_end], route_end)
    options = np.append(road.target_options[road.targets < route_end], 4)
    nxt = np.minimum(np.searchsorted(targets, s + 3.0), len(targets) - 1)
    nxt2 = np.minimum(nxt + 1, len(targets) - 1)
    tp = [to_ego(sample(road.x, targets[i]), sample(road.y, targets[i]), ex, ey, theta) for i in (nxt, nxt2)]
    changed = (np.abs(np.where(beyond, 0.0, wshift)).max(axis=1) > 0.01) | (np.abs(shift) > 0.01)
    return Pose(
        x=ex,
        y=ey,
        theta=(theta + np.pi) % (2 * np.pi) - np.pi,
        route=route,
        route_original=original,
        route_len=route_len,
        aim_wp=np.stack(aim, axis=-1),
        target_point=np.stack(tp[0], axis=-1),
        target_point_next=np.stack(tp[1], axis=-1),
        command=options[nxt],
        next_command=options[nxt2],
        changed_route=changed,
    )
