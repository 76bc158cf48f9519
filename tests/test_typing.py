"""Static typing: the modules already strict-clean stay so, and `datacur`'s lazy API is typed."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

#: Modules that pass `mypy --strict` (pyproject.toml's [tool.mypy]); issue 9 extends the list.
STRICT_CLEAN = (
    "datacur/__init__.py",
    "datacur/__main__.py",
    "datacur/analyzers/__init__.py",
    "datacur/analyzers/base.py",
    "datacur/analyzers/class_frequency.py",
    "datacur/analyzers/effective_number.py",
    "datacur/analyzers/inverse_sqrt.py",
    "datacur/analyzers/sample_weights.py",
    "datacur/analyzers/soft_class_frequency.py",
    "datacur/analyzers/two_hot_histogram.py",
    "datacur/atomic.py",
    "datacur/class_weights.py",
    "datacur/cli/__init__.py",
    "datacur/cli/filter.py",
    "datacur/cli/index.py",
    "datacur/cli/metrics.py",
    "datacur/cli/options.py",
    "datacur/cli/overlap.py",
    "datacur/cli/progress.py",
    "datacur/cli/report.py",
    "datacur/cli/split.py",
    "datacur/cli/synth.py",
    "datacur/cli/weights.py",
    "datacur/contract.py",
    "datacur/errors.py",
    "datacur/filtering.py",
    "datacur/labels.py",
    "datacur/manifest.py",
    "datacur/metrics/__init__.py",
    "datacur/metrics/result.py",
    "datacur/metrics/scoring.py",
    "datacur/metrics/sources.py",
    "datacur/params.py",
    "datacur/plugins.py",
    "datacur/report/__init__.py",
    "datacur/report/aggregate.py",
    "datacur/report/changes.py",
    "datacur/report/context.py",
    "datacur/report/filter_sections.py",
    "datacur/report/html.py",
    "datacur/report/plots.py",
    "datacur/report/sections.py",
    "datacur/schema.py",
    "datacur/splits.py",
    "datacur/weighting.py",
    "datacur/filters/base.py",
    "datacur/filters/hashing.py",
    "datacur/filters/label_change.py",
    "datacur/filters/route_policy.py",
    "datacur/filters/skip_first.py",
    "datacur/filters/stride.py",
    "datacur/filters/valid.py",
    "datacur/scanners/bench2drive.py",
    "datacur/scanners/columns.py",
    "datacur/scanners/__init__.py",
    "datacur/scanners/pdm_lite_schema.py",
    "datacur/scanners/pdm_lite.py",
    "datacur/scanners/reading.py",
    "datacur/scanners/walk.py",
    "datacur/scanners/worker.py",
    "datacur/synth/__init__.py",
    "datacur/synth/faults.py",
    "datacur/synth/motion.py",
    "datacur/synth/records.py",
    "datacur/synth/results.py",
    "datacur/synth/road.py",
    "datacur/synth/routes.py",
    "datacur/synth/writing.py",
    "datacur/training/__init__.py",
    "datacur/training/dataset.py",
    "datacur/training/sampler.py",
)


def test_strict_clean_modules_pass_mypy() -> None:
    pytest.importorskip("mypy", reason="mypy is in the dev extra")
    # follow-imports=silent: errors in imported modules not yet on the list are not reported
    result = subprocess.run(
        [sys.executable, "-m", "mypy", "--follow-imports=silent", *STRICT_CLEAN],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    assert result.returncode == 0, result.stdout + result.stderr


def test_mypy_config_is_strict() -> None:
    import tomllib

    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["mypy"]
    assert config["strict"] is True
    assert config["files"] == ["datacur"]


def test_lazy_api_names_have_static_imports() -> None:
    """Every name `datacur.__getattr__` serves is also imported under TYPE_CHECKING (mypy checks the
    import resolves), so `from datacur import read_manifest` has the real signature for a type checker."""
    import datacur

    tree = ast.parse((ROOT / "datacur" / "__init__.py").read_text())
    static: dict[str, str] = {}  # name -> module it is imported from
    for node in tree.body:
        if isinstance(node, ast.If) and isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING":
            for statement in node.body:
                assert isinstance(statement, ast.ImportFrom) and statement.module is not None
                for alias in statement.names:
                    assert alias.asname == alias.name, f"{alias.name} is not re-exported as itself"
                    static[alias.name] = statement.module
    missing = {name: module for name, module in datacur._API.items() if name not in static}
    assert not missing, f"add under TYPE_CHECKING in datacur/__init__.py: {missing}"
    assert static.keys() == datacur._API.keys()
