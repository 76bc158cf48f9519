"""The import graph points down: plugin APIs and shared vocabulary never import the layers above them."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "datacur"


def imported_modules(path: Path) -> set[str]:
    """Every `datacur...` module a file imports (at any depth of the file, lazy imports included)."""
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.add(node.module)
        elif isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
    return {name for name in found if name.split(".")[0] == "datacur"}


def files(*places: str) -> list[Path]:
    paths: list[Path] = []
    for place in places:
        target = PACKAGE / place
        paths += sorted(target.rglob("*.py")) if target.is_dir() else [target]
    return paths


def imports_of(*places: str) -> dict[str, set[str]]:
    return {str(path.relative_to(PACKAGE.parent)): imported_modules(path) for path in files(*places)}


def offending(imports: dict[str, set[str]], forbidden: tuple[str, ...]) -> dict[str, list[str]]:
    bad = {
        path: sorted(m for m in modules if any(m == f or m.startswith(f + ".") for f in forbidden))
        for path, modules in imports.items()
    }
    return {path: modules for path, modules in bad.items() if modules}


@pytest.mark.parametrize(
    ("places", "forbidden"),
    [
        # the analyzers compute with the formulas a floor down, never with the weighting workflow
        (("analyzers",), ("datacur.weighting", "datacur.plugins", "datacur.cli")),
        # formulas, parameters, labels and the schema sit below every plugin kind
        (
            ("class_weights.py", "params.py", "labels.py", "schema.py", "errors.py"),
            (
                "datacur.weighting",
                "datacur.filtering",
                "datacur.analyzers",
                "datacur.filters",
                "datacur.plugins",
            ),
        ),
        # the plugin APIs are imported by the registry, not the other way round
        (("filters/base.py", "analyzers/base.py", "scanners/__init__.py"), ("datacur.plugins",)),
        # format-neutral layers take shared vocabulary from datacur.schema, not from a scanner's module
        (("report", "metrics/result.py", "metrics/scoring.py"), ("datacur.scanners",)),
    ],
)
def test_no_import_runs_back_up(places, forbidden):
    assert offending(imports_of(*places), forbidden) == {}


def test_the_check_sees_a_back_import(tmp_path):
    module = tmp_path / "m.py"
    module.write_text("def f():\n    from datacur.weighting import compute_weights\n")
    assert imported_modules(module) == {"datacur.weighting"}
    assert offending({"m.py": imported_modules(module)}, ("datacur.weighting",)) == {
        "m.py": ["datacur.weighting"]
    }


def test_shared_vocabulary_lives_in_the_schema():
    from datacur import schema
    from datacur.scanners import pdm_lite_schema

    assert "collisions_vehicle" in schema.INFRACTION_KINDS
    assert pdm_lite_schema.INFRACTION_KINDS is schema.INFRACTION_KINDS  # re-exported, one definition
