"""The columns of a PDM-Lite manifest (beyond the required ones of datacur.manifest)."""

from __future__ import annotations

from functools import cache

import pyarrow as pa

from datacur.scanners.pdm_lite_layout import SENSOR_FOLDERS  # re-exported with the columns
from datacur.schema import INFRACTION_KINDS, POINT, base_fields

__all__ = [
    "INFRACTION_KINDS",
    "MEASUREMENT_COLUMNS",
    "REACTION_FIELDS",
    "REACTION_FLAGS",
    "REACTION_KEYS",
    "REACTION_POINT_KINDS",
    "REACTION_TYPE_FAMILIES",
    "ROUTE_FIELDS",
    "SENSOR_FOLDERS",
    "pdm_lite_schema",
]

#: Per-frame measurement keys copied as they are: (measurement key, column, arrow type).
MEASUREMENT_COLUMNS = (
    ("steer", "steer", pa.float64()),
    ("throttle", "throttle", pa.float64()),
    ("speed_limit", "speed_limit", pa.float64()),
    ("junction", "junction", pa.bool_()),
    ("vehicle_hazard", "vehicle_hazard", pa.bool_()),
    ("light_hazard", "light_hazard", pa.bool_()),
    ("walker_hazard", "walker_hazard", pa.bool_()),
    ("stop_sign_hazard", "stop_sign_hazard", pa.bool_()),
    ("stop_sign_close", "stop_sign_close", pa.bool_()),
    ("walker_close", "walker_close", pa.bool_()),
    ("changed_route", "changed_route", pa.bool_()),
    ("control_brake", "control_brake", pa.bool_()),
    ("command", "command", pa.int32()),
    ("next_command", "next_command", pa.int32()),
    ("theta", "theta", pa.float64()),
    ("angle", "angle", pa.float64()),
    ("speed_reduced_by_obj_type", "speed_reduced_by_obj_type", pa.string()),
    ("speed_reduced_by_obj_distance", "speed_reduced_by_obj_distance", pa.float64()),
    ("target_point", "target_point", POINT),
    ("target_point_next", "target_point_next", POINT),
    ("aim_wp", "aim_wp", POINT),
)

#: Measurement keys read for the reaction columns only (not copied as columns of their own).
REACTION_KEYS = ("speed_reduced_by_obj_id", "walker_affecting_id", "vehicle_affecting_id")

#: `speed_reduced_by_obj_type` (a CARLA type id) -> reaction kind: the first prefix that matches wins
#: (docs/manifest.md, "Reaction columns"). Bicycles and motorbikes are `vehicle.*` in CARLA.
REACTION_TYPE_FAMILIES = (
    ("walker.", "walker"),
    ("vehicle.", "vehicle"),
    ("static.", "static"),
    ("traffic.traffic_light", "traffic_light"),
    ("traffic.stop", "stop_sign"),
)

#: For a frame whose type id is null or of no family above: the first hazard flag that is true gives
#: the kind, and the measurement key (if any) naming the object: (flag, kind, id key).
REACTION_FLAGS = (
    ("walker_hazard", "walker", "walker_affecting_id"),
    ("vehicle_hazard", "vehicle", "vehicle_affecting_id"),
    ("light_hazard", "traffic_light", None),
    ("stop_sign_hazard", "stop_sign", None),
)

#: The kinds whose objects carry `num_points` in a boxes file (traffic lights and stop signs do not):
#: only frames reacting to one of these read their boxes file.
REACTION_POINT_KINDS = frozenset({"walker", "vehicle", "static"})

#: What the expert reacts to in each frame (docs/manifest.md, "Reaction columns").
REACTION_FIELDS = [
    pa.field("reaction_kind", pa.string()),  # one of datacur.schema.REACTION_KINDS, null: no reaction
    pa.field("reaction_object_id", pa.int64()),  # the CARLA actor id of the object
    pa.field("reaction_distance", pa.float64()),  # metres to it
    pa.field("reaction_points", pa.int32()),  # its LiDAR hits in the frame's boxes (0: not seen)
]

#: Route-level columns, the same on every row of a route.
ROUTE_FIELDS = [
    pa.field("route_completion", pa.float64()),  # scores.score_route, percent
    pa.field("route_penalty", pa.float64()),  # scores.score_penalty
    pa.field("num_infractions", pa.int32()),
    *[pa.field(f"infractions_{kind}", pa.int32()) for kind in INFRACTION_KINDS],
]


@cache
def pdm_lite_schema() -> pa.Schema:
    """Arrow schema of a PDM-Lite manifest, in column order (built once: a schema is immutable, and
    the scanner asks for it for every route)."""
    fields = base_fields()
    fields += ROUTE_FIELDS
    fields += [pa.field("x", pa.float64()), pa.field("y", pa.float64())]  # pos_global
    fields += [pa.field(column, arrow_type) for _, column, arrow_type in MEASUREMENT_COLUMNS]
    fields += REACTION_FIELDS
    fields += [pa.field(column, pa.string()) for _, _, column in SENSOR_FOLDERS]
    return pa.schema(fields)
