"""Class-weight formulas and the `LabelTable` analyzers read: the floor below analyzers and weighting.

`datacur.weighting` builds a `LabelTable` from a manifest and runs the analyzer plugins on it; the
analyzers (`datacur.analyzers`) compute their weights with the formulas here. Both import this
module; it imports only `datacur.labels`, so the arrows point down.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import polars as pl

from datacur.labels import BoolArray, FloatArray, IndexArray, IntArray, dense_two_hot

# --- weight formulas ----------------------------------------------------------------------------


def balanced_weights(counts: Sequence[float] | FloatArray | IntArray) -> FloatArray:
    """TF++'s (scikit-learn's "balanced") weights `N / (K * n_c)`, N = sum of counts, K classes."""
    array = np.asarray(counts, dtype=np.float64)
    weights: FloatArray = array.sum() / (array.size * array)
    return weights


def _per_frame_mean_one(raw: FloatArray, counts: FloatArray) -> FloatArray:
    """Scale `raw` so that sum(n_c * w_c) = N: the mean weight per counted frame is 1, as balanced has."""
    scaled: FloatArray = raw * counts.sum() / (counts * raw).sum()
    return scaled


def inverse_sqrt_weights(counts: Sequence[float] | FloatArray | IntArray) -> FloatArray:
    """`w_c` proportional to `1 / sqrt(n_c)`, scaled so the mean weight per frame is 1."""
    array = np.asarray(counts, dtype=np.float64)
    return _per_frame_mean_one(1.0 / np.sqrt(array), array)


def effective_numbers(counts: Sequence[float] | FloatArray | IntArray, beta: float) -> FloatArray:
    """Cui et al. (2019) effective number of samples `(1 - beta^n_c) / (1 - beta)`."""
    array = np.asarray(counts, dtype=np.float64)
    if beta <= 0:
        return np.ones_like(array)
    numbers: FloatArray = -np.expm1(array * np.log(beta)) / (1.0 - beta)
    return numbers


def effective_number_weights(
    counts: Sequence[float] | FloatArray | IntArray, beta: float = 0.999
) -> FloatArray:
    """`w_c` proportional to 1 / effective number, scaled so the mean weight per frame is 1."""
    array = np.asarray(counts, dtype=np.float64)
    return _per_frame_mean_one(1.0 / effective_numbers(array, beta), array)


# --- the labels analyzers read ------------------------------------------------------------------


@dataclass(frozen=True)
class LabelTable:
    """The speed labels of a manifest, computed once and shared by every analyzer.

    Per-row arrays have one entry per row of `frame`; only rows where `counted` is true (valid,
    kept, with a valid label) enter the counts. Two-hot labels are stored sparsely: each row puts
    `lower_mass` on class `lower` and `upper_mass` on class `upper` (zero mass where not counted).
    `datacur.weighting.label_table` builds one from a manifest.
    """

    frame: pl.DataFrame
    counted: BoolArray
    classes: FloatArray
    class_index: IntArray
    lower: IndexArray
    upper: IndexArray
    lower_mass: FloatArray
    upper_mass: FloatArray
    hard_counts: IntArray  # frames per hard class over counted rows, plus one per class (TF++)
    soft_counts: FloatArray  # the two-hot histogram of counted rows (no +1)

    @property
    def n_classes(self) -> int:
        return int(self.classes.size)

    @property
    def frames(self) -> int:
        """Number of counted frames."""
        return int(self.counted.sum())

    def counts(self, kind: str = "hard") -> IntArray | FloatArray:
        """Class counts with +1 per class: `hard` (TF++'s, int) or `soft` (two-hot histogram + 1)."""
        return self.hard_counts if kind == "hard" else self.soft_counts + 1.0

    def two_hot(self) -> FloatArray:
        """Dense two-hot labels, shape (rows, K); rows that are not counted are all zero."""
        return dense_two_hot(self.lower, self.upper, self.lower_mass, self.upper_mass, self.n_classes)
