"""`datacur split`: writes a split column with lineage; usage errors exit 2, data problems exit 1."""

import polars as pl
import pytest
from click.testing import CliRunner
from conftest import check_manifest

from datacur.cli import cli
from datacur.indexing import index_dataset
from datacur.manifest import read_metadata


@pytest.fixture(scope="module")
def raw(tmp_path_factory):
    from datacur.synth import synthesize

    root = tmp_path_factory.mktemp("split") / "data"
    synthesize(root, routes=8, seed=4, frames=(12, 20))
    path = root.parent / "raw.parquet"
    index_dataset([root], path, workers=1)
    return path


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


def test_val_by_town_puts_exactly_those_towns_in_val(raw, tmp_path):
    towns = sorted(pl.read_parquet(raw)["town"].drop_nulls().unique())
    out = tmp_path / "s.parquet"
    result = run("split", raw, "--by", "town", "--val", towns[0], "-o", out)
    assert result.exit_code == 0, result.output
    rows = pl.read_parquet(out)
    assert set(rows.filter(pl.col("split") == "val")["town"]) == {towns[0]}
    assert towns[0] not in set(rows.filter(pl.col("split") == "train")["town"])
    assert f"val towns: {towns[0]}" in result.output and f"wrote {out}" in result.output
    step = read_metadata(out)["lineage"][-1]
    assert step["command"] == "split" and step["parameters"]["by"] == "town"
    check_manifest(out)


def test_an_empty_split_is_warned_about(raw, tmp_path):
    towns = sorted(pl.read_parquet(raw)["town"].drop_nulls().unique())
    out = tmp_path / "s.parquet"
    some = run("split", raw, "--by", "town", "--val", towns[0], "-o", out)
    assert some.exit_code == 0 and some.stderr == ""
    every = [arg for town in towns for arg in ("--val", town)]
    result = run("split", raw, "--by", "town", *every, "-o", out)
    assert result.exit_code == 0 and out.is_file()
    assert result.stderr == (
        "warning: the train split is empty: every row went to val (whole towns are assigned; "
        "check --val / --val-fraction)\n"
    )


def test_val_fraction_is_deterministic_and_the_default_output(raw):
    first = run("split", raw, "--val-fraction", "0.25", "--seed", "3")
    assert first.exit_code == 0, first.output
    out = raw.with_name("raw.split.parquet")
    before = pl.read_parquet(out)["split"]
    again = run("split", raw, "--val-fraction", "0.25", "--seed", "3")
    assert again.exit_code == 0 and pl.read_parquet(out)["split"].equals(before)
    assert (before == "val").any() and (before == "train").any()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--by", "town", "--val", "Town99"], "known:"),
        (["--val-fraction", "1.5"], "between 0.0 and 1.0"),
        (["--by", "weather", "--val", "x"], "weather"),
        ([], "either --val"),
        (["--val", "x", "--val-fraction", "0.1"], "either --val"),
    ],
)
def test_bad_options_exit_2(raw, tmp_path, args, message):
    result = run("split", raw, *args, "-o", tmp_path / "x.parquet")
    assert result.exit_code == 2, result.output
    assert message in result.output and "Traceback" not in result.output
    assert not (tmp_path / "x.parquet").exists()


def test_not_a_manifest_exits_1(tmp_path):
    bad = tmp_path / "bad.parquet"
    bad.write_text("nope")
    result = run("split", bad, "--val-fraction", "0.2")
    assert result.exit_code == 1 and result.output.startswith("error: ")
