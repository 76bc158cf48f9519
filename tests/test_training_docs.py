"""Every `python` block of docs/training.md runs against a real indexed and filtered dataset (the
`python torch` blocks run in tests/test_torch.py)."""

import re
from pathlib import Path

import pytest

from datacur.filtering import filter_manifest_file
from datacur.indexing import index_dataset

PAGE = Path(__file__).resolve().parents[1] / "docs" / "training.md"
BLOCKS = re.findall(r"```python\n(.*?)```", PAGE.read_text(), flags=re.S)
TORCH_BLOCKS = re.findall(r"```python torch\n(.*?)```", PAGE.read_text(), flags=re.S)


def docs_manifests(tmp_path_factory) -> dict:
    from datacur.synth import synthesize

    root = tmp_path_factory.mktemp("training-docs") / "data"
    synthesize(root, routes=6, seed=1, faults=True, frames=(30, 60), sensors=("rgb", "lidar"))
    raw = root.parent / "raw.parquet"
    index_dataset([root], raw, workers=1)
    filtered, _ = filter_manifest_file(raw, root.parent / "filtered.parquet")
    return {"RAW": raw, "FILTERED": Path(filtered), "ROOT": root}


@pytest.fixture(scope="module")
def manifests(tmp_path_factory):
    return docs_manifests(tmp_path_factory)


def test_the_page_has_examples():
    assert len(BLOCKS) >= 5 and len(TORCH_BLOCKS) >= 1


@pytest.mark.parametrize("number", range(len(BLOCKS)))
def test_example_runs(manifests, number):
    exec(compile(BLOCKS[number], f"{PAGE.name}[{number}]", "exec"), dict(manifests))
