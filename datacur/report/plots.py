"""The report's charts, drawn with matplotlib's object API (Figure, no pyplot state) into SVG bytes.

Each function takes small aggregated tables or arrays (see `aggregate`) and returns the SVG of one
figure. One palette and one axis style keep the page consistent.
"""

from __future__ import annotations

import io
import re
import warnings
from collections.abc import Sequence
from typing import cast

import numpy as np
import numpy.typing as npt
import polars as pl
from matplotlib import colormaps, rc_context
from matplotlib.axes import Axes
from matplotlib.colors import ListedColormap, LogNorm, to_rgb
from matplotlib.figure import Figure
from matplotlib.patches import Patch
from matplotlib.ticker import (
    FixedLocator,
    FuncFormatter,
    MaxNLocator,
    NullFormatter,
    NullLocator,
    PercentFormatter,
)

from datacur.report import routemap
from datacur.report.routemap import TownPaths

BLUE = "#3467a6"
ORANGE = "#e0863a"
GREEN = "#3d9a5b"
RED = "#c4473d"
GREY = "#9aa3ad"
LIGHT = "#dfe3e8"
AMBER = "#d6a534"
INK = "#27313d"

STATUS_COLORS = {"Perfect": GREEN, "Completed": BLUE, "Failed": RED, "no results": GREY, "other": AMBER}

#: Width in inches of a full-width and a half-width figure (the page is ~1100 px wide).
FULL = 10.8
HALF = 5.3

#: An RGB colour, each channel in [0, 1].
RGB = tuple[float, float, float]


def _figure(width: float, height: float) -> tuple[Figure, Axes]:
    figure = Figure(figsize=(width, height), layout="constrained")
    ax = figure.subplots()
    _style(ax)
    return figure, ax


def _figure_rows(width: float, height: float, height_ratios: list[float]) -> tuple[Figure, list[Axes]]:
    """A figure of stacked axes sharing x, one per height ratio (top first)."""
    figure = Figure(figsize=(width, height), layout="constrained")
    grid = figure.subplots(
        len(height_ratios), sharex=True, squeeze=False, gridspec_kw={"height_ratios": height_ratios}
    )
    axes: list[Axes] = list(grid[:, 0])
    for ax in axes:
        _style(ax)
    return figure, axes


def _style(ax: Axes) -> None:
    for side in ("top", "right"):
        ax.spines[side].set_visible(False)
    for side in ("left", "bottom"):
        ax.spines[side].set_color(GREY)
    ax.tick_params(colors=INK, labelsize=8.5, length=3, color=GREY)
    ax.xaxis.label.set_color(INK)
    ax.yaxis.label.set_color(INK)
    ax.xaxis.label.set_fontsize(9)
    ax.yaxis.label.set_fontsize(9)
    ax.set_axisbelow(True)


def render(figure: Figure) -> bytes:
    """The figure as standalone SVG bytes, the same for the same figure: no date, and the element
    ids (clip paths, glyphs) hashed with a fixed salt instead of matplotlib's random one per run."""
    buffer = io.BytesIO()
    with rc_context({"svg.hashsalt": "datacur"}), warnings.catch_warnings():
        # a route or town name in a script the bundled font lacks (CJK): drawn as boxes in the plot
        # (the page's tables show it in the browser's fonts), not a warning per glyph on stderr
        warnings.filterwarnings("ignore", message=r"Glyph \d+ .* missing from font", category=UserWarning)
        figure.savefig(buffer, format="svg", metadata={"Date": None}, facecolor="white")
    return buffer.getvalue()


def _thousands(value: float, _position: int | None = None) -> str:
    if abs(value) >= 1e6:
        return f"{value / 1e6:.1f}M".replace(".0M", "M")
    if abs(value) >= 1e4:
        return f"{value / 1e3:.0f}k"
    return f"{value:,.0f}" if float(value).is_integer() else f"{value:,.4g}"


#: A white box under bar labels, so a reference line does not cross them.
_LABEL_BOX = {"boxstyle": "square,pad=0.05", "facecolor": "white", "edgecolor": "none", "alpha": 0.85}


def hbar(
    labels: Sequence[str],
    values: Sequence[float],
    xlabel: str,
    colors: Sequence[str] | str = BLUE,
    percent: bool = False,
    reference: float | None = None,
    reference_label: str | None = None,
    width: float = HALF,
    notes: Sequence[str | None] | None = None,
    value_format: str | None = None,
) -> bytes:
    """Horizontal bars, first label on top, each bar labelled with its value (and its note, if any);
    `value_format` (e.g. ".3f") labels non-integer values such as rates."""
    count = max(len(labels), 1)
    figure, ax = _figure(width, 0.7 + 0.24 * count)
    positions = np.arange(len(labels))
    bars = ax.barh(positions, values, color=colors, height=0.7)
    ax.set_yticks(positions, labels)
    ax.invert_yaxis()
    ax.set_xlabel(xlabel)
    ax.grid(axis="x", color=LIGHT, linewidth=0.8)
    if percent:
        ax.xaxis.set_major_formatter(PercentFormatter(1.0, decimals=0))
        text = [f"{v:.1%}" for v in values]
    elif value_format is not None:
        text = [format(v, value_format) for v in values]
    else:
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.xaxis.set_major_formatter(FuncFormatter(_thousands))
        text = [f"{v:,.0f}" for v in values]
    if notes is not None:
        text = [f"{t} · {note}" if note else t for t, note in zip(text, notes, strict=True)]
    ax.bar_label(bars, text, padding=3, fontsize=7.5, color=INK, bbox=_LABEL_BOX)
    top = max([float(v) for v in values] + [reference or 0.0, 1e-9])
    ax.set_xlim(0, top * 1.16)
    if reference is not None:
        ax.axvline(reference, color=INK, linewidth=1, linestyle="--", zorder=1)
        ax.text(reference, -0.75, f" {reference_label or ''}", fontsize=7.5, color=INK, va="bottom")
    ax.spines["left"].set_visible(False)
    ax.tick_params(axis="y", length=0)
    return render(figure)


def histogram(values: npt.ArrayLike, xlabel: str, ylabel: str, bins: int = 30, width: float = HALF) -> bytes:
    """A plain histogram of `values` (e.g. frames per route), with its median marked."""
    figure, ax = _figure(width, 2.8)
    values = np.asarray(values, dtype=float)
    if values.size:
        ax.hist(values, bins=bins, color=BLUE, edgecolor="white", linewidth=0.6)
        median = float(np.median(values))
        ax.axvline(median, color=ORANGE, linewidth=1.5, linestyle="--", label=f"median {median:,.0f}")
        ax.legend(frameon=False, fontsize=8)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(axis="y", color=LIGHT, linewidth=0.8)
    for axis in (ax.xaxis, ax.yaxis):
        axis.set_major_locator(MaxNLocator(integer=True))
        axis.set_major_formatter(FuncFormatter(_thousands))
    return render(figure)


#: tab10, then tab20's light shades in an order where each differs clearly from the two colours before
#: it (never a dark / light pair of one hue side by side, as tab20's own order has: Town12 / Town13).
_LIGHT_ORDER = (3, 2, 0, 1, 5, 9, 8, 6, 7, 4)


def _listed_colors(name: str) -> tuple[RGB, ...]:
    """The colours of one of matplotlib's listed (qualitative) colour maps."""
    colormap = colormaps[name]
    if not isinstance(colormap, ListedColormap):
        raise TypeError(f"matplotlib colour map {name} is not a listed colour map")
    # the stub types `colors` as any colour or array; tab10 and tab20 hold a tuple of RGB tuples
    return cast(tuple[RGB, ...], colormap.colors)


TOWN_PALETTE = (
    *_listed_colors("tab10"),
    *(_listed_colors("tab20")[2 * hue + 1] for hue in _LIGHT_ORDER),
)


def town_colors(towns: Sequence[str]) -> dict[str, RGB]:
    """A colour per town, assigned in town order from TOWN_PALETTE (neighbours differ clearly)."""
    return {town: TOWN_PALETTE[i % len(TOWN_PALETTE)] for i, town in enumerate(sorted(towns))}


def stacked_hbar(
    categories: Sequence[str], stacks: dict[str, npt.NDArray[np.float64]], colors: dict[str, RGB], xlabel: str
) -> bytes:
    """Horizontal bars stacked by `stacks` (name -> value per category), legend at the right."""
    figure, ax = _figure(FULL, 0.9 + 0.22 * max(len(categories), 1))
    positions = np.arange(len(categories))
    left = np.zeros(len(categories))
    for name, values in stacks.items():
        ax.barh(positions, values, left=left, color=colors[name], height=0.75, label=name, linewidth=0)
        left = left + values
    for y, total in zip(positions, left, strict=True):
        ax.text(total, float(y), f" {total:,.0f}", va="center", fontsize=7.5, color=INK)
    ax.set_yticks(positions, categories)
    ax.invert_yaxis()
    ax.set_xlim(0, max(float(left.max()) if left.size else 1.0, 1.0) * 1.1)
    ax.set_xlabel(xlabel)
    ax.grid(axis="x", color=LIGHT, linewidth=0.8)
    ax.xaxis.set_major_formatter(FuncFormatter(_thousands))
    ax.spines["left"].set_visible(False)
    ax.tick_params(axis="y", length=0)
    ax.legend(
        frameon=False, fontsize=8, loc="upper left", bbox_to_anchor=(1.0, 1.0), title="town", title_fontsize=8
    )
    return render(figure)


def class_labels(classes: Sequence[float]) -> list[str]:
    """Tick labels of speed classes in m/s (two decimals only where needed)."""
    return [f"{c:.2f}".rstrip("0").rstrip(".") if abs(c - round(c)) > 1e-6 else f"{c:.0f}" for c in classes]


def grouped_bars(
    classes: Sequence[float],
    series: dict[str, npt.NDArray[np.float64]],
    ylabel: str,
    colors: Sequence[str] = (BLUE, ORANGE),
    percent: bool = False,
    width: float = HALF,
) -> bytes:
    """Bars per speed class, one bar per series side by side, x labelled with the class speeds."""
    figure, ax = _figure(width, 3.0)
    positions = np.arange(len(classes))
    step = 0.8 / max(len(series), 1)
    for i, ((name, values), color) in enumerate(zip(series.items(), colors, strict=False)):
        offset = (i - (len(series) - 1) / 2) * step
        ax.bar(positions + offset, values, width=step * 0.95, color=color, label=name)
    ax.set_xticks(positions, class_labels(classes))
    ax.set_xlabel("speed class (m/s); brake counts as class 0")
    ax.set_ylabel(ylabel)
    ax.grid(axis="y", color=LIGHT, linewidth=0.8)
    ax.yaxis.set_major_formatter(PercentFormatter(1.0, decimals=0) if percent else FuncFormatter(_thousands))
    if len(series) > 1:
        ax.legend(frameon=False, fontsize=8)
    return render(figure)


#: Label of the paper's weights in the weights chart (the tests find its bars by it).
PAPER_LABEL = "paper (TF++ data)"


def weight_figure(
    classes: Sequence[float], weights: npt.NDArray[np.float64], reference: Sequence[float] | None
) -> Figure:
    """The figure of `weight_bars`: this manifest's weight per class as a labelled bar and, when given,
    the paper's weight as a narrow orange bar to its right, clear of the value label above the bar."""
    figure, ax = _figure(HALF, 3.0)
    positions = np.arange(len(classes))
    # this manifest's bar spans [p - 0.4, p + 0.12]; its label is centred on it, the paper's bar
    # starts at p + 0.17, so a label as wide as the bar never reaches it
    shift = -0.14 if reference is not None else 0.0
    bars = ax.bar(positions + shift, weights, color=BLUE, width=0.52, label="this manifest")
    ax.bar_label(
        bars, [f"{w:.2f}" if w < 100 else f"{w:,.0f}" for w in weights], padding=2, fontsize=7, color=INK
    )
    if reference is not None:
        ax.bar(positions + 0.28, reference, color=ORANGE, width=0.22, label=PAPER_LABEL)
    ax.axhline(1.0, color=GREY, linewidth=0.8, linestyle=":")
    ax.set_yscale("log")
    values = [*weights, *(reference or [])]
    low, high = min(values) / 1.6, max(values) * 1.8
    steps = (1, 2, 5) if high / low < 1e3 else (1,)
    ticks = [t * 10.0**e for e in range(-6, 9) for t in steps if low <= t * 10.0**e <= high]
    ax.yaxis.set_major_locator(FixedLocator(ticks))
    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}" if v < 1e4 else _thousands(v)))
    ax.yaxis.set_minor_locator(NullLocator())
    ax.set_ylim(low, high)
    ax.set_xlim(-0.6, len(classes) - 0.4)
    ax.set_xticks(positions, class_labels(classes))
    ax.set_xlabel("speed class (m/s)")
    ax.set_ylabel("weight  N / (K · n_c), log scale")
    ax.grid(axis="y", color=LIGHT, linewidth=0.8)
    ax.legend(frameon=False, fontsize=8)
    return figure


def weight_bars(
    classes: Sequence[float], weights: npt.NDArray[np.float64], reference: Sequence[float] | None
) -> bytes:
    """TF++ class weights per class, with the paper's weights beside them when given (SVG)."""
    return render(weight_figure(classes, weights, reference))


def speed_heatmap(
    counts: npt.NDArray[np.float64],
    target_edges: npt.NDArray[np.float64],
    speed_edges: npt.NDArray[np.float64],
) -> bytes:
    """Frames per (target speed, speed) cell on a log colour scale, with the diagonal speed = target."""
    figure, ax = _figure(HALF, 3.6)
    extent = (target_edges[0], target_edges[-1], speed_edges[0], speed_edges[-1])
    masked = np.ma.masked_less_equal(counts, 0)
    if masked.count():
        image = ax.imshow(
            masked, origin="lower", extent=extent, aspect="auto", cmap="viridis",
            norm=LogNorm(vmin=1, vmax=max(float(counts.max()), 2.0)), interpolation="nearest",
        )  # fmt: skip
        bar = figure.colorbar(image, ax=ax, pad=0.01)
        bar.set_label("frames", fontsize=8.5, color=INK)
        bar.ax.tick_params(labelsize=7.5)
        bar.ax.yaxis.set_minor_formatter(NullFormatter())
    ax.plot(extent[:2], extent[:2], color=RED, linewidth=1, linestyle="--", label="speed = target")
    ax.set_xlim(extent[:2])
    ax.set_ylim(extent[2:])
    ax.set_xlabel("target speed (m/s)")
    ax.set_ylabel("speed (m/s)")
    ax.legend(frameon=False, fontsize=8, loc="upper left")
    return render(figure)


def timeline(table: pl.DataFrame, title: str) -> bytes:
    """A route's effective target speed and checkpoint angle over frames, with a strip of kept / dropped."""
    figure, axes = _figure_rows(FULL, 3.4, [3, 3, 0.55])
    frames = table["frame"].to_numpy()
    axes[0].step(frames, table["effective_target_speed"].to_numpy(), where="post", color=BLUE, linewidth=1.1)
    axes[0].set_ylabel("target speed\n(m/s, 0 = brake)")
    axes[1].plot(frames, table["checkpoint_angle"].to_numpy(), color=ORANGE, linewidth=1.1)
    axes[1].set_ylabel("angle of\ncheckpoint 10 (°)")
    for ax in axes[:2]:
        ax.grid(axis="y", color=LIGHT, linewidth=0.8)
    axes[0].set_title(title, fontsize=9.5, color=INK, loc="left")
    colors, legend = _strip_colors(table)
    span = (frames.min() - 0.5, frames.max() + 0.5) if frames.size else (0, 1)
    axes[2].imshow(colors[np.newaxis], aspect="auto", extent=(*span, 0, 1), interpolation="nearest")
    axes[2].set_yticks([])
    axes[2].set_xlabel("frame (4 Hz)")
    axes[2].spines["left"].set_visible(False)
    axes[0].legend(
        handles=legend, frameon=False, fontsize=8, ncol=len(legend), loc="lower right", bbox_to_anchor=(1.0, 1.0),
        borderaxespad=0.1, handlelength=1.2,
    )  # fmt: skip
    return render(figure)


def _strip_colors(table: pl.DataFrame) -> tuple[npt.NDArray[np.float64], list[Patch]]:
    """One RGB colour per frame index from the first to the last frame (absent frames white)."""
    frames = table["frame"].to_numpy()
    change = table["label_change"].fill_null(False).to_numpy()
    valid = table["valid"].fill_null(False).to_numpy()
    kept_column = table["kept"]
    parts: list[tuple[str, str, npt.NDArray[np.bool_]]]
    if kept_column.null_count() == len(kept_column):
        parts = [("label change", BLUE, change), ("no label change", LIGHT, ~change)]
    else:
        kept = kept_column.fill_null(False).to_numpy()
        parts = [
            ("kept: label change", BLUE, kept & change),
            ("kept: other (random, ...)", ORANGE, kept & ~change),
            ("dropped", LIGHT, ~kept),
        ]
    parts.append(("invalid frame", RED, ~valid))
    start = int(frames.min()) if frames.size else 0
    length = int(frames.max()) - start + 1 if frames.size else 0
    rgb = np.ones((length, 3))
    present = np.zeros(length, dtype=bool)
    present[frames - start] = True
    for _, color, mask in parts:
        rgb[frames[mask] - start] = to_rgb(color)
    legend = [Patch(color=color, label=name) for name, color, mask in parts if mask.any()]
    if not present.all():
        legend.append(Patch(facecolor="white", edgecolor=GREY, label="not in this manifest"))
    return rgb, legend


#: Colours of the route map: paths the compared manifest keeps, drops, or (without one) every path.
MAP_KEPT = BLUE
MAP_DROPPED = "#c3cad2"


def route_map(towns: Sequence[TownPaths], columns: int = 4) -> bytes:
    """One small panel per town with every route's thinned x / y path, coloured kept / dropped
    where the kept shares are known, else in one colour (world x / y in metres, equal scales)."""
    columns = max(1, min(columns, len(towns)))
    rows = max(1, -(-len(towns) // columns))
    side = FULL / columns
    height = side * rows
    # fixed margins, not the constrained layout: laying out a dozen panels' ticks would double the time
    figure = Figure(figsize=(FULL, height))
    spacing = {"left": 0.055, "right": 0.99, "bottom": 0.3 / height, "top": 1 - 0.3 / height}
    grid = figure.subplots(
        rows, columns, squeeze=False, gridspec_kw={**spacing, "wspace": 0.3, "hspace": 0.3}
    )
    axes: list[Axes] = list(grid.ravel())
    known = any(bool(np.isfinite(town.kept).any()) for town in towns)
    for ax, town in zip(axes, towns, strict=False):
        layers = [(False, MAP_DROPPED, 0.9), (True, MAP_KEPT, 1.1)] if known else [(None, BLUE, 1.0)]
        for kept, color, width in layers:
            x, y = routemap.runs(town, kept)
            ax.plot(x, y, color=color, linewidth=width, solid_capstyle="round")
        ax.set_aspect("equal", adjustable="datalim")
        routes = f"{town.routes:,} route" + ("s" if town.routes != 1 else "")
        ax.set_title(f"{town.town} · {routes}", fontsize=8.5, color=INK, loc="left")
        ax.tick_params(labelsize=6.5, colors=GREY, length=2)
        ax.xaxis.set_major_locator(MaxNLocator(3))
        ax.yaxis.set_major_locator(MaxNLocator(3))
        for spine in ax.spines.values():
            spine.set_color(LIGHT)
    for ax in axes[len(towns) :]:
        ax.set_visible(False)
    return _round_paths(render(figure))


_PATH_DATA = re.compile(rb' d="([^"]*)"')
_LONG_DECIMAL = re.compile(rb"(\.\d\d)\d+")


def _round_paths(svg: bytes) -> bytes:
    """The SVG with its path coordinates (in points) rounded to 1/100 pt: matplotlib writes six
    decimals, which a route map's thousands of points would carry for nothing."""
    return _PATH_DATA.sub(lambda m: b' d="' + _LONG_DECIMAL.sub(rb"\1", m.group(1)) + b'"', svg)


def waterfall(steps: Sequence[str], rows_in: Sequence[int], dropped: Sequence[int], rows_out: int) -> bytes:
    """Rows entering the filter, what each step drops, and what remains."""
    labels = ["input", *steps, "kept"]
    figure, ax = _figure(FULL, 3.2)
    positions = np.arange(len(labels))
    ax.bar(positions[0], rows_in[0], color=BLUE, width=0.6)
    for i, (start, drop) in enumerate(zip(rows_in, dropped, strict=True), start=1):
        ax.bar(i, drop, bottom=start - drop, color=RED, width=0.6)
        ax.text(i, start, f"−{drop:,}", ha="center", va="bottom", fontsize=7.5, color=INK)
        if i < len(steps):
            ax.plot([i + 0.3, i + 0.7], [start - drop] * 2, color=GREY, linewidth=0.8)
    ax.plot([0.3, 0.7], [rows_in[0]] * 2, color=GREY, linewidth=0.8)
    ax.bar(positions[-1], rows_out, color=GREEN, width=0.6)
    ax.text(0, rows_in[0], f"{rows_in[0]:,}", ha="center", va="bottom", fontsize=7.5, color=INK)
    share = rows_out / rows_in[0] if rows_in[0] else 0.0
    ax.text(
        positions[-1],
        rows_out,
        f"{rows_out:,} ({share:.1%})",
        ha="center",
        va="bottom",
        fontsize=7.5,
        color=INK,
    )
    ax.set_xticks(positions, labels, fontsize=8)
    ax.set_ylabel("frames")
    ax.set_ylim(0, rows_in[0] * 1.12 if rows_in[0] else 1)
    ax.grid(axis="y", color=LIGHT, linewidth=0.8)
    ax.yaxis.set_major_formatter(FuncFormatter(_thousands))
    return render(figure)
