"""`write_report`: one self-contained HTML page of a manifest's statistics (inline SVG charts and CSS, a
few lines of inline script to sort tables, no network), optionally comparing it with another manifest
(e.g. raw vs filtered).

The work is aggregation (datacur.report.aggregate / changes / profile / routemap, datacur.metrics)
into small tables, charts drawn from those (plots), and HTML composed with the stdlib (html); sections
live in sections / quality_sections / filter_sections.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import polars as pl
import pyarrow.parquet as pq

from datacur._version import __version__
from datacur.atomic import check_replaceable_file, write_bytes_atomically
from datacur.filters import label_change as label_change_filter
from datacur.manifest import read_manifest, read_metadata, require_columns, require_rows
from datacur.report import aggregate, changes, filter_sections, profile, quality_sections, sections
from datacur.report.context import Context
from datacur.report.html import page
from datacur.report.presets_section import presets_section
from datacur.report.style_section import expert_style_section
from datacur.schema import INFRACTION_KINDS
from datacur.wording import plural

__all__ = ["ReportSummary", "default_output", "write_report"]

#: Columns the report needs in every manifest.
REQUIRED = ("route", "scenario", "town", "frame", "valid", "speed", "target_speed", "brake")

#: Columns read when present (everything the sections use; sensor paths are skipped).
OPTIONAL = (
    *(rule.name for rule in profile.RULES),
    "root",
    "repetition",
    "error",
    "error_kind",
    "checkpoints",
    "route_status",
    "route_score",
    "route_completion",
    "num_infractions",
    *(f"infractions_{kind}" for kind in INFRACTION_KINDS),
    *aggregate.FLAG_COLUMNS,
    "measurements_path",
    "keep_reason",
    "kept",
    "drop_reason",
    "drop_rule",
)

Progress = Callable[[str], None]


@dataclass(frozen=True)
class ReportSummary:
    """What `write_report` wrote: the file, its size, what it covers, how long it took.

    `compared_frames` counts the frames the compared manifest keeps (its `kept = true` rows for a
    --keep-all manifest, else all its rows), as the page's "frames after"; None without a comparison.
    """

    path: Path
    bytes: int
    frames: int
    compared_frames: int | None
    sections: list[str] = field(default_factory=list)
    seconds: float = 0.0
    #: the compared manifest's kept frames that are not in the manifest (0: it is a subset)
    missing_before: int = 0
    compared_path: Path | None = None
    manifest_path: Path | None = None

    @property
    def warning(self) -> str | None:
        """What `datacur report` warns about on stderr: a compared manifest not made from this one."""
        if not self.missing_before or self.compared_frames is None:
            return None
        return (
            f"{self.missing_before:,} of the {self.compared_frames:,} frames {self.compared_path} keeps "
            f"are not in {self.manifest_path}: was it filtered from another manifest (or are the two "
            "swapped)? --compare expects MANIFEST before filtering and OTHER after"
        )

    def format(self) -> str:
        """The line `datacur report` prints when the report is written."""
        compared = f" against {self.compared_frames:,} kept" if self.compared_frames is not None else ""
        return (
            f"wrote {self.path} ({self.bytes / 1e6:.2f} MB): {plural(self.frames, 'frame')}{compared}, "
            f"{plural(len(self.sections), 'section')} ({', '.join(self.sections)}) in {self.seconds:.1f} s"
        )


def default_output(manifest_path: str | os.PathLike[str]) -> Path:
    """`<manifest stem>.report.html` beside the manifest."""
    path = Path(manifest_path)
    return path.with_name(f"{path.stem}.report.html")


def load(path: str | os.PathLike[str]) -> tuple[pl.DataFrame, dict[str, Any]]:
    """The columns of a manifest the report reads, and its metadata; ManifestError if unusable."""
    metadata = read_metadata(path)
    names = pq.read_schema(path).names
    require_columns(names, REQUIRED, f"the report ({path})")
    wanted = [*REQUIRED, *OPTIONAL, *(name for name in names if "bytes" in name)]
    frame = read_manifest(path, columns=[name for name in dict.fromkeys(wanted) if name in names])
    if "error" not in frame.columns:
        frame = frame.with_columns(pl.lit(None, pl.String).alias("error"))
    return frame.with_columns(pl.col("valid").fill_null(False)), metadata


def label_change_parameters(metadata: dict[str, Any] | None) -> dict[str, Any]:
    """The label-change test's parameters of the last filter step in `metadata`'s lineage, else the
    filter's defaults (datacur.filters.label_change.label_test_parameters)."""
    given: dict[str, Any] = {}
    step = changes.filter_step(metadata) or {}
    for entry in (step.get("parameters") or {}).get("filters") or []:
        if isinstance(entry, dict) and entry.get("name") == label_change_filter.FILTER.name:
            given |= {k: v for k, v in (entry.get("params") or {}).items() if v is not None}
    return label_change_filter.label_test_parameters(given)


def _label_changes(frame: pl.DataFrame, parameters: dict[str, Any]) -> tuple[pl.Series | None, str]:
    """The label-change flags of `frame` and a sentence saying where they come from."""
    kind = aggregate.manifest_kind(frame)
    if kind == "filtered":
        return (frame["keep_reason"] == "label_change").fill_null(False), (
            "This manifest holds only kept frames, so the label-change test cannot be re-run on it; "
            "a frame counts as a label change when the filter recorded keep_reason = label_change."
        )
    if any(
        column not in frame.columns
        for column in label_change_filter.label_columns(parameters["brake_as_zero"])
    ):
        return None, "The label-change test needs the checkpoints column."
    mask = label_change_filter.label_change_mask(frame, **parameters)
    return mask, (
        f"A frame is a label change when its effective target speed (0 while braking) changes by more than "
        f"{parameters['speed_threshold']} m/s, or the angle to any of its first {parameters['checkpoints']} path "
        f"checkpoints by more than {parameters['angle_threshold']}°, against the previous frame (the paper's "
        "heuristic, as datacur filter applies it). The paper's recipe keeps every label change that passes "
        f"its other filters, and a random share of the other frames (keep_random, "
        f"{label_change_filter.DEFAULTS['keep_random']:.0%} by default)."
    )


def build_context(
    path: str | os.PathLike[str],
    compare_path: str | os.PathLike[str] | None = None,
    progress: Progress | None = None,
) -> Context:
    """Load the manifest(s) and compute the values several sections share."""
    say = progress or (lambda _message: None)
    say(f"reading {Path(path).name}")
    frame, metadata = load(path)
    other = other_metadata = None
    if compare_path is not None:
        say(f"reading {Path(compare_path).name}")
        other, other_metadata = load(compare_path)
    say("routes")
    routes = aggregate.route_table(frame, metadata)
    say("label-change test")
    parameters = label_change_parameters(other_metadata or metadata)
    label_change, note = _label_changes(frame, parameters)
    kept = changes.kept_in(frame, other) if other is not None else changes.kept_column(frame)
    return Context(
        path=str(path),
        frame=frame,
        metadata=metadata,
        routes=routes,
        label_change=label_change,
        label_change_note=note,
        label_change_parameters=parameters,
        kept=kept,
        other_path=str(compare_path) if compare_path is not None else None,
        other=other,
        other_metadata=other_metadata,
    )


def render_report(
    ctx: Context, progress: Progress | None = None, presets: bool = False
) -> tuple[str, list[str]]:
    """The HTML page of `ctx` and the titles of its sections (with `presets`, the presets section)."""
    say = progress or (lambda _message: None)
    builders = [
        ("overview", sections.overview_section),
        ("routes", sections.routes_section),
        ("driving scores", quality_sections.metrics_section),
        ("scenarios", sections.scenarios_section),
        ("route map", quality_sections.map_section),
        ("speed labels", sections.speed_section),
        ("column profile", quality_sections.profile_section),
        ("label changes", filter_sections.label_change_section),
        ("expert style", expert_style_section),
    ]
    if presets:
        builders.append(("presets", presets_section))
    if ctx.other is not None:
        builders.append(("comparison", filter_sections.compare_section))
    builders.append(("data problems", filter_sections.problems_section))
    built = []
    for name, build in builders:
        say(name)
        built.append(build(ctx))
    name = Path(ctx.path).name
    compared = f" compared with {ctx.other_path}" if ctx.other_path else ""
    stamp = datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC")
    subtitle = f"{ctx.path}{compared} · {ctx.frame.height:,} frames · generated {stamp}"
    footer = (
        f"datacur {__version__} · self-contained page: no network; tables sort with a click (inline script)"
    )
    return page(f"datacur report: {name}", subtitle, built, footer), [s.title for s in built]


#: What the head of every report holds: the generator tag, or the title of reports made before it.
REPORT_MARKS = (b'<meta name="generator" content="datacur">', b"<title>datacur report: ")


def is_report(path: Path) -> bool:
    """Whether `path` is an HTML report `datacur report` wrote (a mark in its first 4 KB)."""
    try:
        with path.open("rb") as file:
            head = file.read(4096)
    except OSError:
        return False
    return head.startswith(b"<!doctype html>") and any(mark in head for mark in REPORT_MARKS)


def write_report(
    manifest_path: str | os.PathLike[str],
    out_path: str | os.PathLike[str],
    compare_path: str | os.PathLike[str] | None = None,
    progress: Progress | None = None,
    presets: bool = False,
) -> ReportSummary:
    """Write the HTML report of `manifest_path` (compared with `compare_path` if given) to `out_path`.

    `progress`, if given, is called with a short name of each step; `presets` adds the presets
    section (the frames each `datacur filter --preset` keeps, per scenario, and their overlap).
    ManifestError when an input is not a usable manifest, OutputError when `out_path` cannot be
    written.
    """
    started = time.perf_counter()
    out = Path(out_path)
    # before the work; the write creates missing folders
    check_replaceable_file(out, "report.html", is_report, "a datacur report")
    ctx = build_context(manifest_path, compare_path, progress)
    require_rows(ctx.frame.height, "report", manifest_path)
    text, titles = render_report(ctx, progress, presets)
    if progress:
        progress(f"writing {out.name}")
    written = write_bytes_atomically(text.encode("utf-8"), out)
    compared = changes.kept_rows(ctx.other) if ctx.other is not None else None
    found = int(ctx.kept.sum()) if compared is not None and ctx.kept is not None else 0
    return ReportSummary(
        path=out,
        bytes=written,
        frames=ctx.frame.height,
        compared_frames=compared,
        sections=titles,
        seconds=time.perf_counter() - started,
        missing_before=max(compared - found, 0) if compared is not None else 0,
        compared_path=Path(compare_path) if compare_path is not None else None,
        manifest_path=Path(manifest_path),
    )
