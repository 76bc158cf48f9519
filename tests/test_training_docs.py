"""Every `python` block of docs/training.md runs against a real indexed and filtered dataset (the
`python torch` blocks run in tests/test_torch.py)."""

import re
from pathlib import Path

import pytest
from factories import docs_manifests

PAGE = Path(__file__).resolve().parents[1] / "docs" / "training.md"
BLOCKS = re.findall(r"```python\n(.*?)```", PAGE.read_text(), flags=re.S)
TORCH_BLOCKS = re.findall(r"```python torch\n(.*?)```", PAGE.read_text(), flags=re.S)


@pytest.fixture(scope="module")
def manifests(tmp_path_factory):
    return docs_manifests(tmp_path_factory, "training-docs")


def test_the_page_has_examples():
    assert len(BLOCKS) >= 5 and len(TORCH_BLOCKS) >= 1


@pytest.mark.parametrize("number", range(len(BLOCKS)))
def test_example_runs(manifests, number):
    exec(compile(BLOCKS[number], f"{PAGE.name}[{number}]", "exec"), dict(manifests))
