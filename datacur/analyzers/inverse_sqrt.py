"""`inverse-sqrt`: weights proportional to 1 / sqrt(n_c), a milder re-balancing than 1 / n_c."""

from __future__ import annotations

from typing import Any

from datacur.analyzers.base import COUNTS, Analyzer, LabelTable
from datacur.class_weights import inverse_sqrt_weights


def analyze(labels: LabelTable, counts: str = "hard") -> dict[str, Any]:
    used = labels.counts(counts)
    return {"counts": used, "weights": inverse_sqrt_weights(used)}


ANALYZER = Analyzer(
    name="inverse-sqrt",
    description="weights proportional to 1 / sqrt(n_c), mean weight per frame 1",
    analyze=analyze,
    params=(COUNTS,),
)
