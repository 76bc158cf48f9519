"""The recipe's options: one declaration (the filters' params), one chain builder (recipe_chain),
and the FilterRun the file verb returns."""

from __future__ import annotations

import dataclasses

import pytest
from factories import synthetic, write

from datacur import filtering
from datacur.cli.filter import filter_command
from datacur.errors import PluginError
from datacur.filtering import (
    RECIPE_OPTIONS,
    ChainOptionError,
    describe_recipe,
    filter_manifest_file,
    recipe_chain,
    recipe_option_param,
)
from datacur.plugins import FILTERS, load_plugin


@pytest.mark.parametrize("option", list(RECIPE_OPTIONS))
def test_cli_option_defaults_and_bounds_are_the_declared_params(option):
    name, key = RECIPE_OPTIONS[option]
    declared = next(p for p in load_plugin(FILTERS, name).params if p.name == key)
    assert recipe_option_param(option) == declared
    cli_option = next(p for p in filter_command.params if p.name == option)
    assert cli_option.default == declared.default
    if declared.choices is not None:
        assert tuple(cli_option.type.choices) == declared.choices
    elif declared.kind == "float":
        assert (cli_option.type.minimum, cli_option.type.maximum) == (
            declared.minimum,
            declared.maximum if declared.maximum is not None else float("inf"),
        )


def test_describe_recipe_reads_the_declared_defaults(monkeypatch):
    assert describe_recipe() == (
        "valid, route-policy tfpp, skip-first 10, label-change 0.1 m/s / 0.5 deg keeping 14% of the rest"
    )
    label_change = load_plugin(FILTERS, "label-change")
    params = tuple(
        dataclasses.replace(p, default=0.25) if p.name == "keep_random" else p for p in label_change.params
    )
    changed = dataclasses.replace(label_change, params=params)
    monkeypatch.setattr(
        filtering,
        "load_plugin",
        lambda group, name: changed if name == "label-change" else load_plugin(group, name),
    )
    assert "keeping 25% of the rest" in describe_recipe()
    assert recipe_option_param("keep_random").default == 0.25


def test_recipe_chain_without_specs_is_the_recipe_with_the_options():
    steps = recipe_chain((), {"keep_random": 0.3, "skip-first": 4})
    assert [s.name for s in steps] == ["valid", "route-policy", "skip-first", "label-change"]
    assert steps[2].params["frames"] == 4 and steps[3].params["keep_random"] == 0.3
    assert recipe_chain() == recipe_chain((), {})


def test_recipe_chain_sets_given_options_on_the_chains_matching_filters():
    steps = recipe_chain(["valid", "label-change:angle_threshold=2"], {"keep_random": 0.0})
    assert steps[1].params["keep_random"] == 0.0 and steps[1].params["angle_threshold"] == 2.0


@pytest.mark.parametrize(
    ("specs", "options", "message"),
    [
        (
            ["valid"],
            {"skip_first": 5},
            "--skip-first sets skip-first:frames, but the --filter chain has no skip-first filter",
        ),
        (
            ["recipe:keep_random=0.2"],
            {"keep_random": 0.3},
            "--keep-random and --filter label-change:keep_random=... both set keep_random; give one",
        ),
    ],
)
def test_recipe_chain_conflicts_are_chain_option_errors(specs, options, message):
    with pytest.raises(ChainOptionError) as caught:
        recipe_chain(specs, options)
    assert str(caught.value) == message


def test_recipe_chain_unknown_option_is_a_plugin_error():
    with pytest.raises(PluginError, match="the recipe has no option 'keep'"):
        recipe_chain(["valid"], {"keep": 1})
    with pytest.raises(PluginError, match="the recipe has no option 'keep'"):
        recipe_chain((), {"keep": 1})


def test_filter_run_unpacks_formats_and_warns(tmp_path):
    raw = write(synthetic(routes=3, frames=40, seed=1), tmp_path / "raw.parquet")
    run = filter_manifest_file(raw, tmp_path / "out.parquet")
    target, report = run
    assert target == run.path == tmp_path / "out.parquet" and report is run.report
    assert run.format().startswith("rows in") and run.format().endswith(f"\nwrote {target}")
    assert run.warning is None and report.source == str(raw) and report.keep_all is False
    none = filter_manifest_file(
        raw, tmp_path / "none.parquet", ["towns:exclude=Town12,Town13"], keep_all=True
    )
    assert none.warning == (
        f"{raw}: the filters kept none of the manifest's {none.report.rows_in:,} rows; "
        f"wrote all {none.report.rows_in:,} rows with kept = false"
    )
