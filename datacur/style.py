"""Expert style: what the expert reacts to, from how far away, how hard it brakes, and whether its
LiDAR can see the object (docs/style.md).

The input is a manifest's reaction columns (`reaction_kind`, `reaction_object_id`,
`reaction_distance`, `reaction_points`; docs/manifest.md). A **reaction episode** is a run of
consecutive frames of a route (frame indices one apart) reacting to the same object: the same kind
and the same object id (two null ids count as the same). A frame gap, a frame without a reaction
or another object ends it. Everything is computed with polars expressions per route.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import polars as pl

from datacur.errors import ManifestError
from datacur.manifest import read_schema_and_metadata, require_columns, require_rows
from datacur.schema import REACTION_KINDS
from datacur.wording import plural

__all__ = [
    "COLUMNS",
    "GROUPS",
    "QUANTILES",
    "STOP_SPEED",
    "StyleResult",
    "episode_frames",
    "reaction_episodes",
    "style_manifest_file",
    "style_summary",
]

#: Ego speed (m/s) below which the ego counts as stopped. The stopping distance is the distance to
#: the object at the first frame of the episode where the ego comes to a halt: speed < STOP_SPEED,
#: and >= STOP_SPEED at the previous frame index (which may be the frame before the onset).
STOP_SPEED = 0.1
#: The quantiles every distribution is given by.
QUANTILES = (0.1, 0.5, 0.9)
#: Columns the statistics need; `scenario` and `town` are read too when the manifest has them.
COLUMNS = (
    "route",
    "frame",
    "speed",
    "reaction_kind",
    "reaction_object_id",
    "reaction_distance",
    "reaction_points",
)
#: What `--by` may split the kinds by.
GROUPS = ("scenario", "town")
#: Columns of the episode timelines (the report's examples), read when present.
TIMELINE_COLUMNS = ("target_speed", "brake")

_HINT = (
    "the reaction columns come from `datacur index` of a PDM-Lite dataset; re-index the data with "
    "this datacur to add them"
)


def _quantile_names(prefix: str) -> list[str]:
    return [f"{prefix}_p{round(q * 100)}" for q in QUANTILES]


def _quantiles(column: str, prefix: str) -> list[pl.Expr]:
    values = pl.col(column).drop_nulls().drop_nans()
    names = _quantile_names(prefix)
    return [values.quantile(q, "linear").alias(name) for q, name in zip(QUANTILES, names, strict=True)] + [
        values.mean().alias(f"{prefix}_mean")
    ]


def reaction_episodes(frame: pl.DataFrame, fps: float) -> pl.DataFrame:
    """One row per reaction episode of `frame` (manifest rows with COLUMNS), in route and frame order.

    Columns: `episode` (0, 1, ...), route, scenario, town (null when the manifest has none),
    `kind`, `object_id`, `start_frame`, `end_frame`, `frames`, `onset_distance` (the distance at
    the first frame), `onset_speed`, `stop_frame` and `stop_distance` (at the first frame where the
    ego comes to a halt, see STOP_SPEED; null when it does not halt in the episode, e.g. when it
    stands still from before the onset to the end), `peak_deceleration` (m/s^2, the
    largest (v[t-1] - v[t]) * fps over the episode's frames whose previous frame index is in the
    manifest, at least 0), `frames_with_points` (frames whose object has a known LiDAR count),
    `unseen_frames` (of those, frames with 0 points) and `hidden_at_onset` (0 points at the first
    frame; null when unknown).
    """
    marked = _marked(frame, fps)
    return (
        marked.filter(pl.col("reaction_kind").is_not_null())
        .group_by("episode", maintain_order=True)
        .agg(
            pl.col("route").first(),
            pl.col("scenario").first(),
            pl.col("town").first(),
            pl.col("reaction_kind").first().alias("kind"),
            pl.col("reaction_object_id").first().alias("object_id"),
            pl.col("frame").first().alias("start_frame"),
            pl.col("frame").last().alias("end_frame"),
            pl.len().alias("frames"),
            pl.col("reaction_distance").first().alias("onset_distance"),
            pl.col("speed").first().alias("onset_speed"),
            pl.col("frame").filter(pl.col("halts")).first().alias("stop_frame"),
            pl.col("reaction_distance").filter(pl.col("halts")).first().alias("stop_distance"),
            pl.col("deceleration").max().clip(lower_bound=0.0).fill_null(0.0).alias("peak_deceleration"),
            pl.col("reaction_points").is_not_null().sum().alias("frames_with_points"),
            (pl.col("reaction_points") == 0).sum().alias("unseen_frames"),
            (pl.col("reaction_points").first() == 0).alias("hidden_at_onset"),
        )
    )


def _marked(frame: pl.DataFrame, fps: float) -> pl.DataFrame:
    """`frame` sorted by route and frame, with `episode` (null where no reaction), `halts` (the ego
    comes to a halt at this frame) and `deceleration` (null where the previous frame index is absent)."""
    for column in GROUPS:
        if column not in frame.columns:
            frame = frame.with_columns(pl.lit(None, pl.String).alias(column))
    previous = pl.col("frame").shift(1).over("route")
    consecutive = (pl.col("frame") - previous == 1).fill_null(False)
    kind, object_id = pl.col("reaction_kind"), pl.col("reaction_object_id")
    continues = (
        consecutive
        & (kind == kind.shift(1).over("route")).fill_null(False)
        & object_id.eq_missing(object_id.shift(1).over("route"))
    )
    starts = kind.is_not_null() & ~continues
    speed, previous_speed = pl.col("speed"), pl.col("speed").shift(1).over("route")
    halts = consecutive & (speed < STOP_SPEED) & (previous_speed >= STOP_SPEED)
    return frame.sort("route", "frame").with_columns(
        pl.when(kind.is_not_null()).then(starts.cum_sum() - 1).alias("episode"),
        halts.fill_null(False).alias("halts"),
        pl.when(consecutive).then((previous_speed - speed) * fps).alias("deceleration"),
    )


def style_summary(episodes: pl.DataFrame, by: str | None = None) -> pl.DataFrame:
    """Per kind (and per value of `by`, e.g. scenario): episodes, frames, onset / stopping distance
    and peak deceleration quantiles (QUANTILES) and means, episodes that stop, the unseen share
    (reaction frames whose object has 0 LiDAR points, of those with a known count) and the share
    of episodes hidden at onset. Kinds in REACTION_KINDS order (pedestrians first)."""
    keys = ["kind", by] if by else ["kind"]
    summary = episodes.group_by(keys).agg(
        pl.len().alias("episodes"),
        pl.col("frames").sum(),
        *_quantiles("onset_distance", "onset"),
        pl.col("stop_distance").is_not_null().sum().alias("stops"),
        *_quantiles("stop_distance", "stop"),
        *_quantiles("peak_deceleration", "decel"),
        pl.col("frames_with_points").sum(),
        pl.col("unseen_frames").sum(),
        pl.col("hidden_at_onset").sum().alias("hidden_episodes"),
        pl.col("hidden_at_onset").is_not_null().sum().alias("known_onsets"),
    )
    order = {kind: position for position, kind in enumerate(REACTION_KINDS)}
    rank = pl.col("kind").replace_strict(order, default=len(order), return_dtype=pl.Int64)
    return (
        summary.with_columns(
            _share("unseen_frames", "frames_with_points").alias("unseen_share"),
            _share("hidden_episodes", "known_onsets").alias("hidden_at_onset_share"),
        )
        .sort([rank, *keys], nulls_last=True)
        .drop("known_onsets")
    )


def _share(part: str, whole: str) -> pl.Expr:
    return pl.when(pl.col(whole) > 0).then(pl.col(part) / pl.col(whole))


def episode_frames(frame: pl.DataFrame, episode: dict[str, Any], before: int = 8) -> pl.DataFrame:
    """The rows of `episode`'s route from `before` frames before its start to its end, with
    `distance` and `points` (the reaction distance and LiDAR points on the episode's own frames,
    else null), for a timeline."""
    start, end = episode["start_frame"], episode["end_frame"]
    same = (pl.col("reaction_kind") == episode["kind"]) & pl.col("reaction_object_id").eq_missing(
        episode["object_id"]
    )
    own = same & (pl.col("frame") >= start)
    extra = [column for column in TIMELINE_COLUMNS if column in frame.columns]
    return (
        frame.filter((pl.col("route") == episode["route"]) & pl.col("frame").is_between(start - before, end))
        .sort("frame")
        .select(
            "frame",
            "speed",
            *extra,
            pl.when(own).then(pl.col("reaction_distance")).alias("distance"),
            pl.when(own).then(pl.col("reaction_points")).alias("points"),
        )
    )


@dataclass(frozen=True)
class StyleResult:
    """What `style_manifest_file` found: the per-kind (and per-group) summary and the episodes."""

    path: Path
    by: str | None
    fps: float
    frames: int
    reaction_frames: int
    summary: pl.DataFrame
    episodes: pl.DataFrame
    #: runs of frame numbers missing inside the routes: episodes are cut there
    gaps: int = 0
    #: whether a `datacur filter` step of the manifest's lineage dropped rows
    filtered: bool = False

    @property
    def warning(self) -> str | None:
        """What `datacur style` warns about on stderr: a filtered manifest with gaps, else None."""
        if not (self.filtered and self.gaps):
            return None
        return (
            f"{self.path} is a filtered manifest, with {plural(self.gaps, 'gap')} in its routes' frames: "
            "episodes are cut at each gap and a stop across one is missed; run style on the manifest "
            "`datacur index` wrote"
        )

    def to_dict(self) -> dict[str, Any]:
        """The JSON document of `datacur style --json` (docs/commands/style.md)."""
        rows = []
        for row in self.summary.iter_rows(named=True):
            entry: dict[str, Any] = {"kind": row["kind"]}
            if self.by:
                entry[self.by] = row[self.by]
            entry |= {
                "episodes": row["episodes"],
                "frames": row["frames"],
                "onset_distance": _distribution(row, "onset"),
                "stops": row["stops"],
                "stop_distance": _distribution(row, "stop"),
                "peak_deceleration": _distribution(row, "decel"),
                "frames_with_points": row["frames_with_points"],
                "unseen_frames": row["unseen_frames"],
                "unseen_share": _finite(row["unseen_share"]),
                "hidden_at_onset_share": _finite(row["hidden_at_onset_share"]),
            }
            rows.append(entry)
        return {
            "manifest": str(self.path),
            "fps": self.fps,
            "stop_speed": STOP_SPEED,
            "quantiles": list(QUANTILES),
            "by": self.by,
            "frames": self.frames,
            "reaction_frames": self.reaction_frames,
            "episodes": self.episodes.height,
            "gaps": self.gaps,
            "kinds": rows,
        }

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2, allow_nan=False)

    def format(self) -> str:
        """A text table: one line per kind (and group), the distributions as p10 / p50 / p90."""
        share = self.reaction_frames / self.frames if self.frames else 0.0
        lines = [
            f"expert style of {self.path}: {plural(self.frames, 'frame')}, {self.reaction_frames:,} reacting "
            f"({share:.1%}), {plural(self.episodes.height, 'episode')}",
            f"distances in m and deceleration in m/s^2 as p10 / p50 / p90; stop = the ego halts (speed "
            f"drops below {STOP_SPEED} m/s); deceleration from speed at {self.fps:g} Hz; unseen = reaction frames "
            "whose object has 0 LiDAR points",
        ]
        headers = ["kind", *([self.by] if self.by else []), "episodes", "frames", "onset distance"]
        headers += ["stops", "stopping distance", "peak deceleration", "unseen", "hidden at onset"]
        table = [headers]
        for row in self.summary.iter_rows(named=True):
            table.append(
                [
                    str(row["kind"]),
                    *([str(row[self.by] or "(none)")] if self.by else []),
                    f"{row['episodes']:,}",
                    f"{row['frames']:,}",
                    _triple(row, "onset"),
                    f"{row['stops']:,}",
                    _triple(row, "stop"),
                    _triple(row, "decel"),
                    _percent(row["unseen_share"]),
                    _percent(row["hidden_at_onset_share"]),
                ]
            )
        if len(table) == 1:
            return "\n".join([*lines, "no reaction episodes: no frame has a reaction_kind"])
        return "\n".join([*lines, *_aligned(table, numeric_from=1 + bool(self.by))])


def _distribution(row: dict[str, Any], prefix: str) -> dict[str, float | None]:
    names = [*_quantile_names(prefix), f"{prefix}_mean"]
    return {name.removeprefix(f"{prefix}_"): _finite(row[name]) for name in names}


def _finite(value: float | None) -> float | None:
    return None if value is None or not math.isfinite(value) else round(float(value), 4)


def _triple(row: dict[str, Any], prefix: str) -> str:
    values = [row[name] for name in _quantile_names(prefix)]
    return " / ".join("–" if v is None else f"{v:.1f}" for v in values)


def _percent(value: float | None) -> str:
    return "–" if value is None else f"{value:.1%}"


def _aligned(table: Sequence[Sequence[str]], numeric_from: int) -> list[str]:
    widths = [max(len(row[i]) for row in table) for i in range(len(table[0]))]
    return [
        "  ".join(
            cell.rjust(width) if i >= numeric_from else cell.ljust(width)
            for i, (cell, width) in enumerate(zip(row, widths, strict=True))
        ).rstrip()
        for row in table
    ]


def manifest_fps(metadata: dict[str, Any], path: str | os.PathLike[str]) -> float:
    """The frame rate in a manifest's metadata; ManifestError when it is absent or not positive."""
    fps = metadata.get("fps")
    if isinstance(fps, bool) or not isinstance(fps, int | float) or not math.isfinite(fps) or fps <= 0:
        raise ManifestError(
            f"{path}: the metadata has no usable frame rate (fps = {fps!r}); the deceleration needs it"
        )
    return float(fps)


def read_reactions(path: str | os.PathLike[str], extra: Sequence[str] = ()) -> tuple[pl.DataFrame, float]:
    """The columns of a manifest the style statistics read (COLUMNS, plus `scenario`, `town` and
    `extra` when present) and its frame rate; ManifestError when a needed column is missing."""
    frame, fps, _ = _read_reactions(path, extra)
    return frame, fps


def _read_reactions(
    path: str | os.PathLike[str], extra: Sequence[str] = ()
) -> tuple[pl.DataFrame, float, dict[str, Any]]:
    """read_reactions, and the manifest's metadata (from the same read of its footer)."""
    schema, metadata = read_schema_and_metadata(path)
    names = schema.names
    fmt = metadata.get("format")
    hint = _HINT if fmt in (None, "pdm-lite") else f"only PDM-Lite manifests have them (this one is {fmt})"
    require_columns(names, COLUMNS, f"the style statistics ({path})", hint)
    wanted = [*COLUMNS, *GROUPS, "valid", *extra]
    frame = pl.read_parquet(Path(path), columns=[name for name in dict.fromkeys(wanted) if name in names])
    return frame, manifest_fps(metadata, path), metadata


def style_manifest_file(path: str | os.PathLike[str], by: str | None = None) -> StyleResult:
    """The expert-style statistics of the manifest at `path`, per kind and, with `by` (one of
    GROUPS), per scenario or town. ManifestError when the manifest lacks the reaction columns or
    rows; ValueError for an unknown `by`."""
    if by is not None and by not in GROUPS:
        raise ValueError(f"by must be one of {', '.join(GROUPS)}, got {by!r}")
    frame, fps, metadata = _read_reactions(path)
    require_rows(frame.height, "describe", path)
    episodes = reaction_episodes(frame, fps)
    valid = int(frame["valid"].fill_null(False).sum()) if "valid" in frame.columns else frame.height
    gaps = frame.select((pl.col("frame").sort().diff().over("route") > 1).sum()).item()
    return StyleResult(
        path=Path(path),
        by=by,
        fps=fps,
        frames=valid,
        reaction_frames=int(frame["reaction_kind"].is_not_null().sum()),
        summary=style_summary(episodes, by),
        episodes=episodes,
        gaps=int(gaps),
        filtered=_dropped_rows(metadata),
    )


def _dropped_rows(metadata: dict[str, Any]) -> bool:
    """Whether a `datacur filter` step of the lineage dropped rows (not a --keep-all one)."""
    steps = metadata.get("lineage") or []
    return any(
        step.get("command") == "filter" and not (step.get("parameters") or {}).get("keep_all")
        for step in steps
    )
