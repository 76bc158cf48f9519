"""write_report end to end: a synthesized dataset, indexed and filtered, reported; inputs that must fail."""

from __future__ import annotations

import base64
import re
import xml.etree.ElementTree as ElementTree
from html.parser import HTMLParser
from pathlib import Path

import polars as pl
import pytest
from test_report_aggregate import manifest_frame, write_test_manifest

from datacur.errors import ManifestError, OutputError
from datacur.filtering import filter_manifest_file
from datacur.indexing import index_dataset
from datacur.manifest import new_metadata, read_manifest, read_metadata, write_manifest
from datacur.report import aggregate, default_output, write_report
from datacur.report.html import size
from datacur.synth import synthesize

#: The section ids of a report, in page order; `--compare` adds "compare" before "problems".
SECTIONS = [
    "overview",
    "routes",
    "metrics",
    "scenarios",
    "map",
    "speed",
    "profile",
    "label-changes",
    "expert-style",
    "problems",
]
COMPARE_SECTIONS = [*SECTIONS[:-1], "compare", SECTIONS[-1]]


class Page(HTMLParser):
    """What a test needs from a report: sections (id, heading), images, scripts, external references."""

    def __init__(self, text: str):
        super().__init__()
        self.sections: list[list[str]] = []
        self.images: list[dict[str, str]] = []
        self.scripts = 0
        self.references: list[str] = []
        self._in_h2 = False
        self.feed(text)

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if tag == "section":
            self.sections.append([attrs.get("id", ""), ""])
        elif tag == "h2":
            self._in_h2 = True
        elif tag == "img":
            self.images.append(attrs)
        elif tag == "script":
            self.scripts += 1
            assert "src" not in attrs
        for name in ("src", "href"):
            value = attrs.get(name) or ""
            if value and not value.startswith(("data:", "#")):
                self.references.append(value)

    def handle_endtag(self, tag):
        if tag == "h2":
            self._in_h2 = False

    def handle_data(self, data):
        if self._in_h2 and self.sections:
            self.sections[-1][1] += data


def svg_of(image: dict[str, str]) -> ElementTree.Element:
    prefix = "data:image/svg+xml;base64,"
    assert image["src"].startswith(prefix)
    return ElementTree.fromstring(base64.b64decode(image["src"][len(prefix) :]))


def section_text(text: str, section: str) -> str:
    """The HTML of one section (between its tag and the next section)."""
    start = text.index(f'<section id="{section}">')
    return text[start : text.index("</section>", start)]


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    """A synthesized dataset with faults, its raw, filtered and --keep-all manifests."""
    folder = tmp_path_factory.mktemp("report")
    synthesize(folder / "data", routes=10, seed=3, faults=True, frames=(60, 120))
    raw = folder / "raw.parquet"
    index_dataset([folder / "data"], raw, workers=1)
    filtered, report = filter_manifest_file(raw, folder / "filtered.parquet")
    keep_all, _ = filter_manifest_file(raw, folder / "keep_all.parquet", keep_all=True)
    return {"folder": folder, "raw": raw, "filtered": filtered, "keep_all": keep_all, "filter_report": report}


@pytest.fixture(scope="module")
def compared(dataset):
    """The report of the raw manifest against the filtered one, with the progress steps seen."""
    steps: list[str] = []
    out = dataset["folder"] / "compare.html"
    summary = write_report(dataset["raw"], out, dataset["filtered"], progress=steps.append)
    return summary, out.read_text(encoding="utf-8"), steps


def test_report_has_every_section_and_is_self_contained(compared):
    summary, text, _ = compared
    page = Page(text)
    ids = [section_id for section_id, _ in page.sections]
    assert ids == COMPARE_SECTIONS
    assert [title for _, title in page.sections] == summary.sections
    assert page.scripts == 1  # the inline table-sorting script (no src)
    assert page.references == []  # everything inline: no file, no URL
    assert not re.search(r"url\(|@import|https?://(?!www\.w3\.org)", text.split("<body>")[0])
    assert len(page.images) >= 15
    for image in page.images:
        assert image["alt"]
        root = svg_of(image)
        assert root.tag.endswith("svg")
        assert float(root.get("width").removesuffix("pt")) > 100


def test_summary_matches_the_file(compared, dataset):
    summary, text, _ = compared
    assert summary.path.read_bytes() == text.encode("utf-8")
    assert summary.bytes == len(text.encode("utf-8"))
    assert summary.frames == read_manifest(dataset["raw"]).height
    assert summary.compared_frames == read_manifest(dataset["filtered"]).height
    assert summary.seconds > 0


def test_progress_names_each_step(compared):
    _, _, steps = compared
    assert steps[0] == "reading raw.parquet"
    assert "reading filtered.parquet" in steps
    for step in ("routes", "label changes", "speed labels", "comparison", "data problems"):
        assert step in steps
    assert steps[-1] == "writing compare.html"


def test_overview_numbers(compared, dataset):
    _, text, _ = compared
    frame = read_manifest(dataset["raw"])
    overview = section_text(text, "overview")
    valid = int(frame["valid"].sum())
    assert f'<div class="value">{frame.height:,}</div><div class="label">frames</div>' in overview
    assert f'<div class="value">{valid:,}</div><div class="label">valid frames</div>' in overview
    assert (
        f'<div class="value">{frame.height - valid:,}</div><div class="label">invalid frames</div>'
        in overview
    )
    assert f"{frame.height / 4 / 3600:,.1f} h" in overview
    total, _, _ = aggregate.route_disk_bytes(read_metadata(dataset["raw"]))  # None before the index wrote it
    assert f'{"unknown" if total is None else size(total)}</div><div class="label">disk footprint' in overview
    assert "<code>index</code>" in overview and "<code>filter</code>" not in overview


def test_routes_section_names_what_tfpp_drops(compared, dataset):
    _, text, _ = compared
    routes = section_text(text, "routes")
    assert "FAILED_" in routes  # the synthetic set has failed folders
    steps = {step.name: step for step in dataset["filter_report"].steps}
    for reason in steps["route-policy"].reasons:
        assert f"<code>{reason}</code>" in routes


def test_compare_section_shows_the_filter_waterfall(compared, dataset):
    _, text, _ = compared
    compare = section_text(text, "compare")
    report = dataset["filter_report"]
    for step in report.steps:
        assert f'<td><code>{step.name}</code></td><td class="num">{step.rows_in:,}</td>' in compare
    assert f'{report.rows_out:,}</div><div class="label">frames after' in compare
    assert f"{report.epoch_factor:.2f}×" in compare
    assert f'<code>label_change</code></td><td class="num">{report.kept_label_change:,}' in compare


def test_problems_section_lists_every_error_kind(compared, dataset):
    _, text, _ = compared
    frame = read_manifest(dataset["raw"])
    problems = section_text(text, "problems")
    kinds = frame.filter(~pl.col("valid"))["error_kind"].unique().to_list()
    assert kinds  # synthesized with faults
    for kind in kinds:
        assert f"<code>{kind}</code>" in problems
    assert "no results.json.gz" in problems or "no frames" in problems


@pytest.mark.parametrize("which", ["filtered", "keep_all"])
def test_filtered_and_keep_all_manifests_alone(dataset, which, tmp_path):
    out = tmp_path / "alone.html"
    summary = write_report(dataset[which], out)
    text = out.read_text(encoding="utf-8")
    assert [section_id for section_id, _ in Page(text).sections] == SECTIONS
    assert summary.compared_frames is None
    changes = section_text(text, "label-changes")
    if which == "filtered":
        assert "keep_reason = label_change" in changes
    else:
        assert "keeps as label changes, keeps for another reason, or drops" in changes
        assert "valid kept frames (kept = true)" in section_text(text, "speed")


def test_default_output_is_beside_the_manifest(tmp_path):
    assert default_output(tmp_path / "raw.parquet") == tmp_path / "raw.report.html"


def test_text_is_escaped(tmp_path):
    frame, metadata = manifest_frame(routes=4, frames=30)
    frame = frame.with_columns(pl.lit("<b>Bad & Co</b>").alias("scenario"))
    write_manifest(frame, tmp_path / "m.parquet", {**metadata, "routes": []})
    write_report(tmp_path / "m.parquet", tmp_path / "r.html")
    text = (tmp_path / "r.html").read_text(encoding="utf-8")
    assert "<b>Bad" not in text
    assert "&lt;b&gt;Bad &amp; Co&lt;/b&gt;" in text


def test_disk_footprint_from_a_bytes_column(tmp_path):
    frame, metadata = manifest_frame(routes=3, frames=20)
    frame = frame.with_columns(pl.lit(1000, pl.Int64).alias("rgb_bytes"))
    write_manifest(frame, tmp_path / "m.parquet", metadata)
    write_report(tmp_path / "m.parquet", tmp_path / "r.html")
    assert '60.0 KB</div><div class="label">disk footprint' in (tmp_path / "r.html").read_text(
        encoding="utf-8"
    )


def test_size_does_not_grow_with_frames(tmp_path):
    """Aggregated before plotting: 10x the routes gives about the same file."""
    sizes = []
    for routes in (12, 120):
        write_test_manifest(tmp_path / f"m{routes}.parquet", routes=routes, frames=60)
        sizes.append(write_report(tmp_path / f"m{routes}.parquet", tmp_path / f"r{routes}.html").bytes)
    assert sizes[1] < 1.3 * sizes[0]
    assert sizes[1] < 5_000_000


def test_manifest_without_checkpoints_skips_the_label_change_test(tmp_path):
    frame, metadata = manifest_frame(routes=3, frames=20)
    write_manifest(frame.drop("checkpoints"), tmp_path / "m.parquet", metadata)
    write_report(tmp_path / "m.parquet", tmp_path / "r.html")
    changes = section_text((tmp_path / "r.html").read_text(encoding="utf-8"), "label-changes")
    assert "needs the checkpoints column" in changes


# --- bad inputs ---------------------------------------------------------------------------------


def test_not_a_manifest(tmp_path):
    (tmp_path / "x.parquet").write_text("not parquet")
    with pytest.raises(ManifestError, match="not a Parquet file"):
        write_report(tmp_path / "x.parquet", tmp_path / "r.html")
    pl.DataFrame({"a": [1]}).write_parquet(tmp_path / "plain.parquet")
    with pytest.raises(ManifestError, match="without datacur metadata"):
        write_report(tmp_path / "plain.parquet", tmp_path / "r.html")
    assert not (tmp_path / "r.html").exists()


def test_missing_columns_are_named(tmp_path):
    frame, metadata = manifest_frame(routes=2, frames=10)
    write_manifest(frame.drop("target_speed", "brake"), tmp_path / "m.parquet", metadata)
    with pytest.raises(ManifestError, match="target_speed, brake"):
        write_report(tmp_path / "m.parquet", tmp_path / "r.html")


def test_empty_manifest(tmp_path):
    frame, metadata = manifest_frame(routes=2, frames=10)
    write_manifest(frame.head(0), tmp_path / "m.parquet", metadata)
    with pytest.raises(ManifestError, match="no rows"):
        write_report(tmp_path / "m.parquet", tmp_path / "r.html")


def test_unwritable_output_leaves_nothing(tmp_path):
    manifest = write_test_manifest(tmp_path / "m.parquet", routes=2, frames=10)
    with pytest.raises(OutputError, match="it is a folder"):
        write_report(manifest, tmp_path)
    (tmp_path / "file").write_text("")
    with pytest.raises(OutputError, match="file is a file, not a folder"):
        write_report(manifest, tmp_path / "file" / "r.html")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file", "m.parquet"]
    assert write_report(manifest, tmp_path / "missing" / "r.html").path.is_file()  # folders created


def test_failure_keeps_an_existing_report(tmp_path):
    manifest = write_test_manifest(tmp_path / "m.parquet", routes=2, frames=10)
    out = tmp_path / "r.html"
    write_report(manifest, out)
    previous = out.read_bytes()
    (tmp_path / "bad.parquet").write_text("x")
    with pytest.raises(ManifestError):
        write_report(manifest, out, compare_path=tmp_path / "bad.parquet")
    assert out.read_bytes() == previous
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.parquet", "m.parquet", "r.html"]


def test_a_manifest_with_only_invalid_frames(tmp_path):
    frame, metadata = manifest_frame(routes=2, frames=10)
    frame = frame.with_columns(pl.lit(False).alias("valid"), pl.lit("missing_file").alias("error_kind"))
    write_manifest(frame, tmp_path / "m.parquet", new_metadata("pdm-lite", ["/d"], 4.0, [], []))
    summary = write_report(tmp_path / "m.parquet", tmp_path / "r.html")
    text = Path(summary.path).read_text(encoding="utf-8")
    assert "no valid frames, so there are no labels" in text
    assert "The metadata records no lineage." in text


def test_compare_with_a_keep_all_manifest_counts_its_kept_frames(dataset, tmp_path):
    """The summary line and the page agree: a --keep-all manifest's frames after are its kept rows."""
    from click.testing import CliRunner

    from datacur.cli import cli

    keep_all = read_manifest(dataset["keep_all"])
    kept = int(keep_all["kept"].sum())
    assert kept == read_manifest(dataset["filtered"]).height < keep_all.height
    out = tmp_path / "r.html"
    summary = write_report(dataset["raw"], out, dataset["keep_all"])
    assert summary.compared_frames == kept
    compare = section_text(out.read_text(encoding="utf-8"), "compare")
    assert f'<div class="value">{kept:,}</div><div class="label">frames after' in compare
    args = ["report", str(dataset["raw"]), "--compare", str(dataset["keep_all"]), "-o", str(out)]
    result = CliRunner().invoke(cli, args)
    assert result.exit_code == 0, result.output
    assert f" frames against {kept:,} kept, {len(summary.sections)} sections" in result.output


def routes_drop_table(text: str) -> dict[str, int]:
    """The Routes section's tfpp table: reason -> frames."""
    routes = section_text(text, "routes")
    rows = {
        reason: int(frames.replace(",", ""))
        for reason, frames in re.findall(
            r'<tr><td><code>(\w+)</code></td><td class="num">[\d,]+</td><td class="num">([\d,]+)</td>', routes
        )
    }
    return {reason: frames for reason, frames in rows.items() if frames}


def test_routes_table_agrees_with_the_filter_waterfall(tmp_path):
    """Frames per tfpp reason are the route-policy step's numbers; the invalid frames are said apart."""
    manifest = write_test_manifest(tmp_path / "m.parquet", routes=15, frames=60, invalid_share=0.1)
    filtered, report = filter_manifest_file(manifest, tmp_path / "f.parquet")
    write_report(manifest, tmp_path / "r.html", filtered)
    text = (tmp_path / "r.html").read_text(encoding="utf-8")
    step = next(s for s in report.steps if s.name == "route-policy")
    assert routes_drop_table(text) == {rule: n for rule, n in step.reasons.items() if n}
    assert f'{step.dropped:,}</div><div class="label">valid frames in those routes' in text
    keep_all, _ = filter_manifest_file(manifest, tmp_path / "k.parquet", keep_all=True)
    frame = read_manifest(keep_all)
    routes = frame.filter(pl.col("drop_reason") == "route-policy")["route"].unique()
    dropped = frame.filter(pl.col("route").is_in(routes.implode()))
    invalid = int((~dropped["valid"]).sum())
    assert invalid > 0  # the difference the note explains
    assert (
        f"These routes also hold {invalid:,} invalid frames ({dropped.height:,} frames in all); the filter counts those under its valid step"
        in text
    )
    compare = section_text(text, "compare")
    assert (
        f'<td><code>route-policy</code></td><td class="num">{step.rows_in:,}</td><td class="num">{step.dropped:,}'
        in compare
    )


def test_scenarios_with_nothing_kept_name_the_main_drop_reason(compared, dataset):
    _, text, _ = compared
    keep_all = read_manifest(dataset["keep_all"])
    per_scenario = keep_all.group_by("scenario").agg(pl.col("kept").sum())
    empty = per_scenario.filter(pl.col("kept") == 0)["scenario"].to_list()
    assert empty  # the synthetic set has scenarios whose only routes the route policy drops
    compare = section_text(text, "compare")
    chart = next(
        base64.b64decode(image["src"].split(",", 1)[1]).decode("utf-8")
        for image in Page(compare).images
        if image["alt"].startswith("Kept fraction per scenario")
    )
    labels = re.findall(r"<!-- (.*?) -->", chart)  # matplotlib writes each text as a comment
    for scenario in empty:
        rows = keep_all.filter(pl.col("scenario") == scenario)
        top = rows.group_by("drop_reason", "drop_rule").len().sort("len", descending=True).row(0)
        assert top[0] == "route-policy" or top[0] == "valid"
        if top[2] == rows.height:
            expected = f"0.0% · dropped by {top[0]} ({top[1]})"
        else:
            expected = (
                f"0.0% · dropped mostly by {top[0]} ({top[1]}): {top[2] / rows.height:.0%} of its frames"
            )
        assert any(label.startswith(expected) for label in labels), (expected, labels)
    assert sum("dropped" in label for label in labels) == len(empty)  # only those scenarios


def test_the_scenario_table_is_not_in_a_scroll_box_and_prints_in_full(compared):
    _, text, _ = compared
    scenarios = section_text(text, "scenarios")
    assert "<table" in scenarios and 'class="scroll"' not in scenarios
    style = text.split("<style>", 1)[1].split("</style>", 1)[0]
    printed = re.search(r"@media print \{(.*)\}", style, flags=re.S)
    assert printed and re.search(r"\.scroll \{[^}]*max-height: none[^}]*overflow: visible", printed.group(1))


def disk_card(tmp_path, routes: list[dict]) -> str:
    """The overview's disk footprint card (value and label) of a manifest with these metadata routes."""
    tmp_path.mkdir(exist_ok=True)
    frame, metadata = manifest_frame(routes=3, frames=20)
    write_manifest(frame, tmp_path / "m.parquet", {**metadata, "routes": routes})
    write_report(tmp_path / "m.parquet", tmp_path / "r.html")
    overview = section_text((tmp_path / "r.html").read_text(encoding="utf-8"), "overview")
    value, label = re.search(
        r'<div class="value">([^<]*)</div><div class="label">(disk footprint[^<]*)</div>', overview
    ).groups()
    return f"{value} | {label}"


def test_disk_footprint_sums_the_routes_disk_bytes(tmp_path):
    from datacur import __version__

    _, metadata = manifest_frame(routes=3, frames=20)
    entries = metadata["routes"]  # 3 routes with frames and an empty FAILED_ folder
    sizes = [1_200_000_000, 350_000_000, 2_000_000, 0]
    measured = [{**e, "disk_bytes": n} for e, n in zip(entries, sizes, strict=True)]
    assert disk_card(tmp_path / "all", measured) == "1.6 GB | disk footprint"
    assert disk_card(tmp_path / "mb", [{**e, "disk_bytes": 2_500_000} for e in entries]) == (
        "10.0 MB | disk footprint"
    )
    again = f"re-index with datacur &gt;= {__version__}"
    assert disk_card(tmp_path / "none", entries) == f"unknown | disk footprint ({again})"
    partly = [*measured[:2], *entries[2:]]
    assert disk_card(tmp_path / "part", partly) == (
        f"≥ 1.6 GB | disk footprint (2 of 4 routes measured; {again})"
    )


def test_the_filters_warnings_are_shown_where_the_filter_is_described(dataset, compared, tmp_path):
    again, report = filter_manifest_file(dataset["filtered"], tmp_path / "again.parquet")
    [warning] = report.warnings
    shown = f'<p class="warn">When it ran, the filter warned: {warning}</p>'
    write_report(dataset["raw"], tmp_path / "compare.html", again)
    text = (tmp_path / "compare.html").read_text(encoding="utf-8")
    assert shown in section_text(text, "compare") and shown not in section_text(text, "label-changes")
    write_report(again, tmp_path / "alone.html")
    assert shown in section_text((tmp_path / "alone.html").read_text(encoding="utf-8"), "label-changes")
    assert 'class="warn"' not in compared[1]  # the first filtering warned about nothing
