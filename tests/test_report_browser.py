"""The report rendered in real headless Chromium: sections laid out, every image decoded, nothing
logged, nothing fetched, and a full-page screenshot that is not blank.

Skips (saying why) only when no Chromium is installed; `make test` installs the Debian package.
"""

from __future__ import annotations

import re

import pytest
from browser import click_header, find_chromium, inspect_page
from click.testing import CliRunner
from test_report import COMPARE_SECTIONS

from datacur.cli import cli
from datacur.filtering import filter_manifest_file
from datacur.indexing import index_dataset
from datacur.synth import synthesize

pytestmark = pytest.mark.skipif(
    find_chromium() is None,
    reason="chromium is not installed: `make test` installs it (apt-get install chromium); "
    "without it the report cannot be checked in a browser",
)

TITLES = [
    "Overview",
    "Routes",
    "Driving scores",
    "Scenarios",
    "Route map",
    "Speed labels",
    "Column profile",
    "Label changes",
    "Expert style",
    "Before and after filtering",
    "Data problems",
]


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    folder = tmp_path_factory.mktemp("browser")
    # 30 routes give 23 scenarios: a scenario table taller than any scroll box would be
    synthesize(folder / "data", routes=30, seed=5, faults=True, frames=(40, 80))
    index_dataset([folder / "data"], folder / "raw.parquet", workers=1)
    filter_manifest_file(folder / "raw.parquet", folder / "filtered.parquet")
    out = folder / "report.html"
    args = [
        "report",
        str(folder / "raw.parquet"),
        "--compare",
        str(folder / "filtered.parquet"),
        "-o",
        str(out),
    ]
    result = CliRunner().invoke(cli, args)
    assert result.exit_code == 0, result.output
    return out


@pytest.fixture(scope="module")
def seen(report):
    return inspect_page(report, report.with_suffix(".png"))


def test_sections_render_in_order_with_headings(seen):
    sections = seen.checks["sections"]
    assert [s["id"] for s in sections] == COMPARE_SECTIONS
    assert [s["title"] for s in sections] == TITLES
    assert all(s["height"] > 150 for s in sections)
    assert seen.checks["title"] == "datacur report: raw.parquet"


def test_every_image_decodes_and_is_shown(seen, report):
    images = seen.checks["images"]
    assert len(images) == len(re.findall(r"<img ", report.read_text(encoding="utf-8")))
    assert len(images) >= 15
    for image in images:
        assert image["error"] is None, image
        assert image["width"] > 100 and image["height"] > 50, image
        assert image["shown"] > 300, image  # laid out at a readable size


def test_no_errors_no_network_one_inline_script(seen):
    assert seen.console_errors == []
    assert seen.exceptions == []
    assert seen.log_errors == []
    assert seen.requests == []
    assert seen.checks["scripts"] == 1  # the table-sorting script, inline


def test_nothing_sticks_out_of_its_section(seen):
    """No table, image or row of cards is wider than its section's content box."""
    assert seen.checks["overflowing"] == []


def test_the_new_sections_show_their_parts(seen, report):
    text = report.read_text(encoding="utf-8")
    shown = {image["alt"][:40] for image in seen.checks["images"]}
    assert any(alt.startswith("Route paths per town") for alt in shown)
    assert any(alt.startswith("Infractions per km driven by kind") for alt in shown)
    page = seen.checks["text"]
    for phrase in (
        "DS^ = RC × I (pooled)",
        "all routes",
        "Correlation of the main labels",
        "kind: valid when",
    ):
        assert phrase in page
    profile = text[text.index('<section id="profile">') :]
    assert profile.count("<svg ") >= 10  # a sparkline per profiled column


def test_main_tables_are_sortable(seen):
    tables = seen.checks["tables"]
    sortable = {t["section"] for t in tables if t["sortable"]}
    assert {"metrics", "scenarios", "speed", "profile", "compare", "problems"} <= sortable
    assert seen.checks["sort_buttons"] > 30  # every header of a sortable table became a button


def test_clicking_a_header_sorts_the_table(report):
    """A mouse click on the scenario table's "frames" header sorts ascending, a second descending."""
    before, first, second = click_header(report, "#scenarios table.sortable", 2, clicks=2)
    numbers = [[int(cell.replace(",", "")) for cell in state["cells"]] for state in (before, first, second)]
    assert numbers[0] == sorted(numbers[0], reverse=True)  # written most frequent first
    assert numbers[1] == sorted(numbers[0]) and first["sort"][2] == "ascending"
    assert numbers[2] == sorted(numbers[0], reverse=True) and second["sort"][2] == "descending"
    # the metrics table (written by scenario name) sorted by its DS column; its "all routes" row stays below
    before, after = click_header(report, "#metrics table.sortable", 3)
    assert after["cells"] == sorted(before["cells"], key=float) != before["cells"]
    assert after["footer"] == before["footer"] and after["footer"][0] == "all routes"


def test_the_page_reads_with_scripts_disabled(report, tmp_path):
    """JavaScript off: every section, image and table row is there; headers stay plain text."""
    off = inspect_page(report, tmp_path / "noscript.png", scripts=False)
    assert [s["id"] for s in off.checks["sections"]] == COMPARE_SECTIONS
    assert off.checks["sort_buttons"] == 0
    assert all(image["error"] is None and image["width"] > 100 for image in off.checks["images"])
    assert off.checks["overflowing"] == [] and off.checks["width"] <= 1280
    assert off.exceptions == [] and off.console_errors == []
    on = inspect_page(report, tmp_path / "script.png")
    rows = lambda seen: [(t["section"], t["rows"]) for t in seen.checks["tables"]]  # noqa: E731
    assert rows(off) == rows(on)
    for phrase in ("Driving scores", "Route map", "Column profile", "all routes", "frames"):
        assert phrase in off.checks["text"]


def test_page_fits_the_window_and_reads(seen):
    assert seen.checks["width"] <= 1280  # no horizontal scrolling at 1280 px
    text = seen.checks["text"]
    for phrase in (
        "valid frames",
        "Routes the tfpp policy would drop",
        "What class 0 holds",
        "Example routes",
        "Why frames were kept",
    ):
        assert phrase in text


def test_no_table_is_cut_off_on_screen_or_in_print(seen, report):
    """The scenario table shows every row on screen; printed, no table is cut off by a scroll box."""
    assert report.read_text(encoding="utf-8").count("<tr><td>") > 40  # tables long enough to clip
    assert not [t for t in seen.checks["clipped"] if t.startswith("scenarios:")]
    assert seen.checks["print_clipped"] == []


def test_screenshot_is_the_whole_page_and_not_blank(seen):
    from PIL import Image

    with Image.open(seen.screenshot) as shot:
        assert shot.width == 1280
        assert shot.height == min(int(seen.checks["height"]), 16000)
        small = shot.convert("RGB").resize((160, shot.height // 8))
        colours = small.getcolors(maxcolors=1 << 16) or []
        assert len(colours) > 50  # charts, text and cards, not a flat page
        background = max(colours)[0] / (small.width * small.height)
        assert background < 0.9


def test_the_checks_catch_a_broken_image_and_a_console_error(report, tmp_path):
    """The same checks fail on a page with an undecodable image and a script error."""
    text = report.read_text(encoding="utf-8")
    broken = re.sub(
        r'src="data:image/svg\+xml;base64,[^"]*"', 'src="data:image/svg+xml;base64,PHN2Zz4="', text, count=1
    )
    broken = broken.replace("</body>", "<script>console.error('boom'); undefined_call();</script></body>")
    (tmp_path / "broken.html").write_text(broken, encoding="utf-8")
    seen = inspect_page(tmp_path / "broken.html", tmp_path / "broken.png")
    assert seen.checks["images"][0]["error"] is not None
    assert all(image["error"] is None for image in seen.checks["images"][1:])
    assert seen.console_errors == ["boom"]
    assert seen.exceptions and "undefined_call" in seen.exceptions[0]


def test_the_clipping_check_catches_a_scroll_box(report, tmp_path):
    """The same check fails on a page whose scenario table sits in a 200 px scroll box, also printed."""
    text = report.read_text(encoding="utf-8")
    start = text.index('<section id="scenarios">')
    table = text.index("<table", start)
    end = text.index("</table>", table) + len("</table>")
    boxed = (
        text[:table]
        + '<div style="max-height: 200px; overflow: auto">'
        + text[table:end]
        + "</div>"
        + text[end:]
    )
    (tmp_path / "boxed.html").write_text(boxed, encoding="utf-8")
    seen = inspect_page(tmp_path / "boxed.html", tmp_path / "boxed.png")
    assert [t for t in seen.checks["clipped"] if t.startswith("scenarios:")] == ["scenarios: scenario"]
    assert seen.checks["print_clipped"] == ["scenarios: scenario"]
