"""The analyzer plugin API: what `datacur weights` hands an analyzer and what it expects back.

An analyzer is an `Analyzer` registered under the entry-point group `datacur.analyzers`, as the
built-ins are (docs/weights.md): `name`, a one-line `description`, `analyze(labels, **params) -> dict`
(a JSON-able summary stored in weights.json under `analyzers.<name>`; if it holds `weights`, one per
class, the terminal table shows them), its `params` (`datacur.params.Param`, the same declarations
filters and scanners use), the manifest columns it reads beyond the label columns
(`required_columns`), and optionally `columns(labels, **params) -> {name: array}`: per-row columns
(one value per row of `labels.frame`) that `datacur weights --write-column` adds to a manifest.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt

from datacur.class_weights import LabelTable
from datacur.params import Param, parse_params

__all__ = ["COUNTS", "AnalyzeFunction", "Analyzer", "ColumnsFunction", "LabelTable", "Param"]

#: The choice of class counts a built-in weighting offers: TF++'s hard counts or two-hot ones (+1 each).
COUNTS = Param("counts", "str", "hard", "hard (+1) or two-hot (+1) class counts", choices=("hard", "soft"))


class AnalyzeFunction(Protocol):
    """`analyze(labels, **params) -> dict`: the analyzer's JSON-able summary."""

    def __call__(self, labels: LabelTable, /, *args: Any, **params: Any) -> dict[str, Any]: ...


class ColumnsFunction(Protocol):
    """`columns(labels, **params) -> {name: array}`: per-row columns, one value per row of `labels.frame`."""

    def __call__(
        self, labels: LabelTable, /, *args: Any, **params: Any
    ) -> Mapping[str, npt.NDArray[np.float64]]: ...


@dataclass(frozen=True)
class Analyzer:
    """An analyzer plugin. Parameters are declared like a filter's (`params`, datacur.params) and
    reach `analyze` / `columns` as keyword arguments, typed and checked."""

    name: str
    description: str
    analyze: AnalyzeFunction
    params: tuple[Param, ...] = ()
    required_columns: tuple[str, ...] = ()
    columns: ColumnsFunction | None = None

    def parse_params(self, raw: Mapping[str, Any], label: str | None = None) -> dict[str, Any]:
        """Typed parameters over the defaults; PluginError for unknown keys and bad values."""
        return parse_params(self.params, raw, label or self.name, kind="analyzer")
