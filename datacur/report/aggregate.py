"""The report's numbers: pure polars / numpy aggregations of a manifest, small enough to plot.

Every function takes the manifest frame (and its metadata where needed) and returns a small table
or dict; nothing here draws or formats. Sizes do not depend on the number of frames, so a 1M-frame
manifest plots as fast as a small one.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from pathlib import PurePosixPath
from typing import Any

import numpy as np
import numpy.typing as npt
import polars as pl

from datacur.labels import (
    SPEED_CLASSES,
    hard_class_counts,
    label_problems,
    two_hot_histogram,
)
from datacur.schema import INFRACTION_KINDS

#: Boolean per-frame flags whose share of frames the report shows.
FLAG_COLUMNS = (
    "brake",
    "vehicle_hazard",
    "light_hazard",
    "walker_hazard",
    "stop_sign_hazard",
    "stop_sign_close",
    "walker_close",
    "junction",
    "changed_route",
)

_TOWN = re.compile(r"(Town\d+(?:HD)?)")
_NO_RESULTS = "no results"


def status_group(status: pl.Expr) -> pl.Expr:
    """Perfect / Completed / Failed / no results / other: the colour family of a route status."""
    return (
        pl.when(status.is_null())
        .then(pl.lit(_NO_RESULTS))
        .when(status.str.starts_with("Failed"))
        .then(pl.lit("Failed"))
        .when(status.is_in(["Perfect", "Completed"]))
        .then(status)
        .otherwise(pl.lit("other"))
    )


def route_disk_bytes(metadata: dict[str, Any]) -> tuple[int | None, int, int]:
    """(sum of the routes' `disk_bytes`, routes that have the key, routes) from the metadata's routes.

    `datacur index` records each route folder's file sizes as an integer `disk_bytes`; manifests
    indexed before it did have no such key (sum None).
    """
    entries = [e for e in metadata.get("routes") or [] if isinstance(e, dict)]
    sizes = [
        int(e["disk_bytes"])
        for e in entries
        if isinstance(e.get("disk_bytes"), int | float) and not isinstance(e.get("disk_bytes"), bool)
    ]
    return (sum(sizes) if sizes else None), len(sizes), len(entries)


def disk_bytes(frame: pl.DataFrame, metadata: dict[str, Any]) -> int | None:
    """Bytes on disk if the manifest knows them: the routes' `disk_bytes` (route_disk_bytes), else a
    `*bytes*` column or metadata key; None when it has none of them."""
    total, _, _ = route_disk_bytes(metadata)
    if total is not None:
        return total
    for key in ("disk_bytes", "bytes", "size_bytes", "total_bytes"):
        if isinstance(metadata.get(key), int | float):
            return int(metadata[key])
    columns = [c for c in frame.columns if "bytes" in c and frame.schema[c].is_numeric()]
    if not columns:
        return None
    return int(frame.select(pl.sum_horizontal(pl.col(columns).fill_null(0)).sum()).item())


def manifest_kind(frame: pl.DataFrame) -> str:
    """ "keep-all" (has kept / drop_reason), "filtered" (has keep_reason) or "raw"."""
    if "kept" in frame.columns:
        return "keep-all"
    return "filtered" if "keep_reason" in frame.columns else "raw"


def overview(frame: pl.DataFrame, metadata: dict[str, Any], routes: pl.DataFrame) -> dict[str, Any]:
    """Headline numbers: frames, valid / invalid, routes, scenarios, towns, hours, disk footprint."""
    fps = metadata.get("fps") or None
    valid = int(frame["valid"].sum()) if frame.height else 0
    return {
        "frames": frame.height,
        "valid": valid,
        "invalid": frame.height - valid,
        "routes": routes.height,
        "routes_with_frames": int((routes["frames_in_manifest"] > 0).sum()) if routes.height else 0,
        "scenarios": frame["scenario"].drop_nulls().n_unique(),
        "towns": frame["town"].drop_nulls().n_unique(),
        "fps": fps,
        "hours": frame.height / fps / 3600 if fps else None,
        "disk_bytes": disk_bytes(frame, metadata),
        "disk_routes": route_disk_bytes(metadata)[1:],
        "format": metadata.get("format"),
        "roots": metadata.get("roots") or [metadata.get("root")],
        "kind": manifest_kind(frame),
    }


def lineage_table(metadata: dict[str, Any]) -> pl.DataFrame:
    """One row per lineage step: command, parameters (compact text), rows in, rows out."""
    rows = [
        {
            "step": i + 1,
            "command": str(step.get("command", "?")),
            "parameters": ", ".join(f"{k}={_compact(v)}" for k, v in (step.get("parameters") or {}).items()),
            "rows_in": step.get("rows_in"),
            "rows_out": step.get("rows_out"),
        }
        for i, step in enumerate(metadata.get("lineage") or [])
    ]
    schema = {
        "step": pl.Int64,
        "command": pl.String,
        "parameters": pl.String,
        "rows_in": pl.Int64,
        "rows_out": pl.Int64,
    }
    return pl.DataFrame(rows, schema=schema)


def _compact(value: Any) -> str:
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_compact(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k}: {_compact(v)}" for k, v in value.items()) + "}"
    return str(value)


# --- routes -------------------------------------------------------------------------------------


def route_table(frame: pl.DataFrame, metadata: dict[str, Any]) -> pl.DataFrame:
    """One row per route folder: from the metadata's routes (incl. routes without frames) joined
    with what the frame holds (frames_in_manifest, valid_in_manifest)."""
    infraction_columns = [f"infractions_{k}" for k in INFRACTION_KINDS if f"infractions_{k}" in frame.columns]
    firsts = [
        c
        for c in ("scenario", "town", "route_status", "route_score", "num_infractions", *infraction_columns)
        if c in frame.columns
    ]
    keys = ["root", "route"] if "root" in frame.columns else ["route"]
    counts = frame.group_by(keys, maintain_order=True).agg(
        pl.len().alias("frames_in_manifest"),
        pl.col("valid").sum().cast(pl.Int64).alias("valid_in_manifest"),
        *[pl.col(c).first() for c in firsts],
    )
    counts = counts.rename({"route_status": "status", "route_score": "score"}, strict=False)
    listed = _metadata_routes(metadata, keys)
    if listed is None:
        table = counts.with_columns(
            pl.lit(None, pl.String).alias("error"), pl.lit(False).alias("failed_folder")
        )
    else:
        # the metadata knows every route folder; the frame fills what the metadata lacks
        table = listed.join(counts, on=keys, how="full", coalesce=True, suffix="_frame")
        shared = [c for c in counts.columns if f"{c}_frame" in table.columns]
        table = table.with_columns(pl.coalesce(c, f"{c}_frame").alias(c) for c in shared).drop(
            f"{c}_frame" for c in shared
        )
    for name, dtype in (("status", pl.String), ("score", pl.Float64), ("num_infractions", pl.Int64)):
        if name not in table.columns:
            table = table.with_columns(pl.lit(None, dtype).alias(name))
    for kind in INFRACTION_KINDS:
        if f"infractions_{kind}" not in table.columns:
            table = table.with_columns(pl.lit(None, pl.Int64).alias(f"infractions_{kind}"))
    table = table.with_columns(
        pl.col("frames_in_manifest").fill_null(0),
        pl.col("valid_in_manifest").fill_null(0),
        pl.col("failed_folder").fill_null(False),
        pl.coalesce("scenario", pl.col("route").str.split("/").list.get(-2, null_on_oob=True)).alias(
            "scenario"
        ),
        pl.coalesce("town", pl.col("route").str.extract(_TOWN.pattern, 1)).alias("town"),
    )
    return table.with_columns(status_group(pl.col("status")).alias("status_group")).sort(keys)


def _metadata_routes(metadata: dict[str, Any], keys: list[str]) -> pl.DataFrame | None:
    entries = metadata.get("routes")
    if not entries:
        return None
    rows = []
    for entry in entries:
        infractions = entry.get("infractions") or {}
        row = {
            "root": entry.get("root"),
            "route": entry.get("route"),
            "scenario": entry.get("scenario"),
            "town": entry.get("town"),
            "status": entry.get("status"),
            "score": _float(entry.get("score")),
            "num_infractions": _int(entry.get("num_infractions")),
            "error": entry.get("error"),
            "failed_folder": bool(
                entry.get("failed_folder")
                or PurePosixPath(entry.get("route") or "").name.startswith("FAILED_")
            ),
            "frames_on_disk": _int(entry.get("frames")),
        }
        for kind in INFRACTION_KINDS:
            count = infractions.get(kind)
            row[f"infractions_{kind}"] = len(count) if isinstance(count, list) else _int(count)
        rows.append(row)
    schema = {
        "root": pl.String,
        "route": pl.String,
        "scenario": pl.String,
        "town": pl.String,
        "status": pl.String,
        "score": pl.Float64,
        "num_infractions": pl.Int64,
        "error": pl.String,
        "failed_folder": pl.Boolean,
        "frames_on_disk": pl.Int64,
        **{f"infractions_{k}": pl.Int64 for k in INFRACTION_KINDS},
    }
    table = pl.DataFrame(rows, schema=schema)
    return table if "root" in keys else table.drop("root")


def _float(value: Any) -> float | None:
    return float(value) if isinstance(value, int | float) and not isinstance(value, bool) else None


def _int(value: Any) -> int | None:
    return int(value) if isinstance(value, int | float) and not isinstance(value, bool) else None


def status_breakdown(routes: pl.DataFrame) -> pl.DataFrame:
    """Routes and frames per route status (null status = no results file), most common first."""
    return (
        routes.with_columns(pl.col("status").fill_null("(no results file)"))
        .group_by("status", "status_group")
        .agg(pl.len().alias("routes"), pl.col("frames_in_manifest").sum().alias("frames"))
        .sort(["routes", "status"], descending=[True, False])
    )


def infraction_totals(routes: pl.DataFrame) -> pl.DataFrame:
    """Per infraction kind: total count over routes and the number of routes with at least one."""
    rows = [
        {
            "kind": kind,
            "count": int(routes[f"infractions_{kind}"].fill_null(0).sum()),
            "routes": int((routes[f"infractions_{kind}"].fill_null(0) > 0).sum()),
        }
        for kind in INFRACTION_KINDS
    ]
    return pl.DataFrame(rows, schema={"kind": pl.String, "count": pl.Int64, "routes": pl.Int64}).sort(
        "count", descending=True, maintain_order=True
    )


def policy_input(routes: pl.DataFrame) -> pl.DataFrame:
    """The route table in manifest column names, one row per route, for route_policy_reasons."""
    return routes.rename({"status": "route_status", "score": "route_score"})


def policy_drops(reasons: pl.DataFrame) -> pl.DataFrame:
    """Routes dropped per reason, with up to 3 example routes, from route_policy_reasons' table."""
    dropped = reasons.filter(pl.col("drop_reason").is_not_null())
    return (
        dropped.group_by("drop_reason")
        .agg(pl.len().alias("routes"), pl.col("route").sort().head(3).alias("examples"))
        .sort(["routes", "drop_reason"], descending=[True, False])
    )


# --- scenarios ----------------------------------------------------------------------------------


def scenario_town_counts(frame: pl.DataFrame) -> pl.DataFrame:
    """Frames per (scenario, town), with the scenario's total; scenarios by total, descending."""
    counts = (
        frame.group_by(pl.col("scenario").fill_null("(none)"), pl.col("town").fill_null("(none)"))
        .agg(pl.len().alias("frames"))
        .with_columns(pl.col("frames").sum().over("scenario").alias("scenario_frames"))
    )
    return counts.sort(["scenario_frames", "scenario", "town"], descending=[True, False, False])


# --- speed labels -------------------------------------------------------------------------------


def labelled(frame: pl.DataFrame) -> pl.DataFrame:
    """The valid frames (only they carry labels)."""
    return frame.filter(pl.col("valid"))


def class_histograms(frame: pl.DataFrame, classes: Sequence[float] = SPEED_CLASSES) -> pl.DataFrame:
    """Per speed class of the valid frames: hard count (no +1), two-hot soft count, and their shares."""
    rows = labelled(frame)
    hard = hard_class_counts(rows["target_speed"], rows["brake"], classes, plus_one=False)
    soft = two_hot_histogram(rows["target_speed"], rows["brake"], classes)
    return pl.DataFrame(
        {
            "class": np.arange(len(classes)),
            "speed": np.asarray(classes, dtype=np.float64),
            "hard": hard,
            "two_hot": soft,
            "hard_share": hard / max(hard.sum(), 1),
            "two_hot_share": soft / max(soft.sum(), 1e-12),
        }
    )


def speed_target_histogram(
    frame: pl.DataFrame, bins: int = 60, top: float | None = None
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """2-D histogram of (target_speed, speed) over valid frames: (counts[speed, target], target edges, speed edges)."""
    rows = labelled(frame).select("target_speed", "speed").drop_nulls().drop_nans()
    target, speed = rows["target_speed"].to_numpy(), rows["speed"].to_numpy()
    if top is None:
        top = max(float(np.quantile(np.concatenate([target, speed]), 0.999)) if target.size else 1.0, 1.0)
    edges = np.linspace(0.0, top, bins + 1)
    counts, _, _ = np.histogram2d(np.clip(speed, 0, top), np.clip(target, 0, top), bins=[edges, edges])
    return counts, edges, edges


def flag_rates(frame: pl.DataFrame, flags: Sequence[str] = FLAG_COLUMNS) -> pl.DataFrame:
    """Share of valid frames with each boolean flag set (flags absent from the manifest are left out)."""
    rows = labelled(frame)
    present = [f for f in flags if f in rows.columns]
    if not present:
        return pl.DataFrame(
            schema={"flag": pl.String, "frames": pl.Int64, "known": pl.Int64, "share": pl.Float64}
        )
    summary = rows.select(
        *[pl.col(f).cast(pl.Boolean).sum().cast(pl.Int64).alias(f"{f}.frames") for f in present],
        *[pl.col(f).is_not_null().sum().cast(pl.Int64).alias(f"{f}.known") for f in present],
    ).row(0, named=True)
    table = pl.DataFrame(
        {
            "flag": present,
            "frames": [summary[f"{f}.frames"] for f in present],
            "known": [summary[f"{f}.known"] for f in present],
        },
        schema={"flag": pl.String, "frames": pl.Int64, "known": pl.Int64},
    )
    return table.with_columns((pl.col("frames") / pl.col("known").clip(lower_bound=1)).alias("share"))


def label_problem_counts(frame: pl.DataFrame) -> dict[str, int]:
    """Valid frames whose speed label is unusable, per reason (missing brake / target speed, negative)."""
    rows = labelled(frame)
    return {
        name: int(mask.sum()) for name, mask in label_problems(rows["target_speed"], rows["brake"]).items()
    }


def per_scenario_share(frame: pl.DataFrame, mask: pl.Series, name: str) -> pl.DataFrame:
    """Per scenario: frames, frames where `mask` holds (as `name`), and its share; by share, descending."""
    return (
        frame.select(pl.col("scenario").fill_null("(none)"), mask.alias(name).fill_null(False))
        .group_by("scenario")
        .agg(pl.len().alias("frames"), pl.col(name).sum().cast(pl.Int64))
        .with_columns((pl.col(name) / pl.col("frames")).alias("share"))
        .sort(["share", "scenario"], descending=[True, False])
    )
