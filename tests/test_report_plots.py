"""The report's charts: colours that tell towns apart, labels that nothing covers."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import to_rgb
from matplotlib.transforms import Bbox

from datacur.labels import SPEED_CLASSES
from datacur.report import plots
from datacur.report.sections import PAPER_WEIGHTS

#: Every CARLA town a PDM-Lite or Bench2Drive dataset has, in the report's (sorted) order.
CARLA_TOWNS = (
    "Town01", "Town02", "Town03", "Town04", "Town05", "Town06", "Town07", "Town10HD", "Town11", "Town12",
    "Town13", "Town15",
)  # fmt: skip


def lab(color) -> np.ndarray:
    """CIELAB (D65) of an sRGB colour: distances in it follow how different colours look."""
    c = np.asarray(to_rgb(color), dtype=float)
    c = np.where(c > 0.04045, ((c + 0.055) / 1.055) ** 2.4, c / 12.92)
    xyz = np.array([[0.4124, 0.3576, 0.1805], [0.2126, 0.7152, 0.0722], [0.0193, 0.1192, 0.9505]]) @ c
    f = np.cbrt(xyz / np.array([0.95047, 1.0, 1.08883]))
    return np.array([116 * f[1] - 16, 500 * (f[0] - f[1]), 200 * (f[1] - f[2])])


def difference(a, b) -> float:
    return float(np.linalg.norm(lab(a) - lab(b)))


@pytest.mark.parametrize("count", [4, 11, 12, 14])
def test_neighbouring_towns_differ_clearly(count):
    """Stacked side by side, each town's colour differs clearly from its neighbours' (no dark / light
    pair of one hue, as tab20 gives Town12 and Town13 on the demo's 11 towns)."""
    towns = [*CARLA_TOWNS, "Town98", "Town99"][:count]
    colors = plots.town_colors(list(reversed(towns)))
    ordered = [colors[town] for town in sorted(towns)]
    assert len({tuple(c) for c in ordered}) == count
    for left, right in zip(ordered, ordered[1:], strict=False):
        assert difference(left, right) > 45
    if count >= 11:
        assert difference(colors["Town12"], colors["Town13"]) > 45


def _boxes(ax, renderer, label: str) -> list[Bbox]:
    """Display boxes of the artists labelled `label`: bars of a bar container, or scatter markers."""
    boxes = [
        patch.get_window_extent(renderer) for c in ax.containers if c.get_label() == label for patch in c
    ]
    for collection in ax.collections:
        if collection.get_label() == label:  # markers: a box of the marker's size at each point
            width = np.sqrt(collection.get_sizes()[0]) * ax.figure.dpi / 72
            height = max(collection.get_linewidths()[0], 1.0) * ax.figure.dpi / 72
            for x, y in ax.transData.transform(collection.get_offsets()):
                boxes.append(Bbox.from_bounds(x - width / 2, y - height / 2, width, height))
    return boxes


@pytest.mark.parametrize("scale", [1.0, 1.08, 0.93, 40.0])
def test_the_papers_weights_do_not_cover_the_value_labels(scale):
    """Weights close to the paper's put its marks right where the labels are; they must not overlap."""
    weights = np.asarray(PAPER_WEIGHTS) * scale
    figure = plots.weight_figure(SPEED_CLASSES, weights, PAPER_WEIGHTS)
    renderer = FigureCanvasAgg(figure).get_renderer()
    figure.draw(renderer)
    ax = figure.axes[0]
    papers = _boxes(ax, renderer, plots.PAPER_LABEL)
    assert len(papers) == len(PAPER_WEIGHTS)
    labels = [text.get_window_extent(renderer) for text in ax.texts]
    assert len(labels) == len(weights)
    for label in labels:
        for paper in papers:
            assert not label.overlaps(paper), (label, paper)


def test_the_same_plot_renders_to_the_same_bytes():
    # matplotlib salts its SVG element ids with a random value per process unless told otherwise;
    # the report's images (and so two reports of one manifest) must not differ by that.
    values = np.random.default_rng(0).normal(size=500)
    first, second = (plots.histogram(values, "x", "frames") for _ in range(2))
    assert first == second
    assert b"clipPath" in first  # the ids the salt reaches are there
