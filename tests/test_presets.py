"""Presets: named chains (datacur.presets), resolved by filtering.preset_chain, recorded in the lineage."""

from __future__ import annotations

import polars as pl
import pytest
from factories import synthetic, write

from datacur.errors import PluginError
from datacur.filtering import (
    RECIPE_OPTIONS,
    ChainOptionError,
    PresetChain,
    build_chain,
    filter_manifest,
    filter_manifest_file,
    preset_chain,
    recipe_chain,
)
from datacur.manifest import read_metadata
from datacur.presets import PRESETS, describe_presets, get_preset


@pytest.fixture(scope="module")
def indexed(tmp_path_factory) -> pl.DataFrame:
    """An indexed synthetic PDM-Lite dataset (every column the presets read), without faults."""
    from datacur.indexing import index_dataset
    from datacur.manifest import read_manifest
    from datacur.synth import synthesize

    root = tmp_path_factory.mktemp("presets") / "data"
    synthesize(root, routes=6, seed=3, faults=False, frames=(40, 80))
    index_dataset([root], root.parent / "m.parquet", fmt="pdm-lite", workers=1)
    return read_manifest(root.parent / "m.parquet")


def test_the_three_presets_with_one_line_descriptions():
    assert list(PRESETS) == ["paper", "tfpp-loader", "drivelm-keyframes"]
    for preset in PRESETS.values():
        assert preset.description and "\n" not in preset.description
    text = describe_presets()
    for name, preset in PRESETS.items():
        assert f"{name}: {preset.description}" in text
        for parameter in preset.parameters:
            assert f"    {parameter} (" in text


def test_paper_is_the_recipe():
    assert list(preset_chain("paper")) == build_chain(None)
    assert {option: targets[0] for option, targets in PRESETS["paper"].parameters.items()} == RECIPE_OPTIONS
    frame = synthetic(routes=6, frames=80)
    assert filter_manifest(frame, preset_chain("paper"))[1] == filter_manifest(frame)[1]


def test_the_chains():
    assert [step.name for step in preset_chain("tfpp-loader")] == [
        "tfpp-routes",
        "route-policy",
        "tfpp-frames",
    ]
    assert preset_chain("tfpp-loader")[1].params == {"policy": "tfpp"}
    assert [step.name for step in preset_chain("drivelm-keyframes")] == [
        "drivelm-routes",
        "skip-first",
        "drivelm-keyframes",
    ]


def test_the_random_share_is_the_keep_random_parameter():
    for preset in PRESETS.values():
        if preset.random_share is not None:
            assert preset.parameters["keep_random"] == (preset.random_share,)
        else:
            assert "keep_random" not in preset.parameters


@pytest.mark.parametrize(
    ("name", "target"), [("paper", "label-change"), ("drivelm-keyframes", "drivelm-keyframes")]
)
def test_keep_random_overrides_the_random_share(name, target, indexed):
    chain = preset_chain(name, keep_random=0.3)
    assert next(s for s in chain if s.name == target).params["keep_random"] == 0.3
    assert chain.params == {"keep_random": 0.3}
    _, off = filter_manifest(indexed, preset_chain(name, keep_random=0))
    _, default = filter_manifest(indexed, preset_chain(name))
    _, more = filter_manifest(indexed, preset_chain(name, keep_random=0.5))
    assert "random" not in off.keep_reasons and off.rows_out > 0
    assert 0 < default.keep_reasons["random"] < more.keep_reasons["random"]
    assert off.rows_out + default.keep_reasons["random"] == default.rows_out


def test_keep_random_on_a_preset_without_a_random_share_is_refused():
    with pytest.raises(ChainOptionError, match="'tfpp-loader' has none"):
        preset_chain("tfpp-loader", keep_random=0.1)


def test_parameters_from_the_spec_and_from_python():
    chain = preset_chain("tfpp-loader:use_wp_gru=true,val_towns=13,14")
    frames = next(s for s in chain if s.name == "tfpp-frames").params
    assert frames["use_wp_gru"] is True and frames["skip_first"] == 10
    assert next(s for s in chain if s.name == "tfpp-routes").params["val_towns"] == [13, 14]
    assert chain.params == {"use_wp_gru": True, "val_towns": [13, 14]}
    both = preset_chain("drivelm-keyframes", skip_first=4)
    assert [s.params.get("frames", s.params.get("skip_first")) for s in both][1:] == [4, 4]


def test_mistakes():
    with pytest.raises(PluginError, match=r"unknown preset 'tfpp-loadr'\. Did you mean 'tfpp-loader'\?"):
        preset_chain("tfpp-loadr")
    with pytest.raises(PluginError, match="Known presets: paper, tfpp-loader, drivelm-keyframes"):
        get_preset("nope")
    with pytest.raises(PluginError, match="preset 'paper' has no parameter 'seq_len'"):
        preset_chain("paper:seq_len=2")
    with pytest.raises(PluginError, match="seq_len"):
        preset_chain("tfpp-loader:seq_len=0")
    with pytest.raises(ChainOptionError, match="both set skip_first"):
        preset_chain("paper:skip_first=3", skip_first=4)
    with pytest.raises(ChainOptionError, match="--route-policy sets no parameter of preset 'tfpp-loader'"):
        recipe_chain((), {"route_policy": "all"}, preset="tfpp-loader")
    with pytest.raises(ChainOptionError, match="--preset and --filter"):
        recipe_chain(["valid"], {}, preset="paper")


def test_recipe_chain_passes_the_options_to_the_preset():
    chain = recipe_chain((), {"keep_random": 0.2, "skip_first": 3}, preset="drivelm-keyframes")
    assert isinstance(chain, PresetChain)
    assert chain.params == {"skip_first": 3, "keep_random": 0.2}


def test_a_preset_records_itself_in_the_lineage(tmp_path):
    source = write(synthetic(routes=4, frames=40), tmp_path / "m.parquet")
    target, _ = filter_manifest_file(source, tmp_path / "out.parquet", preset_chain("paper", keep_random=0.5))
    step = read_metadata(target)["lineage"][-1]
    assert step["parameters"]["preset"] == {"name": "paper", "params": {"keep_random": 0.5}}
    assert [f["name"] for f in step["parameters"]["filters"]] == [
        "valid",
        "route-policy",
        "skip-first",
        "label-change",
    ]
    plain, _ = filter_manifest_file(source, tmp_path / "plain.parquet")
    assert "preset" not in read_metadata(plain)["lineage"][-1]["parameters"]
    assert pl.read_parquet(target).height > 0
