"""`datacur presets`, `datacur filter --preset` and `datacur report --presets`."""

from __future__ import annotations

from pathlib import Path

import polars as pl
import pytest
from click.testing import CliRunner
from conftest import check_manifest

from datacur.cli import cli
from datacur.manifest import read_manifest, read_metadata
from datacur.presets import PRESETS


def run(*args: object):
    return CliRunner().invoke(cli, [str(arg) for arg in args])


@pytest.fixture(scope="module")
def raw(tmp_path_factory) -> Path:
    from datacur.indexing import index_dataset
    from datacur.synth import synthesize

    root = tmp_path_factory.mktemp("cli_presets") / "data"
    synthesize(root, routes=6, seed=2, faults=False, frames=(40, 70))
    index_dataset([root], root.parent / "raw.parquet", fmt="pdm-lite", workers=1)
    return root.parent / "raw.parquet"


def test_presets_lists_every_preset_with_its_description_and_parameters():
    result = run("presets")
    assert result.exit_code == 0, result.output
    for name, preset in PRESETS.items():
        assert f"{name}: {preset.description}\n" in result.output
    assert "    use_wp_gru (bool, default False): " in result.output
    assert "    random share (--keep-random): none" in result.output
    one = run("presets", "drivelm-keyframes")
    assert one.output.startswith("drivelm-keyframes: ") and "paper:" not in one.output


def test_presets_with_an_unknown_name_is_a_usage_error_with_a_did_you_mean():
    result = run("presets", "drivelm")
    assert result.exit_code == 2
    assert "unknown preset 'drivelm'. Did you mean 'drivelm-keyframes'?" in result.output


@pytest.mark.parametrize("name", list(PRESETS))
def test_filter_with_each_preset(raw, tmp_path, name):
    out = tmp_path / f"{name}.parquet"
    result = run("filter", raw, "--preset", name, "-o", out)
    assert result.exit_code == 0, result.output
    check_manifest(out, "--filtered")
    for step in PRESETS[name].chain:
        assert f"  - {step[0]}" in result.output
    assert read_metadata(out)["lineage"][-1]["parameters"]["preset"] == {"name": name, "params": {}}
    assert read_manifest(out).height > 0


def test_paper_preset_writes_what_the_default_writes(raw, tmp_path):
    run("filter", raw, "--preset", "paper", "-o", tmp_path / "p.parquet")
    run("filter", raw, "-o", tmp_path / "d.parquet")
    assert read_manifest(tmp_path / "p.parquet").equals(read_manifest(tmp_path / "d.parquet"))


def test_keep_random_overrides_the_presets_random_share(raw, tmp_path):
    out = tmp_path / "k.parquet"
    result = run("filter", raw, "--preset", "drivelm-keyframes", "--keep-random", "0", "-o", out)
    assert result.exit_code == 0, result.output
    assert set(pl.read_parquet(out)["keep_reason"]) == {"keyframe"}
    assert read_metadata(out)["lineage"][-1]["parameters"]["preset"]["params"] == {"keep_random": 0.0}
    default = tmp_path / "d.parquet"
    run("filter", raw, "--preset", "drivelm-keyframes", "-o", default)
    assert "random" in set(pl.read_parquet(default)["keep_reason"])


def test_preset_parameters_in_the_spec(raw, tmp_path):
    out = tmp_path / "wp.parquet"
    result = run("filter", raw, "--preset", "tfpp-loader:use_wp_gru=true", "-o", out)
    assert result.exit_code == 0, result.output
    assert "past_last_frame" in result.output


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (
            ["--preset", "tfpp-loadr"],
            "Invalid value for '--preset': unknown preset 'tfpp-loadr'. Did you mean 'tfpp-loader'?",
        ),
        (["--preset", "tfpp-loader", "--keep-random", "0.1"], "preset 'tfpp-loader' has none"),
        (["--preset", "paper", "--filter", "valid"], "--preset and --filter both give the chain"),
        (
            ["--preset", "tfpp-loader", "--route-policy", "all"],
            "--route-policy sets no parameter of preset 'tfpp-loader'",
        ),
        (["--preset", "paper:seq_len=2"], "preset 'paper' has no parameter 'seq_len'"),
    ],
)
def test_preset_mistakes_are_usage_errors(raw, tmp_path, args, message):
    result = run("filter", raw, *args, "-o", tmp_path / "x.parquet")
    assert result.exit_code == 2, result.output
    assert message in " ".join(result.output.split())
    assert not (tmp_path / "x.parquet").exists()


def test_report_presets_section(raw, tmp_path):
    out = tmp_path / "r.html"
    result = run("report", raw, "--presets", "-o", out)
    assert result.exit_code == 0, result.output
    assert "Presets" in result.output
    page = out.read_text()
    assert '<section id="presets">' in page
    for name in PRESETS:
        assert f"<code>{name}</code>" in page
    assert "Frames kept per scenario" in page and "Overlap" in page
    plain = tmp_path / "plain.html"
    run("report", raw, "-o", plain)
    assert '<section id="presets">' not in plain.read_text()
