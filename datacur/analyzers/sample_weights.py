"""`sample-weights`: a per-frame `sample_weight` column for a weighted sampler.

Each counted frame gets the weight of its class under a base weighting (the hard class for
`class-frequency`, `inverse-sqrt`, `effective-number`; the two-hot expectation `sum(label_c * w_c)`
for `soft-class-frequency`; 1 for `none`), times, with `scenarios=true`, the scenario factor
`N / (S * n_s)` (n_s counted frames of scenario s, S scenarios). The result is scaled to mean 1
over the counted frames. Frames that are not counted (invalid, dropped, invalid label) get 0, so a
sampler never draws them.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
import polars as pl

from datacur.analyzers.base import Analyzer, LabelTable, Param
from datacur.analyzers.effective_number import BETA
from datacur.class_weights import balanced_weights, effective_number_weights, inverse_sqrt_weights
from datacur.labels import FloatArray
from datacur.manifest import require_columns

BASES = ("class-frequency", "soft-class-frequency", "inverse-sqrt", "effective-number", "none")
COLUMN = "sample_weight"


def class_weights(labels: LabelTable, base: str, beta: float) -> FloatArray:
    """Per-class weights of the base weighting."""
    if base == "class-frequency":
        return balanced_weights(labels.hard_counts)
    if base == "soft-class-frequency":
        return balanced_weights(labels.counts("soft"))
    if base == "inverse-sqrt":
        return inverse_sqrt_weights(labels.hard_counts)
    if base == "effective-number":
        return effective_number_weights(labels.hard_counts, beta)
    return np.ones(labels.n_classes)


def scenario_factors(labels: LabelTable) -> dict[str, float]:
    """`N / (S * n_s)` for each scenario s with counted frames."""
    require_columns(labels.frame.columns, ["scenario"], "sample-weights with scenarios=true")
    scenario = labels.frame.get_column("scenario").cast(pl.String).fill_null("")
    counted = scenario.filter(pl.Series(labels.counted)).value_counts()
    total, groups = labels.frames, counted.height
    return {name: total / (groups * count) for name, count in counted.iter_rows()}


def sample_weights(
    labels: LabelTable, base: str, beta: float, scenarios: bool
) -> tuple[FloatArray, FloatArray, dict[str, float]]:
    """(per-row weights, per-class weights, scenario factors)."""
    weights = class_weights(labels, base, beta)
    if base == "soft-class-frequency":
        per_row = labels.lower_mass * weights[labels.lower] + labels.upper_mass * weights[labels.upper]
    else:
        per_row = weights[np.clip(labels.class_index, 0, None)]
    factors: dict[str, float] = {}
    if scenarios:
        factors = scenario_factors(labels)
        scenario = labels.frame.get_column("scenario").cast(pl.String).fill_null("")
        per_row = per_row * scenario.replace_strict(factors, default=0.0, return_dtype=pl.Float64).to_numpy()
    per_row = np.where(labels.counted, per_row, 0.0)
    return per_row * labels.frames / per_row.sum(), weights, factors


def analyze(
    labels: LabelTable, base: str = "class-frequency", beta: float = 0.999, scenarios: bool = False
) -> dict[str, Any]:
    per_row, weights, factors = sample_weights(labels, base, beta, scenarios)
    counted = per_row[labels.counted]
    return {
        "column": COLUMN,
        "class_weights": weights,
        "scenario_factors": factors,
        "frames_weighted": int(labels.frames),
        "frames_zero": int((~labels.counted).sum()),
        "min": float(counted.min()),
        "max": float(counted.max()),
        "mean": float(counted.mean()),
    }


def columns(
    labels: LabelTable, base: str = "class-frequency", beta: float = 0.999, scenarios: bool = False
) -> dict[str, FloatArray]:
    return {COLUMN: sample_weights(labels, base, beta, scenarios)[0]}


ANALYZER = Analyzer(
    name="sample-weights",
    description="per-frame sample_weight column (class weighting, optionally scenario-balanced) for a weighted sampler",
    analyze=analyze,
    params=(
        Param("base", "str", "class-frequency", f"class weighting: {', '.join(BASES)}", choices=BASES),
        replace(BETA, help="beta of base=effective-number"),
        Param("scenarios", "bool", False, "also balance scenarios: factor N / (S * n_s)"),
    ),
    required_columns=("scenario",),
    columns=columns,
)
