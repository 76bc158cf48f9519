"""The report's quality sections: driving scores, the route map, the column profile, sortable tables.

Small frames built in memory with known answers for the aggregations; whole reports of a
synthesized dataset for the sections.
"""

from __future__ import annotations

import re

import numpy as np
import polars as pl
import pytest
from test_report import Page, section_text, svg_of
from test_report_aggregate import manifest_frame

from datacur.manifest import write_manifest
from datacur.report import plots, profile, routemap, write_report
from datacur.report.html import Sortable, sparkline, table
from datacur.synth import synthesize

# --- column profile ---------------------------------------------------------------------------


def profile_frame() -> pl.DataFrame:
    return pl.DataFrame(
        {
            "valid": [True, True, True, True, True, False],
            "speed": [0.0, 2.0, 4.0, -1.0, None, None],
            "steer": [0.1, 2.0, float("nan"), -0.5, None, None],
            "brake": [True, False, False, None, True, None],
            "command": [4, 4, 0, 9, -1, None],
            "checkpoints": [[[1.0, 0.0]] * 3, [[1.0, 0.0]] * 3, [], [[1.0, 0.0]] * 5, None, None],
        },
        schema_overrides={"command": pl.Int32},
    )


def test_profile_counts_missing_and_invalid_over_valid_frames():
    columns = {c.name: c for c in profile.column_profiles(profile_frame())}
    assert list(columns) == ["speed", "brake", "steer", "checkpoints", "command"]  # RULES order
    speed = columns["speed"]
    assert (speed.frames, speed.missing, speed.invalid) == (
        5,
        1,
        1,
    )  # -1 m/s is invalid; the invalid row left out
    assert (speed.low, speed.high) == (-1.0, 4.0)
    assert speed.mean == pytest.approx(1.25)
    assert sum(speed.histogram) == 4 and len(speed.histogram) == profile.BINS
    steer = columns["steer"]
    assert (steer.missing, steer.invalid) == (1, 2)  # 2.0 is outside [-1, 1], NaN is not finite
    assert (steer.low, steer.high) == (-0.5, 2.0)  # range over the finite values
    brake = columns["brake"]
    assert (brake.missing, brake.invalid, brake.histogram) == (1, 0, (2, 2))
    assert brake.mean == pytest.approx(0.5)
    command = columns["command"]
    assert command.invalid == 2  # 0 and 9 are not RoadOptions; -1 (VOID) is
    assert command.categories == ("-1", "0", "4", "9") and command.histogram == (1, 1, 2, 1)
    checkpoints = columns["checkpoints"]
    assert (checkpoints.missing, checkpoints.invalid) == (1, 1)  # an empty list has no point
    assert checkpoints.histogram == (1, 0, 0, 2, 0, 1)  # one bar per count, 0 to 5 points
    assert checkpoints.missing_share == pytest.approx(0.2)


def test_correlations_of_the_main_labels():
    n = 200
    speed = np.linspace(0, 10, n)
    frame = pl.DataFrame(
        {
            "valid": np.ones(n, dtype=bool),
            "speed": speed,
            "target_speed": 2 * speed + 1,
            "brake": speed < 3,
            "throttle": 10 - speed,
            "junction": np.zeros(n, dtype=bool),  # constant: no correlation
        }
    )
    names, matrix, used = profile.correlations(frame)
    assert names == ["speed", "target_speed", "brake", "throttle", "junction"]
    assert used == n
    assert matrix[0, 1] == pytest.approx(1.0) and matrix[0, 3] == pytest.approx(-1.0)
    assert -1 < matrix[0, 2] < -0.5
    assert np.isnan(matrix[4]).all() and np.isnan(matrix[:, 4]).all()
    assert np.allclose(matrix[:4, :4], np.corrcoef(frame.select(names[:4]).cast(pl.Float64).to_numpy().T))


# --- route map --------------------------------------------------------------------------------


def map_frame(routes: int = 2, moving: int = 100, standing: int = 50) -> pl.DataFrame:
    """Routes driving 1 m per frame along x (route r at y = 10 r), then standing still."""
    frames = moving + standing
    along = np.concatenate([np.arange(moving, dtype=float), np.full(standing, moving - 1.0)])
    return pl.DataFrame(
        {
            "route": np.repeat([f"S/Town01_Rep0_{r}_route{r}" for r in range(routes)], frames),
            "town": "Town01",
            "frame": np.tile(np.arange(frames), routes),
            "valid": True,
            "x": np.tile(along, routes),
            "y": np.repeat(10.0 * np.arange(routes), frames),
        }
    )


def test_paths_are_thinned_by_distance_not_by_frames():
    frame = map_frame(moving=1000, standing=500)
    (town,) = routemap.town_paths(frame)
    assert (town.town, town.routes, town.frames) == ("Town01", 2, 3000)
    assert town.step == pytest.approx(999 / routemap.RESOLUTION)  # the town spans 999 m
    # one point per step along the path (about RESOLUTION per route), plus the route's end
    assert 2 * routemap.RESOLUTION <= town.x.size <= 2 * (routemap.RESOLUTION + 2)
    assert np.isnan(town.kept).all()  # no kept flags given
    assert (
        routemap.town_paths(map_frame(moving=1000, standing=0))[0].x.size == town.x.size
    )  # standing adds none
    fine = routemap.town_paths(map_frame(moving=100, standing=0))[0]
    assert fine.x.size == 2 * 101  # steps below the frame spacing: every frame, plus the end


def test_the_budget_bounds_the_points():
    frame = map_frame(routes=40, moving=400, standing=0)
    (town,) = routemap.town_paths(frame, budget=1000)
    assert town.x.size <= 1000 + 2 * 40  # the budget, plus each route's bin edge and end
    assert town.step > 399 / routemap.RESOLUTION


def test_paths_are_coloured_by_the_kept_share_of_their_stretch():
    frame = map_frame(routes=1, moving=100, standing=0)
    kept = pl.Series("kept", np.arange(100) < 50)  # the first 50 m kept
    (town,) = routemap.town_paths(frame, kept)
    kept_x, _ = routemap.runs(town, True)
    dropped_x, _ = routemap.runs(town, False)
    assert np.nanmax(kept_x) == pytest.approx(50, abs=1)  # kept up to where the kept frames end
    assert np.nanmin(dropped_x) == pytest.approx(50, abs=1)
    assert np.isnan(kept_x).sum() == 1 and np.isnan(dropped_x).sum() == 1  # one polyline each
    everything, _ = routemap.runs(town, None)
    assert np.nanmin(everything) == 0 and np.nanmax(everything) == 99


def test_runs_never_join_two_routes_or_two_runs():
    paths = routemap.TownPaths(
        town="T",
        routes=2,
        frames=7,
        x=np.arange(7, dtype=float),
        y=np.zeros(7),
        route=np.array([0, 0, 0, 0, 1, 1, 1]),
        kept=np.array([1.0, 0.0, 1.0, 1.0, 1.0, 0.2, np.nan]),
        step=1.0,
    )
    x, _ = routemap.runs(paths, True)
    # kept segments 0-1, 2-3 (point 3 ends route 0: its own share does not draw), 4-5
    assert [list(part) for part in _split(x)] == [[0.0, 1.0], [2.0, 3.0], [4.0, 5.0]]
    x, _ = routemap.runs(paths, False)
    assert [list(part) for part in _split(x)] == [[1.0, 2.0], [5.0, 6.0]]


def _split(values: np.ndarray) -> list[np.ndarray]:
    parts = np.split(values, np.flatnonzero(np.isnan(values)))
    return [part[~np.isnan(part)] for part in parts if (~np.isnan(part)).any()]


def test_the_map_draws_kept_and_dropped_in_their_colours():
    frame = map_frame(routes=3)
    kept = pl.Series("kept", np.tile(np.arange(150) < 60, 3))
    svg = plots.route_map(routemap.town_paths(frame, kept)).decode()
    for color in (plots.MAP_KEPT, plots.MAP_DROPPED):
        assert f"stroke: {color}" in svg
    single = plots.route_map(routemap.town_paths(frame)).decode()
    assert f"stroke: {plots.MAP_DROPPED}" not in single and f"stroke: {plots.BLUE}" in single
    assert not re.search(r' d="[^"]*\.\d{3}', svg)  # path coordinates rounded to 1/100 pt


# --- HTML pieces ------------------------------------------------------------------------------


def test_sortable_table_markup():
    markup = table(
        ["name", "range"], [["a", Sortable("2 – 5", 2)], ["b", "x"]], [False, True], footer=["all", "1"]
    )
    assert markup.startswith('<table class="sortable"><thead>')
    assert '<td class="num" data-sort="2">2 – 5</td>' in markup
    assert markup.endswith('<tfoot><tr><td>all</td><td class="num">1</td></tr></tfoot></table>')
    assert 'class="sortable"' not in table(["a"], [["1"]], sortable=False)


def test_sparkline_scales_bars_to_the_largest():
    svg = sparkline([0, 5, 10], "speed: 3 bins", width=30, height=20)
    assert svg.count("<rect") == 3  # the base line and two bars (an empty bin draws nothing)
    assert "<title>speed: 3 bins</title>" in svg
    assert 'x="20.0" y="0.0" width="9.0" height="20.0"' in svg  # the tallest bar fills the height
    assert 'height="10.0"' in svg


# --- the sections in a report -----------------------------------------------------------------


@pytest.fixture(scope="module")
def reports(tmp_path_factory):
    from datacur.filtering import filter_manifest_file
    from datacur.indexing import index_dataset

    folder = tmp_path_factory.mktemp("quality")
    synthesize(folder / "data", routes=8, seed=2, faults=True, frames=(40, 80))
    raw = folder / "raw.parquet"
    index_dataset([folder / "data"], raw, workers=1)
    filtered, _ = filter_manifest_file(raw, folder / "filtered.parquet")
    write_report(raw, folder / "alone.html")
    write_report(raw, folder / "compare.html", filtered)
    return {
        "raw": raw,
        "alone": (folder / "alone.html").read_text(encoding="utf-8"),
        "compare": (folder / "compare.html").read_text(encoding="utf-8"),
    }


def test_metrics_section_scores_each_scenario(reports):
    from datacur.manifest import read_metadata
    from datacur.metrics import group_metrics, route_metrics

    routes = read_metadata(reports["raw"])["routes"]
    scored = route_metrics(routes)
    metrics = section_text(reports["compare"], "metrics")
    assert f"{scored.height:,} / {len(routes):,}" in metrics
    groups = group_metrics(scored, "scenario")
    for row in groups.iter_rows(named=True):
        assert f"<td>{row['scenario']}</td>" in metrics
        assert f'<td class="num">{row["ds_recorded_mean"]:.1f}</td>' in metrics
    summary = group_metrics(scored).row(0, named=True)
    footer = metrics[metrics.index("<tfoot>") :]
    assert footer.startswith("<tfoot><tr><td>all routes</td>")
    assert f'<td class="num">{summary["coefficient_pooled"]:.3f}</td>' in footer
    unscored = len(routes) - scored.height
    assert unscored > 0  # synthesized with faults: some folders have no results file
    assert f"{unscored:,} route folder" in metrics and "left out of the scores" in metrics


def test_metrics_section_without_any_results(tmp_path):
    frame, metadata = manifest_frame(routes=3, frames=20)
    routes = [{**entry, "status": None, "has_results": False} for entry in metadata["routes"]]
    write_manifest(frame, tmp_path / "m.parquet", {**metadata, "routes": routes})
    write_report(tmp_path / "m.parquet", tmp_path / "r.html")
    metrics = section_text((tmp_path / "r.html").read_text(encoding="utf-8"), "metrics")
    assert "None of the 4 route folders has a results record" in metrics
    assert "<table" not in metrics


def test_map_section_colours_by_the_compared_manifest(reports):
    compared = section_text(reports["compare"], "map")
    alone = section_text(reports["alone"], "map")
    assert "kept in " in compared and "filtered.parquet" in compared and "dropped" in compared
    assert "dropped</p>" not in alone
    (image,) = Page(compared).images
    svg = ElementText(svg_of(image))
    assert f"stroke: {plots.MAP_KEPT}" in svg and f"stroke: {plots.MAP_DROPPED}" in svg
    (image,) = Page(alone).images
    assert f"stroke: {plots.MAP_DROPPED}" not in ElementText(svg_of(image))


def ElementText(root) -> str:  # noqa: N802
    import xml.etree.ElementTree as ElementTree

    return ElementTree.tostring(root, encoding="unicode")


def test_map_and_profile_without_their_columns(tmp_path):
    frame, metadata = manifest_frame(routes=3, frames=20)  # no x / y, no steer ...
    write_manifest(frame, tmp_path / "m.parquet", metadata)
    write_report(tmp_path / "m.parquet", tmp_path / "r.html")
    text = (tmp_path / "r.html").read_text(encoding="utf-8")
    assert "no valid frame with an x / y position" in section_text(text, "map")
    profiled = section_text(text, "profile")
    assert "<code>speed</code>" in profiled and "<code>steer</code>" not in profiled


def test_profile_section_lists_each_label_column(reports):
    profiled = section_text(reports["compare"], "profile")
    frame = pl.read_parquet(reports["raw"])
    for rule in profile.RULES:
        if rule.name in frame.columns:
            assert f"<code>{rule.name}</code>" in profiled
    assert profiled.count('<td class="spark">') == sum(rule.name in frame.columns for rule in profile.RULES)
    assert "Correlation of the main labels" in profiled and 'class="matrix"' in profiled


def test_main_tables_are_sortable(reports):
    text = reports["compare"]
    for section in ("metrics", "scenarios", "speed", "profile", "compare", "problems"):
        assert '<table class="wide sortable">' in section_text(
            text, section
        ) or '<table class="sortable">' in (section_text(text, section)), section
    assert "SORT_SCRIPT" not in text and 'document.querySelectorAll("table.sortable")' in text


def test_map_size_stays_bounded(tmp_path):
    """The map's SVG for 200 routes x 600 frames is no bigger than the point budget allows."""
    routes, frames = 200, 600
    rng = np.random.default_rng(0)
    step = rng.normal(0, 1, size=(routes * frames, 2)).cumsum(axis=0)
    frame = pl.DataFrame(
        {
            "route": np.repeat([f"S/Town0{r % 5}_Rep0_{r}_route{r}" for r in range(routes)], frames),
            "town": np.repeat([f"Town0{r % 5}" for r in range(routes)], frames),
            "frame": np.tile(np.arange(frames), routes),
            "valid": True,
            "x": step[:, 0],
            "y": step[:, 1],
        }
    )
    towns = routemap.town_paths(frame, pl.Series(rng.random(routes * frames) < 0.4))
    assert sum(t.x.size for t in towns) <= routemap.BUDGET + 2 * routes
    assert len(plots.route_map(towns)) < 400_000
