"""The filter chain: spec parsing, typed parameters, the default recipe, drop / keep reasons, the
report, third-party plugins, and properties (order, subsets, seeds, monotonic thresholds)."""

import json
import math
import sys

import numpy as np
import polars as pl
import pytest
from factories import ROUTE, manifest, route_rows

from datacur import plugins
from datacur.errors import ManifestError, PluginError
from datacur.filtering import (
    OUTPUT_COLUMNS,
    RECIPE_FILTERS,
    Step,
    build_chain,
    default_filters,
    filter_manifest,
    format_waterfall,
)
from datacur.filters.base import Filter, FilterResult
from datacur.params import Param, parse_params, parse_spec
from datacur.plugins import FILTERS

# --- specs and parameters ------------------------------------------------------------------------


def test_parse_spec():
    assert parse_spec("valid") == ("valid", {})
    assert parse_spec("label-change:") == ("label-change", {})
    assert parse_spec("label-change:keep-random=0.2,angle_threshold=1") == (
        "label-change",
        {"keep_random": "0.2", "angle_threshold": "1"},
    )
    assert parse_spec("towns:include=Town12,Town13,exclude=Town01") == (
        "towns",
        {"include": ["Town12", "Town13"], "exclude": "Town01"},
    )


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        (":a=1", "expected NAME"),
        ("x:a=1,a=2", "given twice"),
        ("x:a", "expected key=value"),
        ("x:=1", "empty parameter name"),
        ("x:a=1,,b=2", "expected key=value"),
    ],
)
def test_bad_specs(spec, message):
    with pytest.raises(PluginError, match=message):
        parse_spec(spec)


PARAMS = (
    Param("f", "float", 0.5, minimum=0.0, maximum=1.0),
    Param("i", "int", 3, minimum=1),
    Param("b", "bool", True),
    Param("s", "str", "a", choices=("a", "b")),
    Param("names", "list[str]", ()),
    Param("numbers", "list[int]", ()),
)


def test_parse_params_types_and_defaults():
    assert parse_params(PARAMS, {}, "t", kind="filter") == {
        "f": 0.5,
        "i": 3,
        "b": True,
        "s": "a",
        "names": [],
        "numbers": [],
    }
    got = parse_params(
        PARAMS,
        {"f": "1", "i": "7", "b": "off", "s": "b", "names": "x,y", "numbers": ["1", "2"]},
        "t",
        kind="filter",
    )
    assert got == {"f": 1.0, "i": 7, "b": False, "s": "b", "names": ["x", "y"], "numbers": [1, 2]}
    assert parse_params(PARAMS, {"f": 0, "b": False, "numbers": [4]}, "t", kind="filter")["f"] == 0.0


@pytest.mark.parametrize(
    ("raw", "message"),
    [
        ({"g": "1"}, r"filter 't' has no parameter 'g' \(parameters: f, i, b, s, names, numbers\)"),
        ({"f": "abc"}, "expected a number"),
        ({"f": "nan"}, "expected a finite number"),
        ({"f": "inf"}, "expected a finite number"),
        ({"f": "1.5"}, "above the maximum"),
        ({"f": "-0.1"}, "below the minimum"),
        ({"f": True}, "expected a number"),
        ({"i": "1.5"}, "expected an integer"),
        ({"i": "0"}, "below the minimum"),
        ({"b": "maybe"}, "expected true or false"),
        ({"s": "c"}, "expected one of a, b"),
        ({"f": ["1", "2"]}, "expected one value"),
        ({"names": "x,,y"}, "empty list item"),
        ({"numbers": "1,x"}, "expected an integer"),
    ],
)
def test_bad_parameters(raw, message):
    with pytest.raises(PluginError, match=message):
        parse_params(PARAMS, raw, "t", kind="filter")


def test_default_chain_is_the_papers_recipe():
    steps = build_chain()
    assert [(s.name, s.params) for s in steps] == [
        ("valid", {}),
        ("route-policy", {"policy": "tfpp"}),
        ("skip-first", {"frames": 10}),
        (
            "label-change",
            {
                "speed_threshold": 0.1,
                "angle_threshold": 0.5,
                "checkpoints": 10,
                "brake_as_zero": True,
                "keep_random": 0.14,
            },
        ),
    ]
    assert build_chain(default_filters()) == steps
    assert build_chain(["recipe"]) == steps


def test_recipe_options_set_the_matching_filter():
    assert default_filters() == [(name, {}) for name in RECIPE_FILTERS]
    chain = default_filters(keep_random=0.2, skip_first=5, route_policy="all")
    assert chain[1:] == [
        ("route-policy", {"policy": "all"}),
        ("skip-first", {"frames": 5}),
        ("label-change", {"keep_random": 0.2}),
    ]
    with pytest.raises(PluginError, match="the recipe has no option 'keep'"):
        default_filters(keep=0.2)


def test_recipe_entry_expands_in_a_chain():
    steps = build_chain(["recipe:keep_random=0.3,speed-threshold=1", "towns:exclude=Town13"])
    assert [s.name for s in steps] == [*RECIPE_FILTERS, "towns"]
    assert steps[3].params["keep_random"] == 0.3 and steps[3].params["speed_threshold"] == 1.0
    assert build_chain([("recipe", {})]) == build_chain()
    with pytest.raises(PluginError, match="above the maximum"):
        build_chain(["recipe:keep_random=3"])


def test_build_chain_entries():
    steps = build_chain(["towns:exclude=Town13", ("stride", {"step": 4}), ("valid", None)])
    assert [(s.name, s.params) for s in steps] == [
        ("towns", {"include": [], "exclude": ["Town13"], "strict": True}),
        ("stride", {"step": 4, "offset": 0}),
        ("valid", {}),
    ]
    assert build_chain(steps) == steps
    with pytest.raises(PluginError, match="Did you mean 'label-change'"):
        build_chain(["lable-change"])
    with pytest.raises(PluginError, match="Known filters: drivelm-keyframes, drivelm-routes, "):
        build_chain(["nothing"])
    with pytest.raises(PluginError, match="bad filter"):
        build_chain([42])


# --- the chain on hand-built routes --------------------------------------------------------------


def recipe_frame() -> pl.DataFrame:
    good = route_rows(
        frames=14,
        valid={5: False},
        target_speed={10: 8.0, 11: 8.0, 12: 8.0, 13: 2.0},
    )
    return manifest(
        good,
        route_rows("Accident/FAILED_Town12_Rep0_x", frames=3),
        route_rows(
            "Accident/Town12_Rep0_collided",
            frames=12,
            route_status="Completed",
            route_score=50.0,
            num_infractions=1,
        ),
    )


def test_recipe_golden():
    frame = recipe_frame()
    out, report = filter_manifest(
        frame, [*default_filters(keep_random=0.0)[:3], default_filters(keep_random=0.0)[3]]
    )
    # Frame 10 compares with frame 9 (dropped by skip-first): 5 -> 8 m/s, a label change; 11, 12
    # repeat 8 m/s; 13 drops to 2 m/s.
    assert out.select("route", "frame", "keep_reason").rows() == [
        (ROUTE, 10, "label_change"),
        (ROUTE, 13, "label_change"),
    ]
    assert out.columns == [*frame.columns, "keep_reason"]
    assert [(s.name, s.rows_in, s.dropped, s.reasons) for s in report.steps] == [
        ("valid", 29, 1, {"invalid": 1}),
        ("route-policy", 28, 15, {"infractions": 12, "failed_folder": 3}),
        ("skip-first", 13, 9, {"skip_window": 9}),
        ("label-change", 4, 2, {"redundant": 2}),
    ]
    assert (report.rows_in, report.rows_out, report.baseline_rows) == (29, 2, 4)
    assert (report.kept_label_change, report.kept_random) == (2, 0)
    assert report.fraction == 2 / 29 and report.epoch_factor == 2.0
    assert json.loads(json.dumps(report.to_dict()))["steps"][1]["rows_out"] == 13


def test_keep_all_has_every_row_and_the_first_dropping_filter():
    frame = recipe_frame()
    out, report = filter_manifest(frame, default_filters(keep_random=0.0), keep_all=True)
    assert out.height == frame.height and out.columns == [
        *frame.columns,
        "kept",
        "keep_reason",
        "drop_reason",
        "drop_rule",
    ]
    assert out.select("route", "frame").equals(frame.select("route", "frame"))
    good = out.filter(pl.col("route") == ROUTE)
    assert good["drop_reason"].to_list() == ["skip-first"] * 5 + ["valid"] + ["skip-first"] * 4 + [
        None,
        "label-change",
        "label-change",
        None,
    ]
    assert good["kept"].to_list() == [r is None for r in good["drop_reason"]]
    assert good["keep_reason"].to_list()[10:] == ["label_change", None, None, "label_change"]
    assert set(out.filter(pl.col("route").str.contains("FAILED"))["drop_rule"]) == {"failed_folder"}
    assert out["kept"].sum() == report.rows_out


def test_random_retention_in_the_recipe():
    frame = manifest(route_rows(frames=400))
    out, report = filter_manifest(frame, seed=3)
    assert report.kept_label_change == 0 and report.kept_random == out.height
    assert abs(out.height - 0.14 * 390) < 4 * math.sqrt(390 * 0.14 * 0.86)
    assert set(out["keep_reason"]) == {"random"}
    again, _ = filter_manifest(frame, seed=3)
    assert again.equals(out)


def test_keep_reason_is_passed_without_a_reason_giving_filter():
    out, report = filter_manifest(manifest(route_rows(frames=4)), ["stride"])
    assert out["keep_reason"].to_list() == ["passed", "passed"]
    assert report.keep_reasons == {"passed": 2} and report.epoch_factor == 2.0


def test_scalar_results_are_broadcast():
    frame = manifest(route_rows(frames=3))
    out, report = filter_manifest(frame, ["route-policy:policy=all"])
    assert out.height == 3 and report.steps[0].dropped == 0
    nothing = Filter("nothing", "drops all", lambda f, p, s: FilterResult(keep=pl.lit(False), reason="no"))
    out, report = filter_manifest(frame, [Step("nothing", nothing, {})], keep_all=True)
    assert out["drop_rule"].to_list() == ["no"] * 3 and report.rows_out == 0


def test_equal_counts_are_listed_by_name_on_every_run():
    """group_by's order is arbitrary: the waterfall's reasons with equal counts come by name."""
    frame = manifest(route_rows(frames=40))
    names = ["zeta", "alpha", "mid", "beta"]

    def by_frame(f, p, s):
        index = f["frame"].to_numpy() % 8
        reason = pl.Series([names[i % 4] for i in index])
        keep = index >= 4
        return FilterResult(keep=keep, reason=reason, keep_reason=pl.Series([names[i % 4] for i in index]))

    step = Step("four", Filter("four", "four reasons alike", by_frame), {})
    for _ in range(10):
        _, report = filter_manifest(frame, [step])
        assert list(report.steps[0].reasons) == ["alpha", "beta", "mid", "zeta"]
        assert list(report.keep_reasons) == ["alpha", "beta", "mid", "zeta"]


def test_empty_chain_keeps_everything():
    frame = manifest(route_rows(frames=3))
    out, report = filter_manifest(frame, [])
    assert out.height == 3 and report.steps == [] and report.fraction == 1.0


def test_empty_manifest():
    out, report = filter_manifest(manifest(route_rows(frames=0)))
    assert out.height == 0 and report.fraction is None and report.epoch_factor is None
    assert "rows in" in format_waterfall(report)


def test_refiltering_replaces_the_output_columns():
    frame = manifest(route_rows(frames=20))
    first, _ = filter_manifest(frame, keep_all=True)
    second, report = filter_manifest(first, ["valid"], keep_all=True)
    assert second.columns == first.columns and second["kept"].all() and report.rows_out == 20
    plain, _ = filter_manifest(first, ["valid"])
    assert plain.columns == [*frame.columns, "keep_reason"]


def test_missing_columns_are_checked_before_any_filter_runs():
    frame = manifest(route_rows(frames=3)).drop("checkpoints", "route_score")
    with pytest.raises(ManifestError, match="filter 'route-policy' needs column\\(s\\) route_score"):
        filter_manifest(frame)
    with pytest.raises(ManifestError, match="filter 'label-change' needs column\\(s\\) checkpoints"):
        filter_manifest(frame, ["valid", "label-change"])
    out, _ = filter_manifest(frame, ["valid", "skip-first"])  # these need neither column
    assert out.height == 0


def test_format_waterfall_lists_every_step():
    _, report = filter_manifest(recipe_frame(), seed=0)
    text = format_waterfall(report)
    for word in (
        "rows in",
        "valid",
        "route-policy",
        "skip-first",
        "label-change",
        "rows out",
        "epoch factor",
    ):
        assert word in text
    assert "kept by label change" in text
    assert "failed_folder 3" in text


def test_output_columns_constant():
    assert set(OUTPUT_COLUMNS) == {"kept", "keep_reason", "drop_reason", "drop_rule"}


# --- third-party filters -------------------------------------------------------------------------

PLUGIN_SOURCE = """
import numpy as np
import polars as pl
from datacur.filters.base import Filter, FilterResult, Param


def apply(frame, params, seed):
    even = (frame["frame"].to_numpy() % params["every"]) == 0
    return FilterResult(keep=even, reason=pl.Series(["odd"] * frame.height), keep_reason="even")


FILTER = Filter(
    name="every-nth",
    description="keep frames whose index is a multiple of `every`",
    apply=apply,
    params=(Param("every", "int", 2, minimum=1),),
    columns=("frame",),
)
"""


@pytest.fixture
def third_party(tmp_path, monkeypatch):
    """A plugin package on sys.path registered by its own dist-info, like a pip-installed one."""
    (tmp_path / "thirdparty_every_nth.py").write_text(PLUGIN_SOURCE)
    info = tmp_path / "thirdparty_every_nth-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: thirdparty-every-nth\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[datacur.filters]\nevery-nth = thirdparty_every_nth:FILTER\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    plugins._entry_points.cache_clear()
    yield "every-nth"
    plugins._entry_points.cache_clear()
    sys.modules.pop("thirdparty_every_nth", None)


def test_a_third_party_filter_plugs_in_by_entry_point(third_party):
    assert third_party in plugins.plugin_names(FILTERS)
    out, report = filter_manifest(
        manifest(route_rows(frames=7)), ["valid", "every-nth:every=3"], keep_all=True
    )
    assert out.filter("kept")["frame"].to_list() == [0, 3, 6]
    assert set(out.filter("kept")["keep_reason"]) == {"even"}
    assert set(out.filter(~pl.col("kept"))["drop_rule"]) == {"odd"}
    assert report.steps[1].reasons == {"odd": 4}
    with pytest.raises(PluginError, match="has no parameter 'step'"):
        build_chain(["every-nth:step=3"])


def test_a_filter_object_runs_as_a_step_and_bad_results_are_plugin_errors():
    short = Filter(
        "short", "returns too few rows", lambda f, p, s: FilterResult(keep=np.ones(1, bool), reason="x")
    )
    with pytest.raises(PluginError, match="1 values for 3 rows"):
        filter_manifest(manifest(route_rows(frames=3)), [Step("short", short, {})])
    broken = Filter(
        "broken", "reads a missing column", lambda f, p, s: FilterResult(keep=pl.col("nope"), reason="x")
    )
    with pytest.raises(PluginError, match="filter 'broken' failed"):
        filter_manifest(manifest(route_rows(frames=3)), [Step("broken", broken, {})])


# --- a real indexed dataset ----------------------------------------------------------------------


def test_on_an_indexed_pdm_lite_dataset(tmp_path):
    from factories import results, write_route

    from datacur.indexing import index_dataset
    from datacur.manifest import read_manifest

    root = tmp_path / "data"
    write_route(root, "Accident/Town12_Rep0_1_route0_01_01_00_00_00", frames=14, results=results())
    write_route(root, "Accident/FAILED_Town12_Rep0_2_route1_01_01_00_00_00", frames=3, results=results())
    write_route(root, "Accident/Town13_Rep0_3_route2_01_01_00_00_00", frames=12)  # no results.json.gz
    write_route(
        root,
        "Accident/Town12_Rep1_4_route3_01_01_00_00_00",
        frames=12,
        results=results("Completed", 40.0, red_light=1),
    )
    index_dataset([root], tmp_path / "raw.parquet", workers=1)
    frame = read_manifest(tmp_path / "raw.parquet")
    out, report = filter_manifest(frame, default_filters(keep_random=1.0))
    # The sample frame's labels repeat on every frame: frames 10-13 of the good route are kept at random.
    assert out.select("frame", "keep_reason").rows() == [(f, "random") for f in (10, 11, 12, 13)]
    assert report.steps[1].reasons == {"no_results": 12, "infractions": 12, "failed_folder": 3}
    out, report = filter_manifest(frame, [*default_filters(keep_random=0.0), "towns:exclude=Town12"])
    assert out.height == 0 and report.steps[1].dropped == 27


def test_a_filter_reading_a_column_it_does_not_declare_is_a_plugin_error():
    sneaky = Filter(
        "sneaky",
        "declares valid, reads target_speed",
        lambda f, p, s: FilterResult(keep=f["target_speed"] > 1, reason="slow"),
        columns=("valid",),
    )
    with pytest.raises(PluginError, match="filter 'sneaky' read a column it does not declare"):
        filter_manifest(manifest(route_rows(frames=3)), [Step("sneaky", sneaky, {})])


# --- from a file, streamed -----------------------------------------------------------------------


@pytest.mark.skipif(sys.platform == "win32", reason="RLIMIT_FSIZE is POSIX")
def test_a_write_that_fails_mid_stream_leaves_the_old_output(tmp_path):
    """A real failed write: `datacur filter` in a process that may not write files over 64 kB
    (RLIMIT_FSIZE, SIGXFSZ ignored: the write fails with EFBIG, as on a full disk)."""
    import resource
    import signal
    import subprocess

    from factories import synthetic, write

    from datacur import filtering

    path = write(synthetic(routes=6, frames=400, seed=3), tmp_path / "raw.parquet")
    out = tmp_path / "out.parquet"
    small = write(synthetic(routes=1, frames=20, seed=3), tmp_path / "small.parquet")
    filtering.filter_manifest_file(small, out)  # an old output, smaller than the limit
    before = out.read_bytes()
    limit = 64 * 1024
    assert path.stat().st_size > limit > len(before)

    def small_files() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    run = subprocess.run(
        [sys.executable, "-m", "datacur", "filter", str(path), "-o", str(out), "--keep-all"],
        capture_output=True,
        text=True,
        preexec_fn=small_files,
    )
    assert run.returncode == 1, run.stderr
    assert run.stderr.startswith(f"error: cannot write {out}: File too large"), run.stderr
    assert "Traceback" not in run.stderr
    assert out.read_bytes() == before  # the old output kept
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.parquet", "raw.parquet", "small.parquet"]


@pytest.mark.parametrize("keep_all", [False, True])
@pytest.mark.parametrize(
    "chain", [None, ["route-policy:policy=all"], ["recipe", "towns:exclude=Town13", "stride:step=2"]]
)
def test_a_file_is_streamed_in_batches_to_the_same_result_as_in_memory(
    tmp_path, monkeypatch, chain, keep_all
):
    from factories import synthetic, write

    from datacur import filtering
    from datacur.manifest import read_manifest

    path = write(synthetic(routes=6, frames=40, seed=3), tmp_path / "raw.parquet")
    out, report = filtering.filter_manifest_file(
        path, tmp_path / "out.parquet", chain, seed=4, keep_all=keep_all
    )
    expected, expected_report = filter_manifest(read_manifest(path), chain, seed=4, keep_all=keep_all)
    assert read_manifest(out).equals(expected)
    assert report == expected_report
    if chain == ["route-policy:policy=all"]:  # declares no columns: still every row
        assert report.rows_out == report.rows_in == read_manifest(path).height


@pytest.mark.parametrize("keep_all", [False, True])
def test_a_filter_that_reads_every_column_writes_the_same_file(tmp_path, keep_all):
    # every input column is then carried from the decisions' read: none is scanned again
    from factories import synthetic, write

    from datacur import filtering
    from datacur.manifest import read_manifest

    path = write(synthetic(routes=4, frames=30, seed=5), tmp_path / "raw.parquet")
    names = read_manifest(path).columns

    def even(frame, params, seed):
        return FilterResult(keep=pl.col("frame") % 2 == 0, reason="odd")

    chain = ["valid", Step("even", Filter("even", "even frames", even, columns=lambda params: names), {})]
    out, report = filtering.filter_manifest_file(path, tmp_path / "out.parquet", chain, keep_all=keep_all)
    expected, expected_report = filter_manifest(read_manifest(path), chain, keep_all=keep_all)
    assert read_manifest(out).equals(expected)
    assert report.rows_out == expected_report.rows_out == read_manifest(path).height // 2


def test_a_filters_warning_is_reported_with_its_name_and_kept_in_the_report():
    def wary(frame, params, seed):
        return FilterResult(keep=pl.lit(True), reason="x", warning="the speeds look like km/h")

    _, report = filter_manifest(
        manifest(route_rows(frames=3)), ["valid", Step("wary", Filter("wary", "warns", wary), {})]
    )
    assert report.warnings == ("wary: the speeds look like km/h",)
    assert report.to_dict()["warnings"] == ["wary: the speeds look like km/h"]
    _, quiet = filter_manifest(manifest(route_rows(frames=3)))
    assert quiet.warnings == () and quiet.to_dict()["warnings"] == []


@pytest.mark.parametrize("rows", ["as many rows", "more rows"])
@pytest.mark.parametrize("how", ["replaced", "rewritten in place"])
def test_an_input_that_changes_while_it_is_filtered_writes_nothing(tmp_path, monkeypatch, how, rows):
    # The manifest is read twice (the filters' columns, then the rest for the output); another
    # process re-indexing it in between would pair its rows with the other file's decisions.
    import os

    from factories import synthetic, write

    from datacur import filtering

    raw = synthetic(routes=4, frames=30, seed=5)
    path = write(raw, tmp_path / "raw.parquet")
    changed = raw.reverse() if rows == "as many rows" else synthetic(routes=5, frames=30, seed=6)
    other = write(changed, tmp_path / "other.parquet")
    target = tmp_path / "out.parquet"
    filtering.filter_manifest_file(path, target)  # an earlier output, to be kept
    before = target.read_bytes()
    decide = filtering.filter_manifest

    def decide_then_reindex(*args, **kwargs):
        decided = decide(*args, **kwargs)
        if how == "replaced":
            os.replace(other, path)
        else:
            path.write_bytes(other.read_bytes())
        return decided

    monkeypatch.setattr(filtering, "filter_manifest", decide_then_reindex)
    with pytest.raises(ManifestError, match="changed while it was being filtered"):
        filtering.filter_manifest_file(path, target)
    assert target.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        {"raw.parquet", "out.parquet"} | ({"other.parquet"} if how != "replaced" else set())
    )
