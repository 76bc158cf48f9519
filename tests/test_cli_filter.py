"""`datacur filter`: every option, the output files and their lineage, and every bad input."""

import polars as pl
import pytest
from click.testing import CliRunner
from conftest import check_manifest
from factories import damage, manifest, route_rows, synthetic, write

from datacur.cli import cli
from datacur.cli.filter import filter_command
from datacur.filtering import RECIPE_OPTIONS
from datacur.manifest import read_manifest, read_metadata
from datacur.plugins import FILTERS, load_plugin


def run(*args: str):
    return CliRunner().invoke(cli, ["filter", *map(str, args)])


@pytest.fixture
def raw(tmp_path):
    return write(synthetic(routes=12, frames=120, seed=5), tmp_path / "raw.parquet")


def kept(path) -> pl.DataFrame:
    return read_manifest(path).select("route", "frame", "keep_reason")


def test_defaults_write_beside_the_input_and_print_the_waterfall(raw):
    result = run(raw)
    assert result.exit_code == 0, result.output
    out = raw.with_name("raw.filtered.parquet")
    check_manifest(out, "--filtered")
    for line in (
        "rows in",
        "- valid",
        "- route-policy",
        "- skip-first",
        "- label-change",
        "kept by label change",
    ):
        assert line in result.output
    assert "kept at random" in result.output and "epoch factor" in result.output
    assert result.output.strip().endswith(f"wrote {out}")
    frame = read_manifest(out)
    assert set(frame["keep_reason"]) == {"label_change", "random"}
    assert "kept" not in frame.columns and "drop_reason" not in frame.columns
    before, after = read_metadata(raw), read_metadata(out)
    assert after["lineage"][:-1] == before["lineage"] and after["routes"] == before["routes"]
    step = after["lineage"][-1]
    assert step["command"] == "filter" and step["rows_in"] == read_manifest(raw).height
    assert step["rows_out"] == frame.height == step["kept"]
    assert [f["name"] for f in step["parameters"]["filters"]] == [
        "valid",
        "route-policy",
        "skip-first",
        "label-change",
    ]
    assert step["parameters"]["seed"] == 0
    assert [s["rows_in"] - s["dropped"] for s in step["steps"]] == [s["rows_out"] for s in step["steps"]]
    assert step["steps"][-1]["rows_out"] == frame.height
    assert step["kept_label_change"] + step["kept_random"] == frame.height


def test_output_option_and_keep_all(raw, tmp_path):
    result = run(raw, "-o", tmp_path / "sub" / "all.parquet", "--keep-all")
    assert result.exit_code == 0, result.output
    out = tmp_path / "sub" / "all.parquet"
    check_manifest(out, "--filtered", "--keep-all")
    frame, source = read_manifest(out), read_manifest(raw)
    assert frame.height == source.height
    assert frame.filter(pl.col("kept"))["drop_reason"].null_count() == frame["kept"].sum()
    assert frame.filter(~pl.col("kept"))["keep_reason"].null_count() == (~frame["kept"]).sum()
    assert read_metadata(out)["lineage"][-1]["parameters"]["keep_all"] is True
    kept_line = next(line for line in result.output.splitlines() if line.startswith("rows kept"))
    assert kept_line.endswith(f"of rows in (all {source.height:,} written, kept marked)")
    assert "rows out" not in result.output
    result = run(raw, "--output", tmp_path / "plain.parquet")
    assert result.exit_code == 0
    assert "rows out" in result.output and "rows kept" not in result.output
    assert read_manifest(tmp_path / "plain.parquet").height == frame["kept"].sum()


def test_keep_random_and_seed(raw, tmp_path):
    assert run(raw, "-o", tmp_path / "none.parquet", "--keep-random", "0").exit_code == 0
    assert set(kept(tmp_path / "none.parquet")["keep_reason"]) == {"label_change"}
    assert run(raw, "-o", tmp_path / "s0.parquet", "--keep-random", "0.5").exit_code == 0
    assert run(raw, "-o", tmp_path / "s1.parquet", "--keep-random", "0.5", "--seed", "1").exit_code == 0
    assert run(raw, "-o", tmp_path / "s1b.parquet", "--keep-random", "0.5", "--seed", "1").exit_code == 0
    assert not kept(tmp_path / "s0.parquet").equals(kept(tmp_path / "s1.parquet"))
    assert kept(tmp_path / "s1.parquet").equals(kept(tmp_path / "s1b.parquet"))
    assert read_metadata(tmp_path / "s1.parquet")["lineage"][-1]["parameters"]["seed"] == 1


def test_thresholds(raw, tmp_path):
    counts = {}
    for name, args in {
        "default": [],
        "speed": ["--speed-threshold", "100"],
        "angle": ["--angle-threshold", "100"],
        "both": ["--speed-threshold", "100", "--angle-threshold", "100"],
    }.items():
        result = run(raw, "-o", tmp_path / f"{name}.parquet", "--keep-random", "0", *args)
        assert result.exit_code == 0, result.output
        counts[name] = kept(tmp_path / f"{name}.parquet").height
    assert counts["both"] < counts["speed"] < counts["default"]
    assert counts["both"] < counts["angle"] < counts["default"]
    params = read_metadata(tmp_path / "both.parquet")["lineage"][-1]["parameters"]["filters"][3]["params"]
    assert params["speed_threshold"] == params["angle_threshold"] == 100.0


def test_skip_first_and_route_policy(raw, tmp_path):
    assert (
        run(
            raw,
            "-o",
            tmp_path / "a.parquet",
            "--skip-first",
            "0",
            "--route-policy",
            "all",
            "--keep-random",
            "1",
        ).exit_code
        == 0
    )
    frame = read_manifest(tmp_path / "a.parquet")
    assert frame["frame"].min() == 0 and frame.height == read_manifest(raw)["valid"].sum()
    assert (
        run(raw, "-o", tmp_path / "b.parquet", "--skip-first", "50", "--route-policy", "perfect").exit_code
        == 0
    )
    frame = read_manifest(tmp_path / "b.parquet")
    assert frame["frame"].min() >= 50 and set(frame["route_status"]) == {"Perfect"}
    assert run(raw, "-o", tmp_path / "c.parquet", "--route-policy", "completed").exit_code == 0
    assert read_manifest(tmp_path / "c.parquet")["route_completion"].min() == 100.0


def test_filter_chain_is_exactly_the_given_filters(raw, tmp_path):
    out = tmp_path / "chain.parquet"
    result = run(
        raw, "-o", out, "--filter", "towns:exclude=Town13", "--filter", "stride:step=4,offset=1", "--keep-all"
    )
    assert result.exit_code == 0, result.output
    assert "- towns" in result.output and "- stride" in result.output and "- valid" not in result.output
    frame = read_manifest(out).filter("kept")
    assert set(frame["town"]) == {"Town12"} and set(frame["frame"] % 4) == {1}
    assert set(frame["keep_reason"]) == {"passed"}
    dropped = read_manifest(out).filter(~pl.col("kept"))
    assert set(dropped["drop_reason"]) == {"towns", "stride"}
    filters = read_metadata(out)["lineage"][-1]["parameters"]["filters"]
    assert filters == [
        {"name": "towns", "params": {"include": [], "exclude": ["Town13"], "strict": True}},
        {"name": "stride", "params": {"step": 4, "offset": 1}},
    ]


def test_recipe_options_apply_to_the_matching_filter_of_a_chain(raw, tmp_path):
    out = tmp_path / "chain.parquet"
    result = run(
        raw,
        "-o",
        out,
        "--filter",
        "valid",
        "--filter",
        "label-change",
        "--keep-random",
        "0",
        "--angle-threshold",
        "2",
    )
    assert result.exit_code == 0, result.output
    params = read_metadata(out)["lineage"][-1]["parameters"]["filters"][1]["params"]
    assert (
        params["keep_random"] == 0.0 and params["angle_threshold"] == 2.0 and params["speed_threshold"] == 0.1
    )
    assert set(kept(out)["keep_reason"]) == {"label_change"}
    result = run(
        raw,
        "-o",
        out,
        "--filter",
        "skip-first",
        "--skip-first",
        "30",
        "--filter",
        "route-policy",
        "--route-policy",
        "all",
    )
    assert result.exit_code == 0, result.output
    filters = read_metadata(out)["lineage"][-1]["parameters"]["filters"]
    assert filters == [
        {"name": "skip-first", "params": {"frames": 30}},
        {"name": "route-policy", "params": {"policy": "all"}},
    ]


def test_recipe_in_a_chain_with_recipe_options(raw, tmp_path):
    out = tmp_path / "r.parquet"
    result = run(
        raw, "-o", out, "--filter", "recipe", "--filter", "towns:exclude=Town13", "--keep-random", "0.2"
    )
    assert result.exit_code == 0, result.output
    filters = read_metadata(out)["lineage"][-1]["parameters"]["filters"]
    assert [f["name"] for f in filters] == ["valid", "route-policy", "skip-first", "label-change", "towns"]
    assert filters[3]["params"]["keep_random"] == 0.2
    assert set(read_manifest(out)["town"]) == {"Town12"}


def test_option_defaults_are_the_filters_defaults():
    options = {p.name: p.default for p in filter_command.params}
    for option, (name, key) in RECIPE_OPTIONS.items():
        param = next(p for p in load_plugin(FILTERS, name).params if p.name == key)
        assert options[option] == param.default, option


def test_list_filters():
    result = CliRunner().invoke(cli, ["filter", "--list-filters"])
    assert result.exit_code == 0
    for name in (
        "valid",
        "route-policy",
        "skip-first",
        "label-change",
        "towns",
        "scenarios",
        "repetitions",
        "stride",
    ):
        assert f"{name}: " in result.output
    assert "keep_random (float, default 0.14)" in result.output


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--keep-random", "1.5"], "'1.5' is not a finite number between 0.0 and 1.0"),
        (["--speed-threshold", "inf"], "--speed-threshold"),
        (["--filter", "label-change:angle_threshold=inf"], "expected a finite number"),
        (["--keep-random", "nan"], "--keep-random"),
        (["--speed-threshold", "-1"], "--speed-threshold"),
        (["--angle-threshold", "abc"], "'abc' is not a number"),
        (["--seed", "-1"], "--seed"),
        (["--seed", "x"], "--seed"),
        (["--skip-first", "-2"], "--skip-first"),
        (["--route-policy", "best"], "--route-policy"),
        (["--filter", "lable-change"], "Did you mean 'label-change'?"),
        (["--filter", "nothing"], "Known filters: drivelm-keyframes, drivelm-routes, "),
        (["--filter", "label-change:speed=1"], "has no parameter 'speed'"),
        (["--filter", "label-change:keep_random=2"], "above the maximum"),
        (["--filter", "label-change:angle_threshold=abc"], "expected a number"),
        (["--filter", "towns"], "needs include= or exclude="),
        (["--filter", "towns:Town13"], "expected key=value"),
        (["--filter", "towns:exclude=town13"], "exclude='town13' (did you mean 'Town13'?)"),
        (["--filter", "towns:include=Town12,Town99"], "the manifest's towns: Town12, Town13 "),
        (["--filter", "recipe", "--filter", "scenarios:include=scenario1"], "did you mean 'Scenario1'?"),
        (["--filter", "repetitions:exclude=3"], "repetitions not in the manifest: exclude=3;"),
        (["--filter", "recipe:keep=1"], "the recipe has no option 'keep'"),
        (["--filter", "recipe:keep_random=0.2", "--keep-random", "0.3"], "both set keep_random"),
        (["--filter", "valid", "--skip-first", "5"], "no skip-first filter"),
        (["--filter", "label-change:keep_random=0.2", "--keep-random", "0.3"], "both set keep_random"),
    ],
)
def test_bad_options_are_usage_errors(raw, args, message):
    result = run(raw, *args)
    assert result.exit_code == 2, result.output
    assert message in result.output
    assert "Traceback" not in result.output
    assert not raw.with_name("raw.filtered.parquet").exists()


def test_a_town_the_manifest_lacks_is_a_usage_error_with_a_did_you_mean(raw, tmp_path):
    out = tmp_path / "out.parquet"
    result = run(raw, "-o", out, "--filter", "recipe", "--filter", "towns:exclude=town13")
    assert result.exit_code == 2, result.output
    assert result.output.startswith("Usage: cli filter [OPTIONS] MANIFEST")  # CliRunner: prog "cli"
    assert result.output.strip().splitlines()[-1] == (
        "Error: Invalid value for '--filter': filter 'towns': towns not in the manifest: "
        "exclude='town13' (did you mean 'Town13'?); the manifest's towns: Town12, Town13 "
        "(strict=false allows absent towns)"
    )
    assert not out.exists()
    result = run(raw, "-o", out, "--filter", "towns:exclude=town13,strict=false")
    assert result.exit_code == 0, result.output
    assert read_manifest(out).height == read_manifest(raw).height  # nothing withheld, as asked


def test_missing_input_is_a_usage_error(tmp_path):
    result = run(tmp_path / "nope.parquet")
    assert result.exit_code == 2 and "does not exist" in result.output


def test_missing_columns_exit_1_naming_them(tmp_path):
    path = write(
        manifest(route_rows(frames=12)).drop("num_infractions", "infractions_min_speed_infractions"),
        tmp_path / "m.parquet",
    )
    result = run(path)
    assert result.exit_code == 1
    assert result.output.strip() == (
        "error: filter 'route-policy' needs column(s) num_infractions, infractions_min_speed_infractions, "
        "which the manifest lacks; formats without per-route results (e.g. Bench2Drive) need --route-policy all"
    )
    assert not (tmp_path / "m.filtered.parquet").exists()
    assert run(path, "--route-policy", "perfect").exit_code == 0


def test_not_a_manifest_exit_1(tmp_path):
    path = tmp_path / "x.parquet"
    pl.DataFrame({"a": [1]}).write_parquet(path)
    result = run(path)
    assert (
        result.exit_code == 1 and result.output.startswith("error: ") and "datacur metadata" in result.output
    )
    assert len(result.output.strip().splitlines()) == 1


def test_failed_run_leaves_an_existing_output_untouched(raw, tmp_path):
    out = tmp_path / "out.parquet"
    out.write_bytes(b"previous")
    bad = write(manifest(route_rows(frames=3)).drop("checkpoints"), tmp_path / "bad.parquet")
    assert run(bad, "-o", out).exit_code == 1
    assert out.read_bytes() == b"previous"


def test_on_a_synthesized_dataset(make_dataset, tmp_path):
    from datacur.indexing import index_dataset

    root = make_dataset(routes=6, seed=2, faults=True)
    index_dataset([root], tmp_path / "raw.parquet", workers=1)
    result = run(tmp_path / "raw.parquet", "--keep-all")
    assert result.exit_code == 0, result.output
    check_manifest(tmp_path / "raw.filtered.parquet", "--filtered", "--keep-all")
    frame = read_manifest(tmp_path / "raw.filtered.parquet")
    assert frame.filter(~pl.col("valid"))["kept"].sum() == 0
    assert frame.filter(pl.col("frame") < 10)["kept"].sum() == 0


def test_an_empty_manifest_is_written_with_a_warning(raw, tmp_path):
    empty = write(read_manifest(raw).head(0), tmp_path / "empty.parquet")
    out = tmp_path / "out.parquet"
    result = run(empty, "-o", out)
    assert result.exit_code == 0, result.output
    assert result.stderr == f"warning: {empty}: the manifest has no rows; wrote an empty manifest\n"
    assert result.stdout.strip().endswith(f"wrote {out}")
    check_manifest(out, "--filtered")
    assert read_manifest(out).height == 0 and read_metadata(out)["lineage"][-1]["rows_in"] == 0


@pytest.mark.parametrize("keep_all", [False, True])
def test_a_chain_that_keeps_nothing_warns(raw, tmp_path, keep_all):
    out = tmp_path / "out.parquet"
    chain = ["--filter", "towns:include=Town12", "--filter", "towns:exclude=Town12"]
    result = run(raw, "-o", out, *chain, *(["--keep-all"] if keep_all else []))
    assert result.exit_code == 0, result.output
    rows = read_manifest(raw).height
    written = f"all {rows:,} rows with kept = false" if keep_all else "an empty manifest"
    assert result.stderr == (
        f"warning: {raw}: the filters kept none of the manifest's {rows:,} rows; wrote {written}\n"
    )
    assert read_manifest(out).height == (rows if keep_all else 0)


def test_no_warning_when_rows_are_kept(raw, tmp_path):
    result = run(raw, "-o", tmp_path / "out.parquet")
    assert result.exit_code == 0 and result.stderr == ""


def test_filter_weights_and_report_word_an_empty_manifest_alike(raw, tmp_path):
    """filter writes the empty manifest and warns; weights and report refuse (exit 1), same words."""
    empty = write(read_manifest(raw).head(0), tmp_path / "empty.parquet")
    said = {"filter": run(empty, "-o", tmp_path / "out.parquet").stderr}
    for command in ("weights", "report"):
        result = CliRunner().invoke(cli, [command, str(empty), "-o", str(tmp_path / command)])
        assert result.exit_code == 1 and not (tmp_path / command).exists()
        said[command] = result.output
    assert said == {
        "filter": f"warning: {empty}: the manifest has no rows; wrote an empty manifest\n",
        "weights": f"error: {empty}: the manifest has no rows; there is nothing to weight\n",
        "report": f"error: {empty}: the manifest has no rows; there is nothing to report\n",
    }


@pytest.mark.parametrize("keep_all", [False, True])
def test_a_damaged_manifest_exits_1_naming_it_and_writes_nothing(raw, tmp_path, keep_all):
    bad = damage(raw, tmp_path / "bad.parquet")
    read_metadata(bad)  # the footer still reads: the damage shows in the rows only
    out = tmp_path / "out.parquet"
    result = run(bad, "-o", out, *(["--keep-all"] if keep_all else []))
    assert result.exit_code == 1, result.output
    assert result.output.startswith(f"error: {bad}: the manifest's rows cannot be read (parquet: ")
    assert result.output.count("\n") == 1 and "the file is damaged" in result.output
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["bad.parquet", "raw.parquet"]


def test_filtering_a_filtered_manifest_warns_that_label_change_sees_gaps(raw, tmp_path):
    once, twice = tmp_path / "once.parquet", tmp_path / "twice.parquet"
    assert run(raw, "-o", once).exit_code == 0
    result = run(once, "-o", twice)
    assert result.exit_code == 0, result.output
    [line] = result.stderr.splitlines()
    assert line.startswith("warning: label-change: ") and "have no frame t-1 in the manifest" in line
    assert line.endswith("run label-change on the indexed manifest")
    step = read_metadata(twice)["lineage"][-1]
    assert step["warnings"] == [line.removeprefix("warning: ")]
    assert read_metadata(once)["lineage"][-1]["warnings"] == []


def test_the_kept_rows_are_never_written_over_the_input(raw, tmp_path):
    before, rows = raw.read_bytes(), read_manifest(raw).height
    for same in (raw, tmp_path / "." / raw.name, tmp_path / "link.parquet"):
        if same.name == "link.parquet":
            same.symlink_to(raw)
        result = run(raw, "-o", same)
        assert result.exit_code == 1 and result.output == (
            f"error: {same} is the input manifest: writing the kept rows over it would lose the "
            "others; choose another output (or --keep-all, which keeps every row)\n"
        )
    assert raw.read_bytes() == before
    result = run(raw, "-o", raw, "--keep-all")  # every row stays: marked in place
    assert result.exit_code == 0, result.output
    marked = read_manifest(raw)
    assert marked.height == rows and 0 < marked["kept"].sum() < rows
