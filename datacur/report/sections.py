"""Sections about the manifest itself: overview, routes, scenarios, speed labels."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import polars as pl

from datacur._version import __version__
from datacur.errors import DatacurError
from datacur.filters.route_policy import policy_reason
from datacur.labels import SPEED_CLASSES
from datacur.report import aggregate, plots
from datacur.report.context import Context
from datacur.report.html import (
    Section,
    cards,
    code,
    count,
    facts,
    figure,
    grid,
    heading,
    lines,
    paragraph,
    share,
    size,
    table,
)
from datacur.weighting import compute_weights

#: Class weights the paper reports for TF++'s data (curation-rules.md), shown for reference.
PAPER_WEIGHTS = (0.29, 1.30, 0.69, 0.81, 4.43, 4.76, 3.90, 2.41)

_KIND_TEXT = {
    "raw": "an index of the dataset (every frame found on disk)",
    "filtered": "a filtered manifest (kept frames only, with keep_reason)",
    "keep-all": "a filtered manifest written with --keep-all (every row, with kept / drop_reason)",
}


def overview_section(ctx: Context) -> Section:
    summary = aggregate.overview(ctx.frame, ctx.metadata, ctx.routes)
    hours = summary["hours"]
    body = [
        paragraph(f"{ctx.path} is {_KIND_TEXT[summary['kind']]}."),
        cards(
            [
                (count(summary["frames"]), "frames"),
                (count(summary["valid"]), "valid frames", "good"),
                (count(summary["invalid"]), "invalid frames", "bad" if summary["invalid"] else "good"),
                (f"{summary['routes_with_frames']:,} / {summary['routes']:,}", "routes with frames / all"),
                (count(summary["scenarios"]), "scenarios"),
                (count(summary["towns"]), "towns"),
                ("–" if hours is None else f"{hours:,.1f} h", f"of driving at {summary['fps'] or '?'} fps"),
                _disk_card(summary["disk_bytes"], *summary["disk_routes"]),
            ]
        ),
        facts(
            [
                ("format", summary["format"]),
                ("dataset root(s)", lines(code(r, path=True) for r in summary["roots"])),
                ("frame rate", f"{summary['fps']} Hz" if summary["fps"] else "unknown"),
                ("schema version", ctx.metadata.get("schema_version")),
                ("written by datacur", ctx.metadata.get("datacur_version")),
            ]
        ),
        heading("Lineage: how this manifest was made"),
    ]
    lineage = aggregate.lineage_table(ctx.metadata)
    if lineage.height:
        rows = [
            [
                r["step"],
                code(r["command"]),
                code(r["parameters"] or "–", path=True),
                count(r["rows_in"]),
                count(r["rows_out"]),
            ]
            for r in lineage.iter_rows(named=True)
        ]
        body.append(
            table(
                ["#", "command", "parameters", "rows in", "rows out"], rows, [True, False, False, True, True]
            )
        )
    else:
        body.append(paragraph("The metadata records no lineage.", "note"))
    return Section("overview", "Overview", "\n".join(body))


def _disk_card(total: int | None, measured: int, routes: int) -> tuple[str, str]:
    """The disk footprint card: the routes' disk_bytes summed, or why it is unknown or partial."""
    again = f"re-index with datacur >= {__version__}"
    if total is None:
        return "unknown", f"disk footprint ({again})"
    if 0 < measured < routes:
        return f"≥ {size(total)}", f"disk footprint ({measured:,} of {routes:,} routes measured; {again})"
    return size(total), "disk footprint"


def routes_section(ctx: Context) -> Section:
    routes = ctx.routes
    statuses = aggregate.status_breakdown(routes)
    groups = dict(routes.group_by("status_group").len().iter_rows())
    reasons = aggregate.policy_input(routes).select(
        "route", "frames_in_manifest", "valid_in_manifest", policy_reason("tfpp").alias("drop_reason")
    )
    drops = aggregate.policy_drops(reasons)
    dropped = reasons.filter(pl.col("drop_reason").is_not_null())
    body = [
        paragraph(
            "Every route folder the index saw, from the manifest's metadata (routes without frames included)."
        ),
        cards(
            [
                (count(groups.get("Perfect", 0)), "Perfect", "good"),
                (count(groups.get("Completed", 0)), "Completed (with infractions)"),
                (count(groups.get("Failed", 0)), "Failed", "bad" if groups.get("Failed") else "good"),
                (
                    count(groups.get("no results", 0)),
                    "without results file",
                    "warn" if groups.get("no results") else "good",
                ),
                (count(dropped.height), "routes the tfpp policy drops", "warn" if dropped.height else "good"),
                (count(int(dropped["valid_in_manifest"].sum())), "valid frames in those routes"),
            ]
        ),
    ]
    infractions = aggregate.infraction_totals(routes)
    body.append(
        grid(
            figure(
                plots.hbar(
                    statuses["status"].to_list(),
                    statuses["routes"].to_list(),
                    "routes",
                    [plots.STATUS_COLORS.get(g, plots.GREY) for g in statuses["status_group"]],
                ),
                "Routes per results.json.gz status (green Perfect, blue Completed, red Failed, grey no results).",
            ),
            figure(
                plots.hbar(
                    infractions["kind"].to_list(),
                    infractions["count"].to_list(),
                    "infractions (all routes)",
                    plots.RED,
                ),
                "Infractions by kind, summed over routes.",
            ),
        )
    )
    body.append(heading("Routes the tfpp policy would drop, and why"))
    if drops.height:
        frames = dict(dropped.group_by("drop_reason").agg(pl.col("valid_in_manifest").sum()).iter_rows())
        rows = [
            [
                code(r["drop_reason"]),
                count(r["routes"]),
                count(frames.get(r["drop_reason"], 0)),
                lines(code(e, path=True) for e in r["examples"]),
            ]
            for r in drops.iter_rows(named=True)
        ]
        headers = ["reason", "routes", "valid frames", "example routes"]
        body.append(table(headers, rows, [False, True, True, False]))
        body.append(paragraph(_valid_frames_text(dropped), "note"))
    else:
        body.append(paragraph("None: TF++'s loader rule keeps every route.", "note"))
    body.append(paragraph(_POLICY_TEXT, "note"))
    with_frames = routes.filter(pl.col("frames_in_manifest") > 0)["frames_in_manifest"].to_numpy()
    body.append(
        figure(
            plots.histogram(with_frames, "frames in the route", "routes", width=plots.FULL),
            f"Frames per route ({with_frames.size:,} routes with frames; at 4 Hz, 100 frames = 25 s).",
        )
    )
    return Section("routes", "Routes", "\n".join(body))


def _valid_frames_text(dropped: pl.DataFrame) -> str:
    """Why the frames above are valid frames, and how many invalid ones the dropped routes also hold."""
    valid = int(dropped["valid_in_manifest"].sum())
    invalid = int(dropped["frames_in_manifest"].sum()) - valid
    text = (
        "Frames are counted as datacur filter's route-policy step sees them: valid frames only, because "
        "its valid step drops invalid frames first, so these numbers match the filter waterfall."
    )
    if invalid:
        text += (
            f" These routes also hold {invalid:,} invalid frame{'s' if invalid != 1 else ''} "
            f"({valid + invalid:,} frames in all); the filter counts those under its valid step."
        )
    return text


_POLICY_TEXT = (
    "tfpp drops a route whose folder starts with FAILED_ (failed_folder), that has no readable results "
    "(no_results), whose score is below 100 for anything but min-speed infractions (infractions), or whose "
    "status is a Failed kind that TF++ excludes (failed_status)."
)


def scenarios_section(ctx: Context) -> Section:
    counts = aggregate.scenario_town_counts(ctx.frame)
    scenarios = counts.unique("scenario", maintain_order=True)["scenario"].to_list()
    towns = sorted(counts["town"].unique().to_list())
    wide = counts.pivot(on="town", index="scenario", values="frames").fill_null(0)
    order = pl.DataFrame({"scenario": scenarios}).join(wide, on="scenario", how="left")
    stacks = {town: order[town].to_numpy().astype(float) for town in towns}
    body = [
        paragraph("Frames per scenario type, split by town (the paper's figure of scenario frequencies).")
    ]
    if scenarios:
        body.append(
            figure(
                plots.stacked_hbar(scenarios, stacks, plots.town_colors(towns), "frames"),
                "Frames per scenario and town.",
            )
        )
    per_scenario = ctx.routes.group_by("scenario").agg(pl.len().alias("routes"))
    summary = (
        counts.group_by("scenario", maintain_order=True)
        .agg(pl.col("frames").sum(), pl.col("town").n_unique().alias("towns"))
        .join(per_scenario, on="scenario", how="left")
    )
    total = max(ctx.frame.height, 1)
    rows = [
        [r["scenario"], count(r["routes"]), count(r["frames"]), share(r["frames"] / total), count(r["towns"])]
        for r in summary.iter_rows(named=True)
    ]
    body.append(
        table(
            ["scenario", "routes", "frames", "share", "towns"],
            rows,
            [False, True, True, True, True],
            wide=True,
        )
    )
    return Section("scenarios", "Scenarios", "\n".join(body))


def speed_section(ctx: Context) -> Section:
    classes = ctx.classes
    frame = ctx.frame.filter(pl.col("kept").fill_null(False)) if "kept" in ctx.frame.columns else ctx.frame
    labelled = aggregate.labelled(frame)
    which = "valid kept frames (kept = true)" if "kept" in ctx.frame.columns else "valid frames"
    body = [
        paragraph(
            f"Target-speed labels of the {which} over TF++'s speed classes (m/s). Braking puts a frame in "
            "class 0; the two-hot label splits a speed between its two neighbouring classes."
        )
    ]
    if labelled.height == 0:
        body.append(paragraph("The manifest has no valid frames, so there are no labels to show.", "note"))
        return Section("speed", "Speed labels", "\n".join(body))
    histograms = aggregate.class_histograms(frame, classes)
    weights = _weights(frame, classes)
    flags = aggregate.flag_rates(frame)
    brake = flags.filter(pl.col("flag") == "brake")["share"]
    problems = aggregate.label_problem_counts(frame)
    hard = histograms["hard_share"].to_numpy()
    body.append(
        cards(
            [
                (count(labelled.height), "valid (labelled) frames"),
                (share(brake[0]) if brake.len() else "–", "brake share"),
                (share(hard[0]), "hard class 0"),
                (_skew(weights), "max / min class weight"),
                (
                    count(sum(problems.values())),
                    "unusable labels",
                    "bad" if sum(problems.values()) else "good",
                ),
            ]
        )
    )
    reference = PAPER_WEIGHTS if tuple(classes) == SPEED_CLASSES else None
    body.append(
        grid(
            figure(
                plots.grouped_bars(
                    classes,
                    {
                        "hard class": histograms["hard"].to_numpy(),
                        "two-hot (soft)": histograms["two_hot"].to_numpy(),
                    },
                    "frames",
                ),
                "Frames per speed class: the hard class (TF++'s balancing rule) and the two-hot soft count.",
            ),
            figure(
                plots.weight_bars(classes, np.asarray(weights["weights"]), reference),
                "TF++ class weights N / (K · n_c) of the hard counts (+1 per class)"
                + (", each with the paper's weight for its data beside it (orange)." if reference else "."),
            )
            if weights
            else paragraph("No weights: no frame has a usable label.", "note"),
        )
    )
    rows = [
        [
            r["class"],
            plots.class_labels([r["speed"]])[0],
            count(r["hard"]),
            share(r["hard_share"]),
            f"{r['two_hot']:,.1f}",
            share(r["two_hot_share"]),
            f"{weights['weights'][r['class']]:,.2f}" if weights else "–",
            *([f"{reference[r['class']]:.2f}"] if reference else []),
        ]
        for r in histograms.iter_rows(named=True)
    ]
    headers = ["class", "speed (m/s)", "hard frames", "share", "two-hot mass", "share", "TF++ weight"]
    headers += ["paper's weight"] if reference else []
    body.append(table(headers, rows, [True] * len(headers)))
    counts, target_edges, speed_edges = aggregate.speed_target_histogram(frame)
    body.append(
        grid(
            figure(
                plots.speed_heatmap(counts, target_edges, speed_edges),
                "Ego speed against target speed (log colour scale): below the diagonal the car is slower than its label.",
            ),
            figure(
                plots.hbar(
                    flags["flag"].to_list(),
                    flags["share"].to_list(),
                    "share of valid frames",
                    plots.ORANGE,
                    percent=True,
                ),
                "Share of valid frames with each flag set: brake, the hazard flags and proximity flags.",
            ),
        )
    )
    if weights and weights.get("class_zero"):
        body.append(_class_zero(weights["class_zero"]))
    return Section("speed", "Speed labels", "\n".join(body))


def _weights(frame: pl.DataFrame, classes: Sequence[float]) -> dict[str, Any] | None:
    try:
        return compute_weights(frame, analyzers=(), classes=classes)
    except DatacurError:
        return None


def _skew(weights: dict[str, Any] | None) -> str:
    if not weights:
        return "–"
    values = np.asarray(weights["weights"], dtype=float)
    ratio = values.max() / values.min()
    return f"{ratio:,.1f}×" if ratio < 100 else f"{ratio:,.0f}×"


def _class_zero(zero: dict[str, Any]) -> str:
    total = max(zero["frames"], 1)
    cells = [
        ("braking for a hazard (moving, flag set)", zero["braking_for_hazard"]),
        ("waiting for a hazard (standing, flag set)", zero["waiting_for_hazard"]),
        ("braking without a hazard flag", zero["braking_without_hazard"]),
        ("waiting without a hazard flag", zero["waiting_without_hazard"]),
        ("ego speed unknown", zero["speed_unknown"]),
    ]
    rows = [[name, count(n), share(n / total)] for name, n in cells if n or "unknown" not in name]
    return (
        heading("What class 0 holds")
        + paragraph(
            f"Class 0 (braking) has {zero['frames']:,} frames. Many are redundant waits; the few where the car "
            f"starts braking matter most, which is why the paper trains without frequency weights. "
            f"Standing means speed ≤ {zero['standing_speed']} m/s.",
            "note",
        )
        + table(["class-0 frames", "frames", "share"], rows, [False, True, True])
    )
