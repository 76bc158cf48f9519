"""The analyzer plugin API and each built-in analyzer, loaded by name through the entry points."""

import json

import numpy as np
import polars as pl
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from datacur.analyzers.base import (
    Analyzer,
    LabelTable,
    Parameter,
    choice,
    parse_bool,
    parse_spec,
    parse_unit_interval,
    resolve_parameters,
)
from datacur.errors import ManifestError, PluginError
from datacur.plugins import ANALYZERS, load_plugin, plugin_names
from datacur.weighting import balanced_weights, label_table

BUILT_INS = [
    "class-frequency",
    "effective-number",
    "inverse-sqrt",
    "sample-weights",
    "soft-class-frequency",
    "two-hot-histogram",
]


def frame() -> pl.DataFrame:
    return pl.DataFrame(
        {
            "scenario": ["A", "A", "A", "A", "B", "B", "C", "C"],
            "valid": [True, True, True, True, True, True, True, False],
            "target_speed": [0.0, 3.0, 3.0, 12.0, 9.0, 25.0, -1.0, None],
            "brake": [True, False, False, False, False, False, False, None],
        }
    )


def labels() -> LabelTable:
    return label_table(frame())[0]


def run(name: str, **params):
    analyzer = load_plugin(ANALYZERS, name)
    return analyzer.analyze(labels(), **resolve_parameters(analyzer, params))


def test_all_built_ins_are_registered():
    assert set(BUILT_INS) <= set(plugin_names(ANALYZERS))


@pytest.mark.parametrize("name", BUILT_INS)
def test_built_ins_follow_the_protocol(name):
    analyzer = load_plugin(ANALYZERS, name)
    assert isinstance(analyzer, Analyzer)
    assert analyzer.name == name
    assert analyzer.description and "\n" not in analyzer.description
    assert all(
        isinstance(parameter, Parameter) and parameter.help for parameter in analyzer.parameters.values()
    )
    output = analyzer.analyze(labels(), **resolve_parameters(analyzer, {}))
    from datacur.weighting import json_ready

    json.dumps(json_ready(output), allow_nan=False)
    if "weights" in output:
        assert len(output["weights"]) == 8


def test_unknown_analyzer_suggests_a_name():
    with pytest.raises(PluginError, match="Did you mean 'inverse-sqrt'"):
        load_plugin(ANALYZERS, "inverse-sqr")


def test_class_frequency():
    output = run("class-frequency")
    assert output["counts"].tolist() == [2, 3, 1, 2, 2, 1, 1, 2]  # 12 m/s: first class >= 11.999 is 13.89
    np.testing.assert_allclose(output["weights"], 14 / (8 * np.array([2, 3, 1, 2, 2, 1, 1, 2])))


def test_two_hot_histogram():
    output = run("two-hot-histogram")
    expected = np.zeros(8)
    expected[0] = 1 + 0.25 * 2
    expected[1] = 0.75 * 2
    expected[3] = (13.88888888 - 12) / 3.88888888
    expected[4] = (12 - 10) / 3.88888888
    expected[2] = 0.5
    expected[3] += 0.5
    expected[7] = 1
    np.testing.assert_allclose(output["histogram"], expected)
    np.testing.assert_allclose(output["shares"], expected / 6)


def test_soft_class_frequency_is_balanced_on_soft_counts_plus_one():
    output = run("soft-class-frequency")
    soft = labels().soft_counts + 1
    np.testing.assert_allclose(output["counts"], soft)
    np.testing.assert_allclose(output["weights"], soft.sum() / (8 * soft))


@pytest.mark.parametrize("counts", ["hard", "soft"])
def test_inverse_sqrt(counts):
    output = run("inverse-sqrt", counts=counts)
    used = labels().counts(counts)
    np.testing.assert_allclose(output["counts"], used)
    ratio = output["weights"] * np.sqrt(used)
    np.testing.assert_allclose(ratio, ratio[0])  # proportional to 1 / sqrt(n)
    assert (used * output["weights"]).sum() == pytest.approx(used.sum())


def test_effective_number_beta():
    default = run("effective-number")
    assert default["effective_number"][1] == pytest.approx((1 - 0.999**3) / 0.001)
    close_to_one = run("effective-number", beta="0.99999999")
    np.testing.assert_allclose(close_to_one["weights"], balanced_weights(labels().hard_counts), rtol=1e-5)
    np.testing.assert_allclose(run("effective-number", beta=0)["weights"], 1.0)
    soft = run("effective-number", counts="soft", beta=0.5)
    np.testing.assert_allclose(soft["counts"], labels().soft_counts + 1)


def sample_weight(**params) -> np.ndarray:
    analyzer = load_plugin(ANALYZERS, "sample-weights")
    return analyzer.columns(labels(), **resolve_parameters(analyzer, params))["sample_weight"]


def test_sample_weights_follow_the_class_weights():
    weights = sample_weight()
    class_weights = balanced_weights(labels().hard_counts)
    counted = labels().counted
    assert weights[~counted].tolist() == [0.0, 0.0]
    assert weights[counted].mean() == pytest.approx(1.0)
    index = labels().class_index[counted]
    np.testing.assert_allclose(
        weights[counted] / class_weights[index], (weights[counted] / class_weights[index])[0]
    )


def test_sample_weights_soft_base_is_the_two_hot_expectation():
    weights = sample_weight(base="soft-class-frequency")
    table = labels()
    class_weights = balanced_weights(table.soft_counts + 1)
    expected = table.two_hot() @ class_weights
    np.testing.assert_allclose(weights, expected * table.frames / expected.sum())


def test_sample_weights_balance_scenarios():
    weights = sample_weight(base="none", scenarios="true")
    scenarios = frame().get_column("scenario").to_numpy()
    totals = {name: weights[scenarios == name].sum() for name in ("A", "B")}
    assert totals["A"] == pytest.approx(totals["B"])  # each scenario carries the same total weight
    assert weights[:4].tolist() == pytest.approx([0.75] * 4) and weights[4:6].tolist() == pytest.approx(
        [1.5] * 2
    )
    summary = run("sample-weights", base="none", scenarios=True)
    assert summary["scenario_factors"] == pytest.approx({"A": 0.75, "B": 1.5})
    assert summary["mean"] == pytest.approx(1.0) and summary["frames_zero"] == 2


@pytest.mark.parametrize("base", ["class-frequency", "inverse-sqrt", "effective-number"])
def test_sample_weights_bases(base):
    weights = sample_weight(base=base, scenarios="yes")
    assert weights[labels().counted].mean() == pytest.approx(1.0)
    assert (weights[labels().counted] > 0).all()


def test_sample_weights_need_a_scenario_column_only_when_balancing():
    table = label_table(frame().drop("scenario"))[0]
    analyzer = load_plugin(ANALYZERS, "sample-weights")
    assert analyzer.columns(table, **resolve_parameters(analyzer, {}))["sample_weight"].size == 8
    with pytest.raises(ManifestError, match="scenario"):
        analyzer.columns(table, **resolve_parameters(analyzer, {"scenarios": "true"}))


@settings(max_examples=30, deadline=None)
@given(
    st.lists(st.tuples(st.floats(0, 25), st.booleans(), st.sampled_from("abc")), min_size=1, max_size=40),
    st.sampled_from(["class-frequency", "soft-class-frequency", "inverse-sqrt", "effective-number", "none"]),
    st.booleans(),
)
def test_sample_weights_mean_one_and_positive(rows, base, scenarios):
    speeds, brakes, names = zip(*rows, strict=True)
    data = pl.DataFrame({"scenario": names, "valid": True, "target_speed": speeds, "brake": brakes})
    table = label_table(data)[0]
    analyzer = load_plugin(ANALYZERS, "sample-weights")
    weights = analyzer.columns(table, base=base, beta=0.999, scenarios=scenarios)["sample_weight"]
    assert weights.mean() == pytest.approx(1.0)
    assert (weights > 0).all()


# --- parameters -------------------------------------------------------------------------------


def test_parse_spec():
    assert parse_spec("effective-number") == ("effective-number", {})
    assert parse_spec("sample-weights:base=none, scenarios=true") == (
        "sample-weights",
        {"base": "none", "scenarios": "true"},
    )
    assert parse_spec("inverse-sqrt:") == ("inverse-sqrt", {})
    with pytest.raises(PluginError, match="no name"):
        parse_spec(":beta=1")
    with pytest.raises(PluginError, match="not key=value"):
        parse_spec("effective-number:beta")


@pytest.mark.parametrize(
    ("name", "raw", "message"),
    [
        ("effective-number", {"gamma": "1"}, "no parameter 'gamma' .*beta, counts"),
        ("effective-number", {"beta": "1.0"}, r"beta: expected a number in \[0, 1\)"),
        ("effective-number", {"beta": "x"}, "beta"),
        ("sample-weights", {"base": "uniform"}, "base: expected one of"),
        ("sample-weights", {"scenarios": "maybe"}, "expected true or false"),
        ("class-frequency", {"beta": "0.5"}, "its parameters: none"),
    ],
)
def test_bad_parameters(name, raw, message):
    with pytest.raises(PluginError, match=message):
        resolve_parameters(load_plugin(ANALYZERS, name), raw)


def test_parameter_defaults_and_parsing():
    analyzer = load_plugin(ANALYZERS, "sample-weights")
    assert resolve_parameters(analyzer, {}) == {"base": "class-frequency", "beta": 0.999, "scenarios": False}
    assert resolve_parameters(analyzer, {"scenarios": "ON", "beta": 0.5})["scenarios"] is True
    assert [parse_bool(text) for text in ("1", "no", "False", "yes")] == [True, False, False, True]
    assert parse_unit_interval("0") == 0.0
    assert choice("a", "b")("b") == "b"
