"""The report's presets section (`datacur report --presets`): the frames each preset keeps, per
scenario, and how the presets' selections overlap; plus the routes TF++'s loader reads with a
shifted frame range (LiDAR gaps). Each preset runs with its defaults and seed 0 on the manifest.
"""

from __future__ import annotations

from typing import Any

import polars as pl
import pyarrow.parquet as pq

from datacur.filtering import PresetChain, filter_manifest, preset_chain, view_columns
from datacur.filters.tfpp_frames import lidar_gap_routes
from datacur.manifest import read_manifest
from datacur.presets import PRESETS
from datacur.report import aggregate
from datacur.report.context import Context
from datacur.report.html import Section, code, count, heading, paragraph, share, table

#: At most this many LiDAR-gap routes are listed (the count is always given).
MAX_GAP_ROUTES = 20


def preset_kept(frame: pl.DataFrame, seed: int = 0) -> tuple[dict[str, pl.Series], dict[str, list[str]]]:
    """Per preset that `frame` has the columns for: its `kept` flags (aligned with the rows); and per
    preset that it lacks columns for, the missing columns."""
    kept: dict[str, pl.Series] = {}
    missing: dict[str, list[str]] = {}
    for name in PRESETS:
        chain = preset_chain(name)
        lacking = _lacking(chain, frame.columns)
        if lacking:
            missing[name] = lacking
            continue
        decided, _ = filter_manifest(frame, chain, seed=seed, keep_all=True)
        kept[name] = decided["kept"].alias(name)
    return kept, missing


def _lacking(chain: PresetChain, columns: list[str]) -> list[str]:
    wanted = {c for step in chain for c in step.filter.required_columns(step.params)}
    return sorted(wanted - set(columns))


def per_scenario(frame: pl.DataFrame, kept: dict[str, pl.Series]) -> pl.DataFrame:
    """One row per scenario: `frames`, and per preset the frames it keeps."""
    flags = frame.select(pl.col("scenario").fill_null("(none)")).with_columns(list(kept.values()))
    return (
        flags.group_by("scenario")
        .agg(pl.len().alias("frames"), *(pl.col(name).sum() for name in kept))
        .sort("frames", "scenario", descending=[True, False])
    )


def overlap(kept: dict[str, pl.Series]) -> pl.DataFrame:
    """Per pair of presets (a, b): frames both keep, and that share of a's and of b's kept frames."""
    rows = []
    for a, flags_a in kept.items():
        for b, flags_b in kept.items():
            both = int((flags_a & flags_b).sum())
            rows.append((a, b, both, _ratio(both, int(flags_a.sum())), _ratio(both, int(flags_b.sum()))))
    schema = {"a": pl.String, "b": pl.String, "both": pl.Int64, "of_a": pl.Float64, "of_b": pl.Float64}
    return pl.DataFrame(rows, schema=schema, orient="row")


def _ratio(part: int, whole: int) -> float | None:
    return part / whole if whole else None


def _frame(ctx: Context) -> pl.DataFrame:
    """The columns the presets read, from the manifest file (the report loads fewer)."""
    names = pq.read_schema(ctx.path).names
    chains = [preset_chain(name) for name in PRESETS]
    wanted = {c for chain in chains for c in view_columns(chain, names)} | {"scenario", "lidar_path"}
    return read_manifest(ctx.path, columns=[name for name in names if name in wanted])


def presets_section(ctx: Context) -> Section:
    frame = _frame(ctx)
    kept, missing = preset_kept(frame)
    total = frame.height
    body = [
        paragraph(
            "The frames each preset of datacur filter --preset keeps on this manifest, with its defaults "
            "and seed 0: the paper's recipe, TF++'s Leaderboard 2.0 loader and DriveLM-CARLA's keyframes "
            "(docs/presets.md gives their rules and sources)."
        )
    ]
    if aggregate.manifest_kind(frame) == "filtered":
        body.append(
            paragraph(
                "This manifest holds only the frames a filter kept: the presets see gaps where frames "
                "were dropped; run the report on the indexed manifest to compare them.",
                "note",
            )
        )
    rows: list[list[Any]] = []
    for name, flags in kept.items():
        chosen = frame.filter(flags)
        rows.append(
            [
                code(name),
                PRESETS[name].description,
                count(chosen.height),
                share(_ratio(chosen.height, total)),
                count(chosen["route"].n_unique()),
            ]
        )
    rows += [
        [code(name), f"not run: the manifest lacks {', '.join(cols)}", "–", "–", "–"]
        for name, cols in missing.items()
    ]
    body.append(
        table(
            ["preset", "selection", "frames kept", "of all", "routes"],
            rows,
            [False, False, True, True, True],
            wide=True,
        )
    )
    if kept:
        body += [heading("Frames kept per scenario"), _scenario_table(per_scenario(frame, kept), list(kept))]
        body += [heading("Overlap"), _overlap_table(overlap(kept), frame.height, kept)]
    if "tfpp-loader" in kept:
        body += _gap_text(frame)
    return Section("presets", "Presets", "\n".join(body))


def _scenario_table(scenarios: pl.DataFrame, names: list[str]) -> str:
    headers = ["scenario", "frames", *(f"{name}" for name in names)]
    rows = [
        [row["scenario"], count(row["frames"])]
        + [f"{count(row[name])} ({share(_ratio(row[name], row['frames']))})" for name in names]
        for row in scenarios.iter_rows(named=True)
    ]
    return table(headers, rows, [False, True, *([True] * len(names))], scroll=len(rows) > 15, wide=True)


def _overlap_table(pairs: pl.DataFrame, total: int, kept: dict[str, pl.Series]) -> str:
    names = list(kept)
    rows = []
    for a in names:
        cells: list[Any] = [code(a)]
        for b in names:
            pair = pairs.filter((pl.col("a") == a) & (pl.col("b") == b)).row(0, named=True)
            cells.append(f"{count(pair['both'])} ({share(pair['of_a'])})")
        rows.append(cells)
    every = pl.DataFrame(list(kept.values()))
    anywhere = int(every.select(pl.any_horizontal(pl.all())).to_series().sum())
    everywhere = int(every.select(pl.all_horizontal(pl.all())).to_series().sum())
    note = paragraph(
        f"A row's cells: frames kept by both presets, and that share of the row preset's frames. "
        f"Kept by every preset: {everywhere:,}; by at least one: {anywhere:,}; by none: {total - anywhere:,} "
        f"of {total:,}.",
        "note",
    )
    return table(["kept by", *names], rows, [False, *([True] * len(names))]) + note


def _gap_text(frame: pl.DataFrame) -> list[str]:
    gaps = lidar_gap_routes(frame)
    if gaps.is_empty():
        return [
            heading("TF++ loader: LiDAR gaps"),
            paragraph("No route has a gap in its LiDAR frames.", "note"),
        ]
    rows = [
        [
            code(row["route"], path=True),
            count(row["lidar_files"]),
            count(row["last_lidar_frame"]),
            ", ".join(map(str, row["missing_lidar_frames"][:10]))
            + (" ..." if len(row["missing_lidar_frames"]) > 10 else ""),
        ]
        for row in gaps.head(MAX_GAP_ROUTES).iter_rows(named=True)
    ]
    return [
        heading("TF++ loader: LiDAR gaps"),
        paragraph(
            f"{gaps.height:,} routes have gaps in their LiDAR frame indices. TF++'s loader takes a route's "
            "frame range from the count of its LiDAR files, so on these it trains on a range that includes "
            "the missing frames and leaves out as many at the end (keep_reason missing_lidar / lidar_gap).",
        ),
        table(
            ["route", "LiDAR files", "last LiDAR frame", "missing"],
            rows,
            [False, True, True, False],
            wide=True,
        ),
    ]
