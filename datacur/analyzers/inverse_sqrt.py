"""`inverse-sqrt`: weights proportional to 1 / sqrt(n_c), a milder re-balancing than 1 / n_c."""

from __future__ import annotations

from typing import Any

from datacur.analyzers.base import LabelTable, Parameter, choice
from datacur.weighting import inverse_sqrt_weights


class InverseSqrt:
    name = "inverse-sqrt"
    description = "weights proportional to 1 / sqrt(n_c), mean weight per frame 1"
    parameters = {
        "counts": Parameter(choice("hard", "soft"), "hard", "hard (+1) or two-hot (+1) class counts")
    }
    required_columns: tuple[str, ...] = ()

    def analyze(self, labels: LabelTable, counts: str = "hard") -> dict[str, Any]:
        used = labels.counts(counts)
        return {"counts": used, "weights": inverse_sqrt_weights(used)}


ANALYZER = InverseSqrt()
