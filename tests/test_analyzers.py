"""The analyzer plugin API and each built-in analyzer, loaded by name through the entry points."""

import json

import numpy as np
import polars as pl
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from datacur.analyzers.base import Analyzer, LabelTable
from datacur.class_weights import balanced_weights
from datacur.errors import ManifestError, PluginError
from datacur.params import Param, coerce, parse_spec
from datacur.plugins import ANALYZERS, load_plugin, plugin_names
from datacur.weighting import label_table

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
    return analyzer.analyze(labels(), **analyzer.parse_params(params))


def test_all_built_ins_are_registered():
    assert set(BUILT_INS) <= set(plugin_names(ANALYZERS))


@pytest.mark.parametrize("name", BUILT_INS)
def test_built_ins_follow_the_protocol(name):
    analyzer = load_plugin(ANALYZERS, name)
    assert isinstance(analyzer, Analyzer)
    assert analyzer.name == name
    assert analyzer.description and "\n" not in analyzer.description
    assert all(isinstance(parameter, Param) and parameter.help for parameter in analyzer.params)
    output = analyzer.analyze(labels(), **analyzer.parse_params({}))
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
    return analyzer.columns(labels(), **analyzer.parse_params(params))["sample_weight"]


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
    assert analyzer.columns(table, **analyzer.parse_params({}))["sample_weight"].size == 8
    with pytest.raises(ManifestError, match="scenario"):
        analyzer.columns(table, **analyzer.parse_params({"scenarios": "true"}))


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
        ("class-frequency", {"beta": "0.5"}, "parameters: none"),
    ],
)
def test_bad_parameters(name, raw, message):
    with pytest.raises(PluginError, match=message):
        load_plugin(ANALYZERS, name).parse_params(raw)


def test_parameter_defaults_and_parsing():
    analyzer = load_plugin(ANALYZERS, "sample-weights")
    assert analyzer.parse_params({}) == {"base": "class-frequency", "beta": 0.999, "scenarios": False}
    assert analyzer.parse_params({"scenarios": "ON", "beta": 0.5})["scenarios"] is True
    boolean, beta = Param("b", "bool", False), next(p for p in analyzer.params if p.name == "beta")
    assert [coerce(boolean, text) for text in ("1", "no", "False", "yes")] == [True, False, False, True]
    assert coerce(beta, "0") == 0.0
    assert coerce(Param("s", "str", "a", choices=("a", "b")), "b") == "b"


# --- third-party analyzers ----------------------------------------------------------------------

PLUGIN_SOURCE = """
import numpy as np
from datacur.plugins import Analyzer, Param


def analyze(labels, scale=(1.0,)):
    return {"weights": np.resize(np.asarray(scale, dtype=float), labels.n_classes)}


ANALYZER = Analyzer(
    name="repeat",
    description="weights repeating the `scale` list over the classes",
    analyze=analyze,
    params=(Param("scale", "list[float]", [1.0], "weights to repeat", minimum=0.0),),
)


class OldStyle:
    name = "old-style"
    description = "a duck-typed analyzer"
    parameters = {}

    def analyze(self, labels):
        return {}


OLD = OldStyle()
"""


@pytest.fixture
def third_party(tmp_path, monkeypatch):
    """Analyzers registered by their own dist-info, like a pip-installed package."""
    import sys

    from datacur import plugins

    (tmp_path / "thirdparty_repeat.py").write_text(PLUGIN_SOURCE)
    info = tmp_path / "thirdparty_repeat-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: thirdparty-repeat\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(
        "[datacur.analyzers]\nrepeat = thirdparty_repeat:ANALYZER\nold-style = thirdparty_repeat:OLD\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    plugins._entry_points.cache_clear()
    yield
    plugins._entry_points.cache_clear()
    sys.modules.pop("thirdparty_repeat", None)


def test_a_third_party_analyzer_takes_a_list_parameter_from_its_spec(third_party):
    from datacur.weighting import compute_weights

    document = compute_weights(frame(), ["repeat:scale=1,2,0.5"])
    assert document["analyzers"]["repeat"]["parameters"] == {"scale": [1.0, 2.0, 0.5]}
    assert document["analyzers"]["repeat"]["weights"] == [1.0, 2.0, 0.5, 1.0, 2.0, 0.5, 1.0, 2.0]
    with pytest.raises(PluginError, match=r"analyzer 'repeat' parameter scale: expected a number >= 0"):
        compute_weights(frame(), ["repeat:scale=1,-2"])


def test_an_object_that_is_not_an_analyzer_is_refused_on_load(third_party):
    with pytest.raises(PluginError, match=r"analyzer 'old-style' \(thirdparty_repeat:OLD\) is a OldStyle"):
        load_plugin(ANALYZERS, "old-style")


def test_analyzer_specs_follow_the_filter_spec_rules():
    assert parse_spec("sample-weights:base=none,scenarios=true", "analyzer") == parse_spec(
        "sample-weights:base=none,scenarios=true", "filter"
    )
    with pytest.raises(PluginError, match="bad analyzer spec .*given twice"):
        parse_spec("inverse-sqrt:counts=hard,counts=soft", "analyzer")
