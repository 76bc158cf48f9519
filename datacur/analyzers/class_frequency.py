"""`class-frequency`: TF++'s balanced class weights `N / (K * n_c)` from hard counts with +1 per class."""

from __future__ import annotations

from typing import Any

from datacur.analyzers.base import LabelTable, Parameter
from datacur.weighting import balanced_weights


class ClassFrequency:
    name = "class-frequency"
    description = "TF++ balanced weights N / (K * n_c) from hard class counts with +1 per class"
    parameters: dict[str, Parameter] = {}
    required_columns: tuple[str, ...] = ()

    def analyze(self, labels: LabelTable) -> dict[str, Any]:
        return {"counts": labels.hard_counts, "weights": balanced_weights(labels.hard_counts)}


ANALYZER = ClassFrequency()
