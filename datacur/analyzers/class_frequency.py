"""`class-frequency`: TF++'s balanced class weights `N / (K * n_c)` from hard counts with +1 per class."""

from __future__ import annotations

from typing import Any

from datacur.analyzers.base import Analyzer, LabelTable
from datacur.class_weights import balanced_weights


def analyze(labels: LabelTable) -> dict[str, Any]:
    return {"counts": labels.hard_counts, "weights": balanced_weights(labels.hard_counts)}


ANALYZER = Analyzer(
    name="class-frequency",
    description="TF++ balanced weights N / (K * n_c) from hard class counts with +1 per class",
    analyze=analyze,
)
