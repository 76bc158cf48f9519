"""Leakage-safe train / val splits of a manifest, and the overlap of two manifests.

A split assigns whole groups (routes, towns or scenarios) to `train` or `val`, so consecutive,
near-identical frames of one route never end up on both sides. The assignment is computed per route
(a route's group is the value of the group column on its rows), so no route is in two splits by
construction. `--val-fraction` ranks the groups by a seeded hash of their name and puts the first
floor(F x groups + 1/2) in val: deterministic, independent of row order and machine (docs/commands/split.md).
"""

from __future__ import annotations

import hashlib
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from datacur.errors import DatacurError, ManifestError
from datacur.wording import plural

if TYPE_CHECKING:
    import polars as pl

#: What a split can group by: the column whose values are kept together.
GROUPS = ("route", "town", "scenario")
SPLIT_COLUMN = "split"
#: How a null group value (no town or scenario parsed) is named.
NO_GROUP = "(none)"


class UnknownGroupError(DatacurError):
    """A `--val` name that is not a group of the manifest; `known` lists the groups there are."""

    def __init__(self, by: str, unknown: list[str], known: list[str]):
        self.by, self.unknown, self.known = by, unknown, known
        shown = ", ".join(known[:30]) + (f", ... ({len(known)} in all)" if len(known) > 30 else "")
        super().__init__(f"no {by} named {', '.join(unknown)} in the manifest; known: {shown}")


def group_hash(name: str, seed: int) -> int:
    """The 64-bit rank key of a group: blake2b of (seed, name), the same on every machine."""
    digest = hashlib.blake2b(f"{seed}\0{name}".encode(), digest_size=8).digest()
    return int.from_bytes(digest, "little")


def val_groups_by_fraction(groups: list[str], fraction: float, seed: int) -> list[str]:
    """The groups in val: the floor(fraction x len(groups) + 1/2) with the smallest hash, at least one when
    fraction > 0 and at most all but one when fraction < 1 (so both splits have data when they can)."""
    if not 0.0 <= fraction <= 1.0:
        raise ValueError(f"val fraction must be in [0, 1], got {fraction}")
    count = math.floor(fraction * len(groups) + 0.5)  # the nearest count, halves up
    if fraction > 0 and len(groups) > 1:
        count = max(count, 1)
    if fraction < 1 and len(groups) > 1:
        count = min(count, len(groups) - 1)
    ranked = sorted(groups, key=lambda name: (group_hash(name, seed), name))
    return sorted(ranked[:count])


def route_groups(frame: pl.DataFrame | pl.LazyFrame, by: str) -> pl.DataFrame:
    """One row per route: `route` and its `group` (the first value of column `by` on its rows)."""
    import polars as pl

    lazy = frame.lazy()
    if by == "route":
        return lazy.select(pl.col("route").unique()).with_columns(group=pl.col("route")).collect()
    return (
        lazy.group_by("route")
        .agg(group=pl.col(by).cast(pl.String).drop_nulls().first())
        .with_columns(pl.col("group").fill_null(NO_GROUP))
        .collect()
    )


def assign_splits(
    frame: pl.DataFrame,
    by: str,
    val: list[str] | None = None,
    val_fraction: float | None = None,
    seed: int = 0,
) -> tuple[pl.DataFrame, list[str]]:
    """(`frame` with a `split` column of `train` / `val`, the val groups). Give `val` (names of the
    groups in val; UnknownGroupError for a name the manifest lacks) or `val_fraction`."""
    import polars as pl

    from datacur.manifest import require_columns

    if by not in GROUPS:
        raise ValueError(f"by must be one of {', '.join(GROUPS)}, got {by!r}")
    if (val is None) == (val_fraction is None):
        raise ValueError("give exactly one of val (group names) and val_fraction")
    require_columns(frame.columns, ["route", by], f"a split by {by}")
    routes = route_groups(frame, by)
    groups = sorted(routes["group"].unique().to_list())
    if val is not None:
        unknown = sorted(set(val) - set(groups))
        if unknown:
            raise UnknownGroupError(by, unknown, groups)
        chosen = sorted(set(val))
    else:
        assert val_fraction is not None  # exactly one of the two is given (checked above)
        chosen = val_groups_by_fraction(groups, val_fraction, seed)
    splits = routes.select(
        "route",
        pl.when(pl.col("group").is_in(chosen))
        .then(pl.lit("val"))
        .otherwise(pl.lit("train"))
        .alias(SPLIT_COLUMN),
    )
    base = frame.drop(SPLIT_COLUMN) if SPLIT_COLUMN in frame.columns else frame
    # a left join keeps the row order; every route has exactly one split
    return base.join(splits, on="route", how="left", maintain_order="left"), chosen


@dataclass(frozen=True)
class SplitResult:
    """What `datacur split` did: the counts per split and the file written."""

    output: Path
    by: str
    val_groups: tuple[str, ...]
    groups: dict[str, int]
    routes: dict[str, int]
    rows: dict[str, int]

    @property
    def warning(self) -> str | None:
        """What `datacur split` warns about on stderr: a split without rows."""
        empty = [name for name in ("train", "val") if not self.rows[name]]
        if not empty or sum(self.rows.values()) == 0:
            return None
        return (
            f"the {empty[0]} split is empty: every row went to {'val' if empty[0] == 'train' else 'train'} "
            f"(whole {self.by}s are assigned; check --val / --val-fraction)"
        )

    def format(self) -> str:
        by_route = self.by == "route"  # its groups are the routes: one column of them, not two
        groups = "" if by_route else f" {self.by + 's':>10}"
        lines = [f"{'split':<6}{groups} {'routes':>8} {'rows':>12} {'share':>7}"]
        total = sum(self.rows.values()) or 1
        for name in ("train", "val"):
            groups = "" if by_route else f" {self.groups[name]:>10,}"
            lines.append(
                f"{name:<6}{groups} {self.routes[name]:>8,} {self.rows[name]:>12,} "
                f"{self.rows[name] / total:>7.1%}"
            )
        shown = ", ".join(self.val_groups[:10]) + (" ..." if len(self.val_groups) > 10 else "")
        lines.append(f"val {self.by}s: {shown or '(none)'}")
        lines.append(f"wrote {self.output}")
        return "\n".join(lines)


def default_split_output(manifest: Path) -> Path:
    """`<manifest stem>.split.parquet` beside the manifest."""
    return manifest.with_name(f"{manifest.stem}.split.parquet")


def split_manifest_file(
    manifest: str | os.PathLike[str],
    output: str | os.PathLike[str] | None = None,
    by: str = "route",
    val: list[str] | None = None,
    val_fraction: float | None = None,
    seed: int = 0,
) -> SplitResult:
    """Write `manifest` with a `split` column (atomically, with a `split` lineage step) to `output`
    [default: `<stem>.split.parquet` beside it]."""
    import polars as pl

    from datacur.manifest import (
        check_replaceable,
        lineage_step,
        read_manifest,
        read_metadata,
        require_rows,
        with_lineage,
        write_manifest,
    )

    manifest = Path(manifest)
    output = Path(output) if output is not None else default_split_output(manifest)
    check_replaceable(output)
    metadata = read_metadata(manifest)
    frame = read_manifest(manifest)
    require_rows(frame.height, "split", manifest)
    split, chosen = assign_splits(frame, by, val, val_fraction, seed)
    parameters = {"by": by, "val": val, "val_fraction": val_fraction, "seed": seed}
    step = lineage_step("split", parameters, frame.height, split.height, val_groups=chosen)
    write_manifest(split, output, with_lineage(metadata, step))
    counts = split.group_by(SPLIT_COLUMN).agg(rows=pl.len(), routes=pl.col("route").n_unique())
    per = {row[SPLIT_COLUMN]: row for row in counts.iter_rows(named=True)}
    groups = route_groups(frame, by)["group"].n_unique()
    return SplitResult(
        output=output,
        by=by,
        val_groups=tuple(chosen),
        groups={"train": groups - len(chosen), "val": len(chosen)},
        routes={name: per.get(name, {}).get("routes", 0) for name in ("train", "val")},
        rows={name: per.get(name, {}).get("rows", 0) for name in ("train", "val")},
    )


# --- overlap ------------------------------------------------------------------------------------


@dataclass(frozen=True)
class OverlapResult:
    """Routes and frames present in both manifests (a `--keep-all` manifest counts its kept rows)."""

    a: Path
    b: Path
    routes: tuple[int, int]
    frames: tuple[int, int]
    shared_routes: tuple[str, ...]
    shared_frames: int

    @property
    def overlaps(self) -> bool:
        return bool(self.shared_routes)

    def format(self, limit: int = 20) -> str:
        lines = [
            f"{self.a}: {plural(self.routes[0], 'route')}, {plural(self.frames[0], 'frame')}",
            f"{self.b}: {plural(self.routes[1], 'route')}, {plural(self.frames[1], 'frame')}",
        ]
        if not self.overlaps:
            lines.append("no overlap: no route is in both manifests")
            return "\n".join(lines)
        lines.append(
            f"overlap: {plural(len(self.shared_routes), 'route')} and {plural(self.shared_frames, 'frame')} in both"
        )
        lines += [f"  {route}" for route in self.shared_routes[:limit]]
        if len(self.shared_routes) > limit:
            lines.append(f"  ... and {plural(len(self.shared_routes) - limit, 'more route')}")
        return "\n".join(lines)


def _present(manifest: Path) -> pl.DataFrame:
    """The (route, frame) pairs of a manifest's rows; only kept rows when it has a `kept` column."""
    import polars as pl

    from datacur.manifest import scan_manifest

    lazy = scan_manifest(manifest)
    names = lazy.collect_schema().names()
    if "route" not in names or "frame" not in names:
        raise ManifestError(f"{manifest}: an overlap needs the route and frame columns")
    if "kept" in names:
        lazy = lazy.filter(pl.col("kept"))
    return lazy.select("route", "frame").unique().collect()


def overlap_manifests(a: str | os.PathLike[str], b: str | os.PathLike[str]) -> OverlapResult:
    """The routes (by relative route path) and frames (route, frame) present in both manifests."""
    a, b = Path(a), Path(b)
    left, right = _present(a), _present(b)
    routes = left.select("route").unique().join(right.select("route").unique(), on="route")
    frames = left.join(right, on=["route", "frame"]).height
    return OverlapResult(
        a=a,
        b=b,
        routes=(left["route"].n_unique(), right["route"].n_unique()),
        frames=(left.height, right.height),
        shared_routes=tuple(sorted(routes["route"].to_list())),
        shared_frames=frames,
    )
