"""The report's "Expert style" section: what the expert reacts to, from how far, and whether its
LiDAR sees it (datacur.style computes the episodes; docs/style.md defines them)."""

from __future__ import annotations

from typing import Any

import numpy as np
import polars as pl
import pyarrow.parquet as pq
from matplotlib.colors import to_rgb

from datacur.errors import ManifestError
from datacur.report import aggregate, plots
from datacur.report.context import Context
from datacur.report.html import Section, cards, count, figure, heading, paragraph, share, table
from datacur.schema import REACTION_KINDS
from datacur.style import (
    COLUMNS,
    STOP_SPEED,
    TIMELINE_COLUMNS,
    episode_frames,
    reaction_episodes,
    read_reactions,
    style_summary,
)

TITLE = "Expert style"
#: Example episodes drawn as timelines.
EXAMPLES = 2


def expert_style_section(ctx: Context) -> Section:
    """Onset and stopping distances per kind, the unseen-reaction share per scenario, two episodes."""
    missing = [name for name in COLUMNS if name not in pq.read_schema(ctx.path).names]
    if missing:
        return _note(
            f"Not available: the manifest lacks {', '.join(missing)}. The reaction columns come from "
            "`datacur index` of a PDM-Lite dataset (docs/manifest.md); re-index the data to add them."
        )
    try:
        frame, fps = read_reactions(ctx.path, TIMELINE_COLUMNS)
    except ManifestError as error:
        return _note(f"Not available: {error}")
    episodes = reaction_episodes(frame, fps)
    if episodes.is_empty():
        return _note("No frame of this manifest has a reaction_kind: the expert reacts to nothing here.")
    summary = style_summary(episodes)
    body = [
        paragraph(
            "A reaction episode is a run of consecutive frames in which the expert slows down or stops for "
            "the same object (reaction_kind, reaction_object_id). Onset distance: the distance to the "
            f"object at its first frame; stopping distance: at the frame where the ego halts (speed below "
            f"{STOP_SPEED} m/s); peak deceleration from the speed at {fps:g} Hz. Unseen: reaction frames "
            "whose object has no LiDAR points in the frame's boxes. A pedestrian the expert brakes for "
            "while it is still hidden teaches a model to brake for nothing it can see."
        )
    ]
    if aggregate.manifest_kind(ctx.frame) == "filtered":
        body.append(
            paragraph(
                "This manifest holds only the kept frames: a dropped frame splits an episode in two. "
                "Run the report on the index (or a --keep-all manifest) for whole episodes.",
                "note",
            )
        )
    body += [_cards(episodes), *_distributions(summary), *_unseen(episodes), *_examples(frame, episodes, fps)]
    return Section("expert-style", TITLE, "\n".join(body))


def _note(text: str) -> Section:
    return Section("expert-style", TITLE, paragraph(text, "note"))


def _cards(episodes: pl.DataFrame) -> str:
    walkers = episodes.filter(pl.col("kind") == "walker")
    known = walkers.filter(pl.col("hidden_at_onset").is_not_null())
    with_points = int(episodes["frames_with_points"].sum())
    unseen = int(episodes["unseen_frames"].sum()) / with_points if with_points else None
    return cards(
        [
            (count(episodes.height), "reaction episodes"),
            (count(walkers.height), "pedestrian episodes"),
            (
                share(int(known["hidden_at_onset"].sum()) / known.height if known.height else None),
                "of pedestrian episodes start while the LiDAR does not see the pedestrian",
                "warn" if known.height and known["hidden_at_onset"].any() else "",
            ),
            (share(unseen), "of reaction frames react to an object with no LiDAR points"),
        ]
    )


def _distributions(summary: pl.DataFrame) -> list[str]:
    kinds = summary["kind"].to_list()
    rows = [
        [
            row["kind"],
            count(row["episodes"]),
            _triple(row, "onset"),
            count(row["stops"]),
            _triple(row, "stop"),
            _triple(row, "decel"),
            share(row["unseen_share"]),
            share(row["hidden_at_onset_share"]),
        ]
        for row in summary.iter_rows(named=True)
    ]
    chart = distance_ranges(
        kinds,
        [[row[f"onset_p{p}"] for p in (10, 50, 90)] for row in summary.iter_rows(named=True)],
        [[row[f"stop_p{p}"] for p in (10, 50, 90)] for row in summary.iter_rows(named=True)],
    )
    return [
        heading("Onset and stopping distances per object kind"),
        figure(
            chart,
            "Distance to the object at the onset of each episode and where the ego halts: p10 – p90 as a "
            "bar, the median as a dot (pedestrians first).",
        ),
        table(
            [
                "kind",
                "episodes",
                "onset (m)",
                "halts",
                "stopping (m)",
                "peak decel. (m/s²)",
                "unseen frames",
                "hidden at onset",
            ],
            rows,
            numeric=[False, True, True, True, True, True, True, True],
            scroll=True,
        ),
        paragraph("Distances and decelerations as p10 / p50 / p90.", "note"),
    ]


def _triple(row: dict[str, Any], prefix: str) -> str:
    values = [row[f"{prefix}_p{p}"] for p in (10, 50, 90)]
    return " / ".join("–" if v is None else f"{v:.1f}" for v in values)


def _unseen(episodes: pl.DataFrame) -> list[str]:
    per_scenario = (
        episodes.group_by(pl.col("scenario").fill_null("(none)"))
        .agg(pl.col("unseen_frames").sum(), pl.col("frames_with_points").sum())
        .filter(pl.col("frames_with_points") > 0)
        .with_columns((pl.col("unseen_frames") / pl.col("frames_with_points")).alias("share"))
        .sort(["share", "scenario"], descending=[True, False])
    )
    parts = [heading("Unseen reactions per scenario")]
    if per_scenario.is_empty():
        return [*parts, paragraph("No reaction object has a LiDAR count in the boxes.", "note")]
    some = per_scenario.filter(pl.col("unseen_frames") > 0)
    if some.height:
        notes = [
            f"{u:,} of {n:,}" for u, n in zip(some["unseen_frames"], some["frames_with_points"], strict=True)
        ]
        chart = plots.hbar(
            some["scenario"].to_list(),
            some["share"].to_list(),
            "share of reaction frames whose object has no LiDAR points",
            percent=True,
            width=plots.FULL,
            notes=notes,
        )
        parts.append(
            figure(
                chart,
                f"The {some.height} of {per_scenario.height} scenarios where the expert reacts to an object with "
                "no LiDAR points (of the reaction frames whose object has a LiDAR count; traffic lights and "
                "stop signs have none). The table lists every scenario.",
            )
        )
    rows = [
        [row["scenario"], count(row["unseen_frames"]), count(row["frames_with_points"]), share(row["share"])]
        for row in per_scenario.iter_rows(named=True)
    ]
    parts.append(
        table(
            ["scenario", "unseen reaction frames", "reaction frames with a LiDAR count", "unseen share"],
            rows,
            numeric=[False, True, True, True],
        )
    )
    return parts


def pick_examples(episodes: pl.DataFrame, n: int = EXAMPLES) -> list[dict[str, Any]]:
    """Episodes worth drawing: ones where the ego halts, pedestrians first, one hidden at onset
    before visible ones, longer first; each pick differs in (kind, hidden at onset) when it can."""
    order = {kind: position for position, kind in enumerate(REACTION_KINDS)}
    ranked = (
        episodes.filter(pl.col("stop_distance").is_not_null())
        .with_columns(
            pl.col("kind").replace_strict(order, default=len(order), return_dtype=pl.Int64).alias("_rank")
        )
        .sort(["_rank", "hidden_at_onset", "frames"], descending=[False, True, True], nulls_last=True)
        .to_dicts()
    )
    picked: list[dict[str, Any]] = []
    for candidate in ranked:
        if len(picked) == n:
            break
        if all(
            (p["kind"], p["hidden_at_onset"]) != (candidate["kind"], candidate["hidden_at_onset"])
            for p in picked
        ):
            picked.append(candidate)
    picked += [c for c in ranked if c not in picked][: n - len(picked)]
    return picked


def _examples(frame: pl.DataFrame, episodes: pl.DataFrame, fps: float) -> list[str]:
    picked = pick_examples(episodes)
    if not picked:
        return []
    parts = [heading("Example episodes")]
    for episode in picked:
        rows = episode_frames(frame, episode)
        hidden = " (hidden at onset)" if episode["hidden_at_onset"] else ""
        title = (
            f"{episode['kind']} {episode['object_id'] if episode['object_id'] is not None else ''}{hidden} · "
            f"{episode['route']} · frames {episode['start_frame']}–{episode['end_frame']}"
        )
        parts.append(
            figure(
                episode_timeline(rows, title, fps),
                "Distance to the object (shaded where it has no LiDAR points), ego speed and target speed, "
                "and the brake flag, from a few frames before the onset to the end of the episode.",
            )
        )
    return parts


# --- charts (the palette, axis style and figure helpers of datacur.report.plots) --------------------


def distance_ranges(
    kinds: list[str], onset: list[list[float | None]], stop: list[list[float | None]]
) -> bytes:
    """Per kind (first on top), the p10 – p90 range and median of onset and stopping distances."""
    figure_, ax = plots._figure(plots.HALF * 1.6, 0.9 + 0.5 * max(len(kinds), 1))
    positions = np.arange(len(kinds), dtype=float)
    for offset, values, color, label in (
        (-0.14, onset, plots.BLUE, "onset"),
        (0.14, stop, plots.ORANGE, "stopping"),
    ):
        for y, (low, mid, high) in zip(positions + offset, values, strict=True):
            if low is None or mid is None or high is None:
                continue
            ax.plot([low, high], [y, y], color=color, linewidth=5, solid_capstyle="butt", alpha=0.55)
            ax.plot([mid], [y], "o", color=color, markersize=5)
        ax.plot(
            [], [], color=color, linewidth=5, alpha=0.55, label=f"{label} distance p10 – p90 (dot: median)"
        )
    ax.set_yticks(positions, kinds)
    ax.invert_yaxis()
    ax.set_xlabel("distance to the object (m)")
    ax.set_xlim(left=0)
    ax.grid(axis="x", color=plots.LIGHT, linewidth=0.8)
    ax.legend(frameon=False, fontsize=8, loc="lower right", bbox_to_anchor=(1.0, 1.0), ncol=2)
    return plots.render(figure_)


def episode_timeline(rows: pl.DataFrame, title: str, fps: float = 4.0) -> bytes:
    """Distance to the object, speed and target speed, and brake over the frames of one episode."""
    figure_, axes = plots._figure_rows(plots.FULL, 3.6, [3, 3, 0.6])
    frames = rows["frame"].to_numpy()
    distance = rows["distance"].cast(pl.Float64).to_numpy()
    axes[0].plot(frames, distance, color=plots.INK, linewidth=1.3)
    unseen = (rows["points"] == 0).fill_null(False).to_numpy()
    edges = np.flatnonzero(np.diff(np.concatenate([[0], unseen.astype(np.int8), [0]])))
    for first, stop in zip(edges[::2], edges[1::2], strict=True):  # one span per run of unseen frames
        axes[0].axvspan(
            frames[first] - 0.5, frames[stop - 1] + 0.5, color=plots.AMBER, alpha=0.3, linewidth=0
        )
    axes[0].set_ylabel("distance to\nobject (m)")
    axes[0].set_title(title, fontsize=9.5, color=plots.INK, loc="left")
    axes[1].plot(frames, rows["speed"].to_numpy(), color=plots.BLUE, linewidth=1.3, label="speed")
    if "target_speed" in rows.columns:
        target = rows["target_speed"].cast(pl.Float64).to_numpy()
        axes[1].step(frames, target, where="post", color=plots.ORANGE, linewidth=1.1, label="target speed")
    axes[1].set_ylabel("m/s")
    axes[1].legend(frameon=False, fontsize=8, loc="upper right")
    for ax in axes[:2]:
        ax.grid(axis="y", color=plots.LIGHT, linewidth=0.8)
    brake = (
        rows["brake"].fill_null(False).to_numpy() if "brake" in rows.columns else np.zeros(len(frames), bool)
    )
    colors = np.where(brake[:, None], np.array(to_rgb(plots.RED)), np.array(to_rgb(plots.LIGHT)))
    span = (frames.min() - 0.5, frames.max() + 0.5) if frames.size else (0.0, 1.0)
    axes[2].imshow(colors[np.newaxis], aspect="auto", extent=(*span, 0, 1), interpolation="nearest")
    axes[2].set_yticks([0.5], ["brake"])
    axes[2].set_xlabel(f"frame ({fps:g} Hz)")
    axes[2].spines["left"].set_visible(False)
    return plots.render(figure_)
