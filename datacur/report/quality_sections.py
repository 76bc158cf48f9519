"""Sections about the data's quality: the expert's driving scores, the route map, the column profile."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import numpy.typing as npt
import polars as pl

from datacur.metrics import COEFFICIENT_KINDS, group_metrics, route_metrics
from datacur.report import plots, profile, routemap
from datacur.report.context import Context
from datacur.report.html import (
    Raw,
    Section,
    Sortable,
    cards,
    code,
    count,
    esc,
    figure,
    heading,
    paragraph,
    share,
    sparkline,
    table,
)
from datacur.schema import INFRACTION_KINDS

#: The formula the report scores with (datacur metrics' default).
FORMULA = "lb2.0"


def _number(value: float | None, spec: str) -> str:
    return "–" if value is None or (isinstance(value, float) and math.isnan(value)) else format(value, spec)


def _per_km(row: dict[str, Any]) -> float | None:
    """Infractions per km of the kinds the coefficient I counts, pooled over the row's km."""
    km = row["km_total"]
    if not km:
        return None
    return float(sum(row[f"n_{kind}"] or 0 for kind in COEFFICIENT_KINDS) / km)


def _top_kind(row: dict[str, Any]) -> str:
    counts = {kind: row[f"n_{kind}"] or 0 for kind in INFRACTION_KINDS}
    kind = max(counts, key=lambda k: counts[k])
    short = kind.removesuffix("_infractions").removeprefix("collisions_").replace("_", " ")
    return f"{short} ({counts[kind]:,})" if counts[kind] else "none"


def _score_row(row: dict[str, Any], name: object) -> list[object]:
    return [
        name,
        count(row["routes"]),
        _number(row["rc_mean"], ".1f"),
        _number(row["ds_recorded_mean"], ".1f"),
        _number(row["ds_mean"], ".1f"),
        _number(row["km_total"], ".2f"),
        _number(row["coefficient_pooled"], ".3f"),
        _number(row["ds_norm_pooled"], ".1f"),
        _number(_per_km(row), ".3f"),
        _top_kind(row),
    ]


def metrics_section(ctx: Context) -> Section:
    entries = [e for e in ctx.metadata.get("routes") or [] if isinstance(e, dict)]
    routes = route_metrics(entries, FORMULA)
    unscored = len(entries) - routes.height
    body = [
        paragraph(
            "How well the expert drove: the leaderboard record (results.json.gz) of each route, scored as "
            f"datacur metrics scores it ({FORMULA}; docs/metrics.md). RC is the route completion, DS the "
            "driving score (recorded, and recomputed from the infraction counts), I the paper's infraction "
            "coefficient (penalties per km driven) and DS^ = RC × I its normalised driving score. RC and DS "
            "are means over routes, as the leaderboard averages; km, I, DS^ and infractions per km are "
            "pooled over the km driven."
        )
    ]
    if routes.height == 0:
        body.append(
            paragraph(
                f"None of the {len(entries):,} route folders has a results record (results.json.gz), "
                "so there are no scores to show.",
                "note",
            )
        )
        return Section("metrics", "Driving scores", "\n".join(body))
    summary = group_metrics(routes, None, FORMULA).row(0, named=True)
    mismatches = int(
        routes.select((pl.col("is_mismatch") | pl.col("ds_mismatch")).fill_null(False).sum()).item()
    )
    body.append(
        cards(
            [
                (f"{routes.height:,} / {len(entries):,}", "routes with a results record / all"),
                (_number(summary["ds_recorded_mean"], ".1f"), "mean DS (recorded)"),
                (_number(summary["rc_mean"], ".1f"), "mean RC"),
                (_number(summary["coefficient_pooled"], ".3f"), "I (pooled)"),
                (_number(summary["ds_norm_pooled"], ".1f"), "DS^ = RC × I (pooled)"),
                (_number(summary["km_total"], ",.1f"), "km driven"),
                (_number(_per_km(summary), ".3f"), "penalised infractions per km"),
                (count(mismatches), "routes whose recomputed score differs", "bad" if mismatches else "good"),
            ]
        )
    )
    groups = group_metrics(routes, "scenario", FORMULA).sort("scenario")
    headers = [
        "scenario",
        "routes",
        "RC",
        "DS",
        "DS recomputed",
        "km",
        "I",
        "DS^",
        "infractions / km",
        "most frequent",
    ]
    numeric = [False, *[True] * 8, False]
    rows = [_score_row(row, row["scenario"] or "(none)") for row in groups.iter_rows(named=True)]
    body.append(table(headers, rows, numeric, wide=True, footer=_score_row(summary, "all routes")))
    rates = [
        (kind, summary[f"per_km_{kind}"])
        for kind in INFRACTION_KINDS
        if summary[f"n_{kind}"] and summary["km_total"]
    ]
    if rates:
        body.append(
            figure(
                plots.hbar(
                    [kind for kind, _ in rates],
                    [float(rate) for _, rate in rates],
                    "infractions per km driven (all routes)",
                    plots.RED,
                    value_format=".3f",
                    width=plots.FULL,
                ),
                "Infractions per km driven by kind, pooled over all routes with a length (kinds that occur).",
            )
        )
    body += [paragraph(note, "note") for note in _metric_notes(routes, summary, unscored)]
    return Section("metrics", "Driving scores", "\n".join(body))


def _metric_notes(routes: pl.DataFrame, summary: dict[str, Any], unscored: int) -> list[str]:
    notes = []
    if unscored:
        notes.append(
            f"{unscored:,} route folder{'s have' if unscored != 1 else ' has'} no results record and "
            f"{'are' if unscored != 1 else 'is'} left out of the scores (the Routes section lists them)."
        )
    no_length = routes.filter(pl.col("route_length").is_null()).height
    if no_length:
        notes.append(
            f"{no_length:,} routes have no route length (meta.route_length; manifests indexed before datacur "
            "kept it): km, I, DS^ and infractions per km leave them out; re-index to add them."
        )
    unknown = routes.filter(pl.col("is").is_null()).height
    if unknown:
        notes.append(
            f"DS recomputed leaves out {unknown:,} routes with a min-speed or outside-lanes infraction: their "
            "penalty depends on a percentage in the infraction's message, which the manifest does not keep "
            "(datacur metrics on the dataset root recomputes them)."
        )
    if summary["x_max"] is not None and summary["route_length_km_mean"]:
        length = summary["route_length_km_mean"]
        verdict = (
            f"stopping after {summary['x_max']:.1%} of a route would score higher (DS {summary['ds_max']:.1f})"
            if summary["stop_pays"]
            else "stopping early would not score higher"
        )
        notes.append(
            f"Early termination: at the mean route length L = {length:.3f} km and the pooled I = "
            f"{summary['coefficient_pooled']:.3f}, {verdict}; it pays when I < e^(-1/L) = {math.exp(-1 / length):.3f}."
        )
    return notes


def map_section(ctx: Context) -> Section:
    towns = routemap.town_paths(ctx.frame, ctx.kept)
    body = [
        paragraph(
            "Every route's path from the manifest's x / y positions (world coordinates in metres), one panel "
            "per town, so a reader sees where the data was driven and which roads the filter keeps."
        )
    ]
    if not towns:
        body.append(
            paragraph("The manifest has no valid frame with an x / y position: there is no map.", "note")
        )
        return Section("map", "Route map", "\n".join(body))
    known = any(bool(np.isfinite(town.kept).any()) for town in towns)
    if known:
        source = (
            f"kept in {ctx.other_path}"
            if ctx.other_path
            else "kept (this manifest's kept / keep_reason columns)"
        )
        body.append(
            f'<p class="legend"><span class="swatch" style="background:{plots.MAP_KEPT}"></span>{esc(source)}'
            f'<span class="swatch" style="background:{plots.MAP_DROPPED}"></span>dropped</p>'
        )
    points = sum(town.x.size for town in towns)
    frames = sum(town.frames for town in towns)
    caption = f"Route paths per town: {points:,} points for {frames:,} valid frames." + (
        " A stretch is blue when at least half of its frames are kept, grey otherwise." if known else ""
    )
    body.append(figure(plots.route_map(towns), caption))
    steps = ", ".join(f"{town.town} {town.step:.1f} m" for town in towns)
    body.append(
        paragraph(
            "Paths are thinned by distance driven: a route keeps one point per step along its path (a car "
            f"standing at a light is one point), at most {routemap.BUDGET:,} points in all, so the map's size "
            f"does not grow with the frames. Steps: {steps}.",
            "note",
        )
    )
    return Section("map", "Route map", "\n".join(body))


def _range(column: profile.ColumnProfile) -> Sortable:
    if column.kind == "flag":
        return Sortable("false / true", 0)
    if column.kind == "category":
        return Sortable(", ".join(column.categories) or "–", column.low if column.low is not None else "")
    if column.low is None or column.high is None:
        return Sortable("–", "")
    return Sortable(f"{_short(column.low)} – {_short(column.high)}", column.low)


def _short(value: float) -> str:
    """Three significant digits, thousands in full ("1,087", not "1.09e+03")."""
    return f"{value:,.0f}" if abs(value) >= 1000 else f"{value:.3g}"


def _spark(column: profile.ColumnProfile) -> Raw:
    if not column.histogram:
        return Raw("")
    if column.kind == "flag":
        label = f"{column.name}: {column.histogram[0]:,} false, {column.histogram[1]:,} true"
    elif column.kind == "category":
        label = f"{column.name}: " + ", ".join(
            f"{c} {n:,}" for c, n in zip(column.categories, column.histogram, strict=True)
        )
    else:
        label = f"{column.name}: {len(column.histogram)} bins from {column.low:.4g} to {column.high:.4g}"
    width = 120 if column.kind in ("number", "count") else min(120, 14 * len(column.histogram))
    return sparkline(column.histogram, label, width=width)


def _typical(column: profile.ColumnProfile) -> str:
    if column.mean is None:
        return "–"
    return f"{column.mean:.1%} true" if column.kind == "flag" else _short(column.mean)


def profile_section(ctx: Context) -> Section:
    columns = profile.column_profiles(ctx.frame)
    body = [
        paragraph(
            "Each label column over the valid frames, as a data profiler shows it: the share missing (null), "
            "the share invalid (a value its column cannot hold), the range of the finite values, the mean (for "
            "a flag: the share set) and a histogram. Invalid frames have no labels; Data problems counts them."
        )
    ]
    if not columns or columns[0].frames == 0:
        body.append(paragraph("The manifest has no valid frames to profile.", "note"))
        return Section("profile", "Column profile", "\n".join(body))
    rows = [
        [
            code(column.name),
            f"{column.kind}: {column.rule}",
            share(column.missing_share),
            share(column.invalid_share),
            _range(column),
            _typical(column),
            _spark(column),
        ]
        for column in columns
    ]
    headers = ["column", "kind: valid when", "missing", "invalid", "range", "mean", "histogram"]
    body.append(table(headers, rows, [False, False, True, True, True, True, False], wide=True))
    body.append(
        paragraph(
            f"{columns[0].frames:,} valid frames. checkpoints is profiled by its number of path points; "
            "command and next_command by their RoadOption values (histogram bars in the order of the range).",
            "note",
        )
    )
    names, matrix, used = profile.correlations(ctx.frame)
    if len(names) >= 2 and used >= 2:
        body.append(heading("Correlation of the main labels"))
        body.append(_matrix(names, matrix))
        body.append(
            paragraph(
                f"Pearson correlation over the {used:,} valid frames where all of these are known (flags as "
                "0 / 1); red positive, blue negative, – for a column that never changes.",
                "note",
            )
        )
    return Section("profile", "Column profile", "\n".join(body))


def _matrix(names: list[str], matrix: npt.NDArray[np.float64]) -> str:
    head = "".join(f"<th>{esc(name).replace('_', '_<wbr>')}</th>" for name in names)
    rows = []
    for name, values in zip(names, matrix, strict=True):
        cells = "".join(_correlation_cell(float(v)) for v in values)
        rows.append(f"<tr><th>{esc(name)}</th>{cells}</tr>")
    return (
        f'<table class="matrix"><thead><tr><th></th>{head}</tr></thead><tbody>{"".join(rows)}</tbody></table>'
    )


def _correlation_cell(value: float) -> str:
    if math.isnan(value):
        return "<td>–</td>"
    rgb = "196, 71, 61" if value > 0 else "52, 103, 166"
    ink = "; color: #fff" if abs(value) > 0.6 else ""
    return f'<td style="background: rgba({rgb}, {abs(value) * 0.8:.2f}){ink}">{value:.2f}</td>'.replace(
        ">-0.00<", ">0.00<"
    )
