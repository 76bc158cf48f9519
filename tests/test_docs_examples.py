"""Every Python block of docs/using-manifests.md runs against a real indexed and filtered dataset."""

import re
from pathlib import Path

import pytest
from factories import docs_manifests

PAGE = Path(__file__).resolve().parents[1] / "docs" / "using-manifests.md"
BLOCKS = re.findall(r"```python\n(.*?)```", PAGE.read_text(), flags=re.S)


@pytest.fixture(scope="module")
def manifests(tmp_path_factory):
    return docs_manifests(tmp_path_factory)


def test_the_page_has_examples():
    assert len(BLOCKS) >= 4


@pytest.mark.parametrize("number", range(len(BLOCKS)))
def test_example_runs(manifests, number):
    exec(compile(BLOCKS[number], f"{PAGE.name}[{number}]", "exec"), dict(manifests))
