"""Static typing: the package is mypy-strict clean, and `datacur`'s lazy API is typed."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def test_the_package_passes_mypy_strict() -> None:
    """The whole package is strict-clean (`make lint` runs the same check in CI)."""
    pytest.importorskip("mypy", reason="mypy is in the dev extra")
    result = subprocess.run([sys.executable, "-m", "mypy"], cwd=ROOT, capture_output=True, text=True)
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
