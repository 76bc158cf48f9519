"""`two-hot-histogram`: soft class counts, the column sums of the two-hot labels (no +1)."""

from __future__ import annotations

from typing import Any

from datacur.analyzers.base import LabelTable, Parameter


class TwoHotHistogram:
    name = "two-hot-histogram"
    description = "soft class counts: the column sums of the two-hot labels (no +1)"
    parameters: dict[str, Parameter] = {}
    required_columns: tuple[str, ...] = ()

    def analyze(self, labels: LabelTable) -> dict[str, Any]:
        return {"histogram": labels.soft_counts, "shares": labels.soft_counts / labels.soft_counts.sum()}


ANALYZER = TwoHotHistogram()
