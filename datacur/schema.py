"""Arrow types of the manifest's required columns and the vocabulary shared by every format
(scanners, metrics, the report). Only pyarrow: scanners run in worker processes that should start
fast, without polars."""

from __future__ import annotations

import pyarrow as pa

#: One [x, y] point, float32 (what TF++ trains on) since manifest schema version 2; version 1 stored
#: float64 (datacur.manifest.upgrade_schema casts them; docs/manifest.md, "Schema versions").
POINT = pa.list_(pa.float32(), 2)
POINTS = pa.list_(POINT)  # a list of [x, y] points

#: Keys of the CARLA leaderboard's `infractions` record (results.json.gz, checkpoint JSON); a
#: manifest's routes count each as an `infractions_<key>` column, the metrics as `n_<key>`.
INFRACTION_KINDS = (
    "collisions_layout",
    "collisions_pedestrian",
    "collisions_vehicle",
    "red_light",
    "stop_infraction",
    "outside_route_lanes",
    "min_speed_infractions",
    "yield_emergency_vehicle_infractions",
    "scenario_timeouts",
    "route_dev",
    "vehicle_blocked",
    "route_timeout",
)

#: What an expert slows down or stops for (a manifest's `reaction_kind` column; docs/manifest.md),
#: in the order the style statistics and the report list them: pedestrians first.
REACTION_KINDS = ("walker", "vehicle", "static", "traffic_light", "stop_sign")


def base_fields() -> list[pa.Field]:
    """Arrow fields of the required columns, plus `error_kind` and `root` that every scanner fills."""
    return [
        pa.field("root", pa.string()),
        pa.field("route", pa.string()),
        pa.field("scenario", pa.string()),
        pa.field("town", pa.string()),
        pa.field("repetition", pa.int32()),
        pa.field("frame", pa.int32()),
        pa.field("valid", pa.bool_()),
        pa.field("error", pa.string()),
        pa.field("error_kind", pa.string()),
        pa.field("speed", pa.float64()),
        pa.field("target_speed", pa.float64()),
        pa.field("brake", pa.bool_()),
        pa.field("checkpoints", POINTS),
        pa.field("route_status", pa.string()),
        pa.field("route_score", pa.float64()),
    ]
