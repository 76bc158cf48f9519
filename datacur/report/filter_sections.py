"""Sections about which frames a filter keeps: label changes, the comparison, and data problems."""

from __future__ import annotations

from typing import Any

import polars as pl

from datacur.report import aggregate, changes, plots
from datacur.report.context import Context
from datacur.report.html import (
    Section,
    cards,
    code,
    count,
    figure,
    grid,
    heading,
    lines,
    paragraph,
    share,
    table,
)

#: Routes drawn as timelines in the label-change section.
TIMELINE_ROUTES = 3


def warning_paragraphs(metadata: dict[str, Any] | None) -> list[str]:
    """The filter step's warnings (changes.filter_warnings) as paragraphs: datacur filter printed
    them when it ran."""
    return [
        paragraph(f"When it ran, the filter warned: {warning}", "warn")
        for warning in changes.filter_warnings(metadata)
    ]


def label_change_section(ctx: Context) -> Section:
    body = [paragraph(ctx.label_change_note)]
    if ctx.other is None:  # a filtered manifest on its own; with --compare, the comparison says it
        body.extend(warning_paragraphs(ctx.metadata))
    if ctx.label_change is None:
        body.append(
            paragraph("Not available: the manifest lacks the columns the label-change test reads.", "note")
        )
        return Section("label-changes", "Label changes", "\n".join(body))
    valid = ctx.frame["valid"].fill_null(False)
    changed = ctx.label_change & valid
    total = int(valid.sum())
    if total == 0:
        body.append(paragraph("The manifest has no valid frames, so no frame is a label change.", "note"))
        return Section("label-changes", "Label changes", "\n".join(body))
    overall = int(changed.sum()) / max(total, 1)
    body.append(
        cards(
            [
                (share(overall), "of valid frames are label changes"),
                (count(int(changed.sum())), "label-change frames"),
                (count(total - int(changed.sum())), "other valid frames"),
            ]
        )
    )
    per_scenario = aggregate.per_scenario_share(
        ctx.frame.filter(valid), changed.filter(valid), "label_changes"
    )
    body.append(
        figure(
            plots.hbar(
                per_scenario["scenario"].to_list(),
                per_scenario["share"].to_list(),
                "share of the scenario's valid frames that are label changes",
                percent=True,
                reference=overall,
                reference_label=f"all: {overall:.1%}",
                width=plots.FULL,
            ),
            "Label-change share per scenario; the dashed line is the share over all scenarios.",
        )
    )
    source = ctx.frame if ctx.kept is None else ctx.frame.filter(ctx.kept)
    examples = changes.example_routes(source, TIMELINE_ROUTES)
    if examples:
        body.append(heading("Example routes"))
        body.append(paragraph(_timeline_text(ctx), "note"))
    for route in examples:
        brake_as_zero = ctx.label_change_parameters["brake_as_zero"]
        line = changes.timeline(ctx.frame, route, ctx.label_change, ctx.kept, brake_as_zero)
        changed_share: float = line.select(pl.col("label_change").mean()).item() or 0.0
        caption = f"{line.height:,} frames, {changed_share:.0%} of them label changes."
        body.append(figure(plots.timeline(line, route["route"]), caption))
    return Section("label-changes", "Label changes", "\n".join(body))


def _timeline_text(ctx: Context) -> str:
    if ctx.kept is None:
        return (
            "Effective target speed (0 while braking) and the angle of the 10th path checkpoint; the strip "
            "marks the label-change frames the filter always keeps."
        )
    return (
        "Effective target speed (0 while braking) and the angle of the 10th path checkpoint; the strip marks "
        "frames the filtered manifest keeps as label changes, keeps for another reason, or drops."
    )


def compare_section(ctx: Context) -> Section:
    base, other = ctx.frame, ctx.other
    assert other is not None, "the comparison section is built only when a second manifest is given"
    kept = ctx.kept  # changes.kept_in(base, other), computed once when the context was built
    assert kept is not None, "a context with a compared manifest has its kept flags"
    kept_rows = int(kept.sum())
    other_rows = changes.kept_rows(other)
    step = changes.filter_step(ctx.other_metadata) or {}
    epochs = step.get("epoch_factor")
    body = [
        paragraph(
            f"{ctx.path} (before) against {ctx.other_path} (after): a frame counts as kept when the same "
            "route and frame index is in the after-manifest."
        ),
        cards(
            [
                (count(base.height), "frames before"),
                (count(other_rows), "frames after"),
                (share(kept_rows / max(base.height, 1)), "of the frames kept", "good"),
                ("–" if epochs is None else f"{epochs:.2f}×", "epoch factor (filter lineage)"),
                (
                    count(other_rows - kept_rows),
                    "after-frames missing before",
                    "bad" if other_rows > kept_rows else "good",
                ),
            ]
        ),
    ]
    body.extend(warning_paragraphs(ctx.other_metadata))
    steps = changes.waterfall(ctx.other_metadata)
    if steps is not None and steps.height:
        waterfall = plots.waterfall(
            steps["step"].to_list(),
            steps["rows_in"].to_list(),
            steps["dropped"].to_list(),
            int(steps["rows_out"][-1]),
        )
        body.append(
            figure(
                waterfall,
                "Filter waterfall from the after-manifest's lineage: rows in, dropped by each filter, kept.",
            )
        )
        rows = [
            [code(r["step"]), count(r["rows_in"]), count(r["dropped"]), count(r["rows_out"]), r["why"] or "–"]
            for r in steps.iter_rows(named=True)
        ]
        body.append(
            table(["filter", "rows in", "dropped", "rows out", "why"], rows, [False, True, True, True, False])
        )
    else:
        body.append(
            paragraph(
                "The after-manifest's lineage records no filter step, so there is no waterfall.", "note"
            )
        )
    reasons = changes.keep_reasons(other)
    if reasons.height:
        rows = [[r["outcome"], code(r["reason"]), count(r["frames"])] for r in reasons.iter_rows(named=True)]
        body.append(heading("Why frames were kept"))
        body.append(table(["outcome", "reason", "frames"], rows, [False, False, True]))
    by_scenario = _with_drop_notes(
        changes.kept_share_by(base, kept, "scenario"),
        changes.dominant_reason(
            base, changes.drop_reasons(base, other, ctx.other_metadata, kept), "scenario"
        ),
    )
    by_class = changes.kept_share_by_class(base, kept, ctx.classes)
    overall = kept_rows / max(base.height, 1)
    body.append(
        figure(
            plots.hbar(
                by_scenario["scenario"].to_list(),
                by_scenario["share"].to_list(),
                "kept share of the scenario's frames",
                plots.GREEN,
                percent=True,
                reference=overall,
                reference_label=f"all: {overall:.1%}",
                width=plots.FULL,
                notes=by_scenario["note"].to_list(),
            ),  # fmt: skip
            "Kept fraction per scenario; a scenario with no frame kept names the filter (and rule) that "
            "dropped most of its frames.",
        )
    )
    before = aggregate.class_histograms(base, ctx.classes)
    after = aggregate.class_histograms(base.filter(kept), ctx.classes)
    body.append(
        grid(
            figure(
                plots.grouped_bars(
                    ctx.classes,
                    {"kept share": by_class["share"].to_numpy()},
                    "kept share",
                    (plots.GREEN,),
                    percent=True,
                ),
                "Kept fraction per hard speed class.",
            ),
            figure(
                plots.grouped_bars(
                    ctx.classes,
                    {"before": before["hard_share"].to_numpy(), "after": after["hard_share"].to_numpy()},
                    "share of labelled frames",
                    percent=True,
                ),
                "Hard class distribution before and after.",
            ),
        )
    )
    rows = [
        [
            b["class"],
            plots.class_labels([b["speed"]])[0],
            count(b["hard"]),
            share(b["hard_share"]),
            count(a["hard"]),
            share(a["hard_share"]),
            share(c["share"]) if c["frames"] else "–",
        ]
        for b, a, c in zip(
            before.iter_rows(named=True),
            after.iter_rows(named=True),
            by_class.iter_rows(named=True),
            strict=True,
        )
    ]
    headers = ["class", "speed (m/s)", "before", "share", "after", "share", "kept"]
    body.append(table(headers, rows, [True] * len(headers)))
    return Section("compare", "Before and after filtering", "\n".join(body))


def _with_drop_notes(shares: pl.DataFrame, dominant: pl.DataFrame) -> pl.DataFrame:
    """`shares` (kept_share_by) with a `note` naming the main drop reason of scenarios with nothing kept."""
    reason = pl.format("dropped by {}", pl.col("reason"))
    percent = (pl.col("reason_share") * 100).round(0).cast(pl.Int64)
    partly = pl.format("dropped mostly by {}: {}% of its frames", pl.col("reason"), percent)
    note = (
        pl.when(pl.col("kept") > 0)
        .then(pl.lit(None, pl.String))
        .when(pl.col("reason_share") >= 0.995)
        .then(reason)
        .otherwise(partly)
    )
    return shares.join(dominant, on="scenario", how="left", maintain_order="left").with_columns(
        note.alias("note")
    )


def problems_section(ctx: Context) -> Section:
    kinds = changes.error_kinds(ctx.frame)
    route_errors = changes.route_errors(ctx.routes)
    label_problems = aggregate.label_problem_counts(ctx.frame)
    invalid = int(kinds["frames"].sum()) if kinds.height else 0
    body = [
        paragraph(
            "Bad data is data: frames whose measurements could not be read are kept in the manifest as invalid rows."
        ),
        cards(
            [
                (count(invalid), "invalid frames", "bad" if invalid else "good"),
                (count(kinds.height), "error kinds"),
                (
                    count(ctx.routes.filter(pl.col("error").is_not_null()).height),
                    "routes with a read problem",
                ),
                (count(sum(label_problems.values())), "valid frames with an unusable label"),
            ]
        ),
    ]
    if kinds.height:
        rows = [
            [
                code(r["kind"]),
                count(r["frames"]),
                count(r["routes"]),
                lines(code(e, path=True) for e in r["example"]),
            ]
            for r in kinds.iter_rows(named=True)
        ]
        chart = figure(
            plots.hbar(kinds["kind"].to_list(), kinds["frames"].to_list(), "invalid frames", plots.RED),
            "Invalid frames by error kind.",
        )
        body.append(grid(chart, paragraph(_ERROR_TEXT, "note")))
        body.append(table(["error kind", "frames", "routes", "examples"], rows, [False, True, True, False]))
    else:
        body.append(paragraph("No invalid frames.", "note"))
    if route_errors.height:
        body.append(heading("Routes with a read problem"))
        rows = [[code(r["route"], path=True), r["error"]] for r in route_errors.iter_rows(named=True)]
        body.append(table(["route", "problem"], rows, scroll=True))
    if any(label_problems.values()):
        body.append(heading("Valid frames without a usable speed label"))
        rows = [[name.replace("_", " "), count(n)] for name, n in label_problems.items()]
        body.append(table(["problem", "frames"], rows, [False, True]))
    return Section("problems", "Data problems", "\n".join(body))


_ERROR_TEXT = (
    "Each invalid frame has an error kind (missing_file: no measurements file although other sensors saved "
    "the frame; bad_gzip / bad_json: an unreadable file; bad_fields: a label value missing or out of range) "
    "and an error message with the file it concerns. Invalid frames are never kept by the filter."
)
