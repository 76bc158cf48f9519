"""`soft-class-frequency`: TF++'s balanced formula on two-hot (soft) counts, +1 per class."""

from __future__ import annotations

from typing import Any

from datacur.analyzers.base import LabelTable, Parameter
from datacur.weighting import balanced_weights


class SoftClassFrequency:
    name = "soft-class-frequency"
    description = "balanced weights N / (K * n_c) from two-hot (soft) counts with +1 per class"
    parameters: dict[str, Parameter] = {}
    required_columns: tuple[str, ...] = ()

    def analyze(self, labels: LabelTable) -> dict[str, Any]:
        counts = labels.soft_counts + 1.0
        return {"counts": counts, "weights": balanced_weights(counts)}


ANALYZER = SoftClassFrequency()
