"""`soft-class-frequency`: TF++'s balanced formula on two-hot (soft) counts, +1 per class."""

from __future__ import annotations

from typing import Any

from datacur.analyzers.base import Analyzer, LabelTable
from datacur.class_weights import balanced_weights


def analyze(labels: LabelTable) -> dict[str, Any]:
    counts = labels.counts("soft")
    return {"counts": counts, "weights": balanced_weights(counts)}


ANALYZER = Analyzer(
    name="soft-class-frequency",
    description="balanced weights N / (K * n_c) from two-hot (soft) counts with +1 per class",
    analyze=analyze,
)
