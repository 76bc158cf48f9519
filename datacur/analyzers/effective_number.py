"""`effective-number`: Cui et al. (2019) class-balanced weights from the effective number of samples."""

from __future__ import annotations

from typing import Any

from datacur.analyzers.base import COUNTS, Analyzer, LabelTable, Param
from datacur.class_weights import effective_number_weights, effective_numbers

#: beta of the effective number, in [0, 1).
BETA = Param(
    "beta",
    "float",
    0.999,
    "beta in [0, 1); 0 gives equal weights, near 1 tends to 1 / n_c",
    minimum=0.0,
    maximum=1.0,
    exclusive_maximum=True,
)


def analyze(labels: LabelTable, beta: float = 0.999, counts: str = "hard") -> dict[str, Any]:
    used = labels.counts(counts)
    return {
        "counts": used,
        "effective_number": effective_numbers(used, beta),
        "weights": effective_number_weights(used, beta),
    }


ANALYZER = Analyzer(
    name="effective-number",
    description="weights proportional to (1 - beta) / (1 - beta^n_c) (Cui et al. 2019), mean weight per frame 1",
    analyze=analyze,
    params=(BETA, COUNTS),
)
