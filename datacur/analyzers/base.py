"""The analyzer plugin API: what `datacur weights` hands an analyzer and what it expects back.

An analyzer is any object with

- `name` (str) and `description` (str, one line);
- `parameters`: a mapping of parameter name -> `Parameter` (may be empty);
- `required_columns`: manifest columns it reads beyond the label columns (may be empty);
- `analyze(labels: LabelTable, **params) -> dict`: a JSON-able summary, stored in weights.json under
  `analyzers.<name>`; if it holds `weights` (one per class) the terminal table shows them;

and optionally `columns(labels, **params) -> dict[str, np.ndarray]`: per-row columns (one value per
row of `labels.frame`) that `datacur weights --write-column` adds to a new manifest.

Register it under the entry-point group `datacur.analyzers`, as the built-ins are.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np
import polars as pl

from datacur.errors import PluginError


@dataclass(frozen=True)
class Parameter:
    """One analyzer parameter: `parse` turns the command-line text into a value (ValueError if bad)."""

    parse: Callable[[str], Any]
    default: Any
    help: str


@dataclass(frozen=True)
class LabelTable:
    """The speed labels of a manifest, computed once and shared by every analyzer.

    Per-row arrays have one entry per row of `frame`; only rows where `counted` is true (valid,
    kept, with a valid label) enter the counts. Two-hot labels are stored sparsely: each row puts
    `lower_mass` on class `lower` and `upper_mass` on class `upper` (zero mass where not counted).
    """

    frame: pl.DataFrame
    counted: np.ndarray
    classes: np.ndarray
    class_index: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    lower_mass: np.ndarray
    upper_mass: np.ndarray
    hard_counts: np.ndarray  # frames per hard class over counted rows, plus one per class (TF++)
    soft_counts: np.ndarray  # the two-hot histogram of counted rows (no +1)

    @property
    def n_classes(self) -> int:
        return int(self.classes.size)

    @property
    def frames(self) -> int:
        """Number of counted frames."""
        return int(self.counted.sum())

    def counts(self, kind: str = "hard") -> np.ndarray:
        """Class counts with +1 per class: `hard` (TF++'s, int) or `soft` (two-hot histogram + 1)."""
        return self.hard_counts if kind == "hard" else self.soft_counts + 1.0

    def two_hot(self) -> np.ndarray:
        """Dense two-hot labels, shape (rows, K); rows that are not counted are all zero."""
        labels = np.zeros((self.lower.size, self.n_classes))
        rows = np.arange(self.lower.size)
        np.add.at(labels, (rows, self.lower), self.lower_mass)
        np.add.at(labels, (rows, self.upper), self.upper_mass)
        return labels


@runtime_checkable
class Analyzer(Protocol):
    name: str
    description: str
    parameters: Mapping[str, Parameter]
    required_columns: tuple[str, ...]

    def analyze(self, labels: LabelTable, **params: Any) -> dict[str, Any]: ...


# --- parameter parsing --------------------------------------------------------------------------


def parse_bool(text: str) -> bool:
    """true/false, yes/no, on/off, 1/0."""
    lowered = str(text).strip().lower()
    if lowered in {"true", "yes", "on", "1"}:
        return True
    if lowered in {"false", "no", "off", "0"}:
        return False
    raise ValueError(f"expected true or false, got {text!r}")


def parse_unit_interval(text: str) -> float:
    """A float in [0, 1)."""
    value = float(text)
    if not 0.0 <= value < 1.0:
        raise ValueError(f"expected a number in [0, 1), got {text!r}")
    return value


def choice(*names: str) -> Callable[[str], str]:
    """A parser accepting exactly one of `names`."""

    def parse(text: str) -> str:
        if text not in names:
            raise ValueError(f"expected one of {', '.join(names)}, got {text!r}")
        return text

    return parse


def parse_spec(spec: str) -> tuple[str, dict[str, str]]:
    """`NAME[:key=value,...]` -> (name, raw parameters); PluginError if malformed."""
    name, _, rest = spec.partition(":")
    name = name.strip()
    if not name:
        raise PluginError(f"analyzer spec {spec!r} has no name; write NAME[:key=value,...]")
    raw: dict[str, str] = {}
    for item in filter(None, (part.strip() for part in rest.split(","))):
        key, equals, value = item.partition("=")
        if not equals or not key.strip():
            raise PluginError(f"analyzer parameter {item!r} in {spec!r} is not key=value")
        raw[key.strip()] = value.strip()
    return name, raw


def resolve_parameters(analyzer: Any, raw: Mapping[str, Any]) -> dict[str, Any]:
    """Defaults of `analyzer.parameters` overridden by `raw` (strings parsed, other values checked)."""
    declared: Mapping[str, Parameter] = getattr(analyzer, "parameters", {}) or {}
    name = getattr(analyzer, "name", "?")
    unknown = sorted(set(raw) - set(declared))
    if unknown:
        known = ", ".join(sorted(declared)) or "none"
        raise PluginError(f"analyzer {name!r} has no parameter {unknown[0]!r} (its parameters: {known})")
    values = {key: parameter.default for key, parameter in declared.items()}
    for key, value in raw.items():
        try:
            values[key] = declared[key].parse(value if isinstance(value, str) else str(value))
        except ValueError as error:
            raise PluginError(f"analyzer {name!r} parameter {key}: {error}") from None
    return values
