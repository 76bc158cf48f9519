"""`datacur weights`: every option, every bad input, and a run on an indexed synthetic dataset."""

import json
from pathlib import Path

import numpy as np
import polars as pl
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner
from conftest import check_manifest

from datacur.cli import cli
from datacur.labels import SPEED_CLASSES
from datacur.manifest import lineage_step, new_metadata, read_manifest, read_metadata, write_manifest


def manifest_frame(rows: int = 400, seed: int = 0) -> pl.DataFrame:
    """A small contract manifest: 4 routes in 2 scenarios, some invalid frames and one negative label."""
    rng = np.random.default_rng(seed)
    valid = rng.random(rows) < 0.95
    brake = rng.random(rows) < 0.4
    target = rng.choice([0.0, 3.0, 6.0, 9.0, 12.0, 15.0, 17.0, 21.0], rows)
    target[5], brake[5], valid[5] = -2.0, False, True
    return pl.DataFrame(
        {
            "root": "data",
            "route": [f"S{i % 2}/Town12_Rep0_route{i % 4}" for i in range(rows)],
            "scenario": [f"S{i % 2}" for i in range(rows)],
            "town": "Town12",
            "repetition": pl.Series([0] * rows, dtype=pl.Int32),
            "frame": pl.Series([i // 4 for i in range(rows)], dtype=pl.Int32),
            "valid": valid,
            "error": [None if ok else "missing measurements" for ok in valid],
            "speed": rng.uniform(0, 10, rows) * (rng.random(rows) < 0.7),
            "target_speed": np.where(valid, target, np.nan),
            "brake": brake,
            "checkpoints": [[[1.0, 0.0], [2.0, 0.1]]] * rows,
            "route_status": "Completed",
            "route_score": 100.0,
            "light_hazard": rng.random(rows) < 0.3,
            "walker_hazard": rng.random(rows) < 0.05,
        }
    ).with_columns(pl.when(pl.col("valid")).then("target_speed").alias("target_speed"))


def write(path, frame: pl.DataFrame):
    routes = (
        [{"route": route} for route in frame.get_column("route").unique().sort()] if "route" in frame else []
    )
    metadata = new_metadata(
        "pdm-lite", ["data"], 4.0, routes, [lineage_step("index", {}, None, frame.height)]
    )
    return write_manifest(frame, path, metadata)


@pytest.fixture
def manifest(tmp_path):
    return write(tmp_path / "manifests" / "data.parquet", manifest_frame())


def invoke(*args):
    return CliRunner().invoke(cli, ["weights", *map(str, args)])


def test_default_run(manifest):
    result = invoke(manifest)
    assert result.exit_code == 0, result.output
    output = manifest.with_name("data.weights.json")
    assert f"wrote {output}" in result.output
    document = json.loads(output.read_text())
    for key in (
        "classes",
        "counts",
        "weights",
        "two_hot_histogram",
        "frames",
        "class_zero",
        "analyzers",
        "note",
    ):
        assert key in document
    assert document["manifest"] == str(manifest)
    assert document["classes"] == list(SPEED_CLASSES)
    frame = manifest_frame()
    assert document["frames"] == frame.get_column("valid").sum() - 1  # one negative label
    assert sum(document["counts"]) == document["frames"] + 8
    assert document["invalid_labels"]["negative_target_speed"] == 1
    header = result.output.splitlines()[0].split()
    assert header[:6] == ["class", "m/s", "km/h", "count", "share", "weight"]
    assert "soft-class-frequency" in header and "effective-number" in header
    assert "50.0" in result.output and "72.0" in result.output  # km/h of 13.89 and 20 m/s
    assert "1 negative target speed" in result.output
    assert "class 0 (brake)" in result.output and "braking for a hazard" in result.output
    assert "85 vs 82" in result.output


def test_output_option(manifest, tmp_path):
    for flag in ("-o", "--output"):
        target = tmp_path / "out" / f"w{flag}.json"
        result = invoke(manifest, flag, target)
        assert result.exit_code == 0, result.output
        assert json.loads(target.read_text())["frames"] > 0
    assert not manifest.with_name("data.weights.json").exists()


def test_analyzer_option(manifest, tmp_path):
    target = tmp_path / "w.json"
    result = invoke(
        manifest,
        "-o",
        target,
        "--analyzer",
        "effective-number:beta=0.9,counts=soft",
        "--analyzer",
        "two-hot-histogram",
    )
    assert result.exit_code == 0, result.output
    document = json.loads(target.read_text())
    assert list(document["analyzers"]) == ["effective-number", "two-hot-histogram"]
    assert document["analyzers"]["effective-number"]["parameters"] == {"beta": 0.9, "counts": "soft"}
    assert "weights" in document and "two_hot_histogram" in document  # the contract keys are always there
    assert "effective-number" in result.output.splitlines()[0]
    assert "inverse-sqrt" not in result.output.splitlines()[0]


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ("class-frequncy", "Did you mean 'class-frequency'"),
        ("effective-number:beta=2", "expected a number in [0, 1)"),
        ("effective-number:gamma=1", "no parameter 'gamma'"),
        ("sample-weights:scenarios", "not key=value"),
    ],
)
def test_bad_analyzer_is_a_usage_error(manifest, spec, message):
    result = invoke(manifest, "--analyzer", spec)
    assert result.exit_code == 2
    assert "Invalid value for '--analyzer'" in result.output and message in result.output


def test_duplicate_analyzer_is_a_usage_error(manifest):
    result = invoke(manifest, "--analyzer", "inverse-sqrt", "--analyzer", "inverse-sqrt:counts=soft")
    assert result.exit_code == 2 and "named twice" in result.output


def test_classes_option(manifest, tmp_path):
    target = tmp_path / "w.json"
    result = invoke(manifest, "-o", target, "--classes", "0, 5,10,15,25")
    assert result.exit_code == 0, result.output
    document = json.loads(target.read_text())
    assert document["classes"] == [0.0, 5.0, 10.0, 15.0, 25.0]
    assert len(document["counts"]) == len(document["weights"]) == 5
    assert len(result.output.splitlines()[0:6]) == 6 and result.output.splitlines()[5].split()[0] == "4"


@pytest.mark.parametrize(
    ("classes", "message"),
    [
        ("0,4,4,8", "strictly increasing"),
        ("0,8,4", "strictly increasing"),
        ("0,a,8", "numbers"),
        ("5", "at least 2"),
        ("0,inf", "finite"),
    ],
)
def test_bad_classes_are_usage_errors(manifest, classes, message):
    result = invoke(manifest, "--classes", classes)
    assert result.exit_code == 2
    assert "Invalid value for '--classes'" in result.output
    assert message in result.output or (message == "numbers" and "could not convert" in result.output)


def test_write_column(manifest, tmp_path):
    out = tmp_path / "weighted.parquet"
    result = invoke(manifest, "--write-column", out)
    assert result.exit_code == 0, result.output
    assert f"wrote {out} (400 rows with sample_weight)" in result.output
    check_manifest(out)
    weighted = read_manifest(out)
    original = read_manifest(manifest)
    assert weighted.columns == [*original.columns, "sample_weight"]
    assert weighted.drop("sample_weight").equals(original)
    counted = weighted.filter(pl.col("valid") & (pl.col("target_speed") >= 0))
    assert counted.get_column("sample_weight").mean() == pytest.approx(1.0)
    assert (
        weighted.filter(~pl.col("valid")).get_column("sample_weight").to_list()
        == [0.0] * (~original["valid"]).sum()
    )
    step = read_metadata(out)["lineage"][-1]
    assert step["command"] == "weights" and step["rows_in"] == step["rows_out"] == 400
    assert step["columns"] == ["sample_weight"]
    assert "sample-weights" in step["parameters"]["analyzers"]
    assert read_metadata(out)["routes"] == read_metadata(manifest)["routes"]
    document = json.loads(manifest.with_name("data.weights.json").read_text())
    assert document["analyzers"]["sample-weights"]["mean"] == pytest.approx(1.0)


@pytest.mark.parametrize("unwritable", ["json", "parquet"])
def test_when_one_output_cannot_be_written_neither_is(manifest, tmp_path, monkeypatch, unwritable):
    """A folder that refuses new files (EACCES from mkstemp, as a read-only folder gives) for either
    output: exit 1 and no file in either folder, whichever is written first."""
    import tempfile

    (tmp_path / "json").mkdir()
    (tmp_path / "parquet").mkdir()
    refused = tmp_path / unwritable
    make = tempfile.mkstemp

    def mkstemp(*args, dir=None, **kwargs):
        if dir is not None and Path(dir) == refused:
            raise PermissionError(13, "Permission denied")
        return make(*args, dir=dir, **kwargs)

    monkeypatch.setattr(tempfile, "mkstemp", mkstemp)
    json_out, parquet_out = tmp_path / "json" / "w.json", tmp_path / "parquet" / "w.parquet"
    result = invoke(manifest, "-o", json_out, "--write-column", parquet_out)
    assert result.exit_code == 1 and result.output.startswith(f"error: cannot write {refused / 'w.'}")
    assert list((tmp_path / "json").iterdir()) == [] and list((tmp_path / "parquet").iterdir()) == []


def test_write_column_with_scenario_balancing(manifest, tmp_path):
    out = tmp_path / "weighted.parquet"
    result = invoke(manifest, "--analyzer", "sample-weights:base=none,scenarios=true", "--write-column", out)
    assert result.exit_code == 0, result.output
    check_manifest(out)
    totals = (
        read_manifest(out).group_by("scenario").agg(pl.col("sample_weight").sum()).get_column("sample_weight")
    )
    assert totals.min() == pytest.approx(totals.max())


def test_keep_all_manifest_counts_kept_rows_only(tmp_path):
    frame = manifest_frame().with_columns(
        kept=pl.Series([i % 2 == 0 for i in range(400)]), drop_reason=pl.lit(None, pl.String)
    )
    path = write(tmp_path / "kept.parquet", frame)
    result = invoke(path)
    assert result.exit_code == 0, result.output
    document = json.loads((tmp_path / "kept.weights.json").read_text())
    expected = frame.filter(pl.col("kept") & pl.col("valid") & (pl.col("target_speed") >= 0)).height
    assert document["frames"] == expected
    assert "valid frames with kept = true" in result.output


def one_line_error(result, text):
    assert result.exit_code == 1, result.output
    assert result.output.startswith("error: ") and text in result.output
    assert len(result.output.strip().splitlines()) == 1 and "Traceback" not in result.output


def test_empty_manifest(tmp_path):
    path = write(tmp_path / "empty.parquet", manifest_frame().head(0))
    message = f"{path}: the manifest has no rows; there is nothing to weight"  # as report says it
    one_line_error(invoke(path), message)
    one_line_error(invoke(path, "--write-column", tmp_path / "w.parquet"), message)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["empty.parquet"]


def test_manifest_without_target_speed(tmp_path):
    one_line_error(
        invoke(write(tmp_path / "m.parquet", manifest_frame().drop("target_speed"))), "target_speed"
    )


def test_manifest_with_null_target_speeds(tmp_path):
    frame = manifest_frame().with_columns(target_speed=pl.lit(None, pl.Float64))
    one_line_error(invoke(write(tmp_path / "m.parquet", frame)), "no target speed labels")


def test_manifest_without_valid_frames(tmp_path):
    frame = manifest_frame().with_columns(valid=pl.lit(False), error=pl.lit("bad gzip"))
    one_line_error(invoke(write(tmp_path / "m.parquet", frame)), "no valid frames")


def test_not_a_manifest(tmp_path):
    path = tmp_path / "plain.parquet"
    pq.write_table(pa.table({"a": [1]}), path)
    one_line_error(invoke(path), "without datacur metadata")
    text = tmp_path / "notes.parquet"
    text.write_text("hello")
    one_line_error(invoke(text), "not a Parquet file")


def test_missing_manifest_is_a_usage_error(tmp_path):
    result = invoke(tmp_path / "nope.parquet")
    assert result.exit_code == 2 and "does not exist" in result.output


def test_unwritable_output(manifest, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    one_line_error(invoke(manifest, "-o", blocker / "w.json"), "cannot write")
    one_line_error(invoke(manifest, "--write-column", blocker / "w.parquet"), "cannot write")
    assert not manifest.with_name("data.weights.json").exists()  # nothing half-written


def test_indexed_synthetic_dataset(make_dataset, tmp_path):
    if not hasattr(pytest.importorskip("datacur.synth"), "synthesize"):
        pytest.skip("the synthetic dataset generator (datacur.synth.synthesize) is not in the tree yet")
    from datacur.indexing import index_dataset

    root = make_dataset(routes=4, seed=3)
    manifest = tmp_path / "synth.parquet"
    index_dataset([root], manifest, workers=1)
    out = tmp_path / "weighted.parquet"
    result = invoke(manifest, "--write-column", out, "--analyzer", "class-frequency")
    assert result.exit_code == 0, result.output
    document = json.loads((tmp_path / "synth.weights.json").read_text())
    frame = read_manifest(manifest)
    valid = frame.filter(pl.col("valid"))
    assert document["frames"] + document["excluded"]["invalid_labels"] == valid.height
    assert document["frames"] > 0 and sum(document["counts"]) == document["frames"] + 8
    assert document["class_zero"]["frames"] == valid.filter(pl.col("brake")).height
    assert document["class_zero"]["hazard_columns"]  # PDM-Lite has the hazard flags
    check_manifest(out)
    assert read_manifest(out).get_column("sample_weight").sum() == pytest.approx(document["frames"])


def test_indexed_pdm_lite_routes(tmp_path):
    """End to end through the real scanner: hand-built route folders with known labels."""
    from factories import results, write_route

    from datacur.indexing import index_dataset

    root = tmp_path / "data"
    # speed = frame index, so frame 0 of each route is standing and the others are moving
    write_route(
        root,
        "RedLight/Town12_Rep0_r0",
        frames=4,
        results=results(),
        target_speed=0.0,
        brake=True,
        light_hazard=True,
    )
    write_route(root, "Cruise/Town12_Rep0_r1", frames=6, results=results(), target_speed=3.0, brake=False)
    write_route(root, "Cruise/Town12_Rep0_r2", frames=2, results=results(), target_speed=12.0, brake=False)
    (root / "Cruise/Town12_Rep0_r2/measurements/0002.json.gz").write_bytes(b"not gzip")
    manifest = tmp_path / "data.parquet"
    index_dataset([root], manifest, workers=1)
    out = tmp_path / "weighted.parquet"
    result = invoke(manifest, "--write-column", out, "--analyzer", "sample-weights:scenarios=true")
    assert result.exit_code == 0, result.output
    document = json.loads((tmp_path / "data.weights.json").read_text())
    assert document["frames"] == 12 and document["excluded"]["invalid_frames"] == 1
    assert document["frames_per_class"] == [4, 6, 0, 0, 2, 0, 0, 0]
    assert document["counts"] == [5, 7, 1, 1, 3, 1, 1, 1]
    np.testing.assert_allclose(document["weights"], [20 / (8 * n) for n in [5, 7, 1, 1, 3, 1, 1, 1]])
    w = (13.88888888 - 12) / 3.88888888
    np.testing.assert_allclose(
        document["two_hot_histogram"], [4 + 0.25 * 6, 0.75 * 6, 0, 2 * w, 2 * (1 - w), 0, 0, 0]
    )
    zero = document["class_zero"]
    assert (zero["braking_for_hazard"], zero["waiting_for_hazard"], zero["braking_without_hazard"]) == (
        3,
        1,
        0,
    )
    check_manifest(out)
    weighted = read_manifest(out)
    assert weighted.filter(~pl.col("valid")).get_column("sample_weight").to_list() == [0.0]
    counted = weighted.filter(pl.col("valid")).sort("route", "frame")
    class_weight = {0.0: 20 / 40, 3.0: 20 / 56, 12.0: 20 / 24}
    scenario_factor = {"RedLight": 12 / (2 * 4), "Cruise": 12 / (2 * 8)}
    raw = np.array(
        [
            class_weight[t] * scenario_factor[s]
            for t, s in counted.select("target_speed", "scenario").iter_rows()
        ]
    )
    np.testing.assert_allclose(counted.get_column("sample_weight").to_numpy(), raw * 12 / raw.sum())


def test_the_command_prints_what_the_library_verb_formats(manifest, tmp_path):
    from datacur.weighting import weigh_manifest_file

    result = invoke(manifest, "-o", tmp_path / "cli.json", "--write-column", tmp_path / "cli.parquet")
    assert result.exit_code == 0, result.output
    verb = weigh_manifest_file(manifest, tmp_path / "lib.json", column_output=tmp_path / "lib.parquet")
    assert verb.columns == ["sample_weight"] and verb.column_rows == 400
    expected = verb.format().replace("lib.json", "cli.json").replace("lib.parquet", "cli.parquet")
    assert result.output == expected + "\n"
    assert json.loads((tmp_path / "cli.json").read_text()) == json.loads((tmp_path / "lib.json").read_text())
