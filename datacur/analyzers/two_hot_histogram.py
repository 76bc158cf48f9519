"""`two-hot-histogram`: soft class counts, the column sums of the two-hot labels (no +1)."""

from __future__ import annotations

from typing import Any

from datacur.analyzers.base import Analyzer, LabelTable


def analyze(labels: LabelTable) -> dict[str, Any]:
    return {"histogram": labels.soft_counts, "shares": labels.soft_counts / labels.soft_counts.sum()}


ANALYZER = Analyzer(
    name="two-hot-histogram",
    description="soft class counts: the column sums of the two-hot labels (no +1)",
    analyze=analyze,
)
