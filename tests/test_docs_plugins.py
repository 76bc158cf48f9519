"""docs/plugins.md and docs/weights.md: the plugin examples run, and their one parameter shape works
for a filter, an analyzer and a scanner alike."""

import re
from pathlib import Path

import polars as pl
import pytest

from datacur.analyzers.base import Analyzer
from datacur.errors import PluginError
from datacur.filtering import Step, filter_manifest
from datacur.filters.base import Filter
from datacur.params import parse_params
from datacur.scanners import Scanner
from datacur.weighting import label_table

DOCS = Path(__file__).resolve().parents[1] / "docs"


def blocks(page: str) -> list[str]:
    return re.findall(r"```python\n(.*?)```", (DOCS / page).read_text(), flags=re.S)


@pytest.fixture(scope="module")
def shape() -> dict:
    """The namespace of docs/plugins.md's example of the one parameter shape."""
    (example,) = [block for block in blocks("plugins.md") if "ANALYZER = Analyzer(" in block]
    namespace: dict = {}
    exec(compile(example, "plugins.md", "exec"), namespace)
    return namespace


def test_every_python_block_of_the_plugins_page_runs():
    assert len(blocks("plugins.md")) >= 2
    for number, block in enumerate(blocks("plugins.md")):
        exec(compile(block, f"plugins.md[{number}]", "exec"), {})


def test_the_three_kinds_declare_params_the_same_way(shape):
    assert isinstance(shape["FILTER"], Filter)
    assert isinstance(shape["ANALYZER"], Analyzer)
    assert isinstance(shape["SCANNER"], Scanner)
    assert shape["FILTER"].parse_params({"min-speed": "2"}) == {"min_speed": 2.0}
    assert shape["ANALYZER"].parse_params({"power": "0.3"}) == {"power": 0.3}
    scanner = shape["SCANNER"]
    assert parse_params(scanner.params, {"cameras": "front,left"}, scanner.name, kind="scanner") == {
        "cameras": ["front", "left"]
    }
    for plugin, raw in ((shape["FILTER"], {"min_speed": "-1"}), (shape["ANALYZER"], {"power": "-1"})):
        with pytest.raises(PluginError, match=r"parameter \w+: expected a number >= 0, got -1.0 \(below"):
            plugin.parse_params(raw)


def test_the_examples_work(shape):
    frame = pl.DataFrame({"route": "r", "frame": [0, 1, 2], "speed": [0.5, 2.0, 3.0]})
    kept, _ = filter_manifest(frame, [Step("min-speed", shape["FILTER"], {"min_speed": 1.0})])
    assert kept.get_column("frame").to_list() == [1, 2]
    labels = label_table(pl.DataFrame({"valid": True, "target_speed": [0.0, 3.0, 9.0], "brake": False}))[0]
    output = shape["ANALYZER"].analyze(labels, **shape["ANALYZER"].parse_params({}))
    assert len(output["weights"]) == 8


def test_the_weights_page_analyzer_example_runs():
    (example,) = [block for block in blocks("weights.md") if "ANALYZER = Analyzer(" in block]
    namespace: dict = {}
    exec(compile(example, "weights.md", "exec"), namespace)
    assert isinstance(namespace["ANALYZER"], Analyzer) and namespace["ANALYZER"].params[0].name == "power"
