"""`effective-number`: Cui et al. (2019) class-balanced weights from the effective number of samples."""

from __future__ import annotations

from typing import Any

from datacur.analyzers.base import LabelTable, Parameter, choice, parse_unit_interval
from datacur.weighting import effective_number_weights, effective_numbers


class EffectiveNumber:
    name = "effective-number"
    description = (
        "weights proportional to (1 - beta) / (1 - beta^n_c) (Cui et al. 2019), mean weight per frame 1"
    )
    parameters = {
        "beta": Parameter(
            parse_unit_interval, 0.999, "beta in [0, 1); 0 gives equal weights, near 1 tends to 1 / n_c"
        ),
        "counts": Parameter(choice("hard", "soft"), "hard", "hard (+1) or two-hot (+1) class counts"),
    }
    required_columns: tuple[str, ...] = ()

    def analyze(self, labels: LabelTable, beta: float = 0.999, counts: str = "hard") -> dict[str, Any]:
        used = labels.counts(counts)
        return {
            "counts": used,
            "effective_number": effective_numbers(used, beta),
            "weights": effective_number_weights(used, beta),
        }


ANALYZER = EffectiveNumber()
