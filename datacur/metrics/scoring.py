"""The formulas (docs/metrics.md): infraction score, infraction coefficient, early-termination optimum.

Everything here is vectorised polars over a table of route records (one row per route, the columns
of `datacur.metrics.sources.RECORD_SCHEMA`), plus two scalar helpers for the closed forms.

Infraction keys and penalties are those of the CARLA Leaderboard 2.0
(`leaderboard/utils/statistics_manager.py`): `PENALTY_VALUE_DICT` multiplies `score_penalty` once
per infraction; a min-speed infraction multiplies it by `1 - (1 - 0.7) * (1 - pct / 100)` (pct: the
agent's speed as a percentage of the surrounding traffic, from the message); an outside-route-lanes
infraction by `1 - pct / 100` (pct: share of the completed route driven outside the lanes);
`score_composed = max(score_route * score_penalty, 0)`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import polars as pl

from datacur.errors import DatacurError
from datacur.schema import INFRACTION_KINDS

#: Leaderboard 2.0 `PENALTY_VALUE_DICT`: the factor one infraction of each kind multiplies IS by.
LB20_PENALTIES = {
    "collisions_pedestrian": 0.5,
    "collisions_vehicle": 0.6,
    "collisions_layout": 0.65,
    "red_light": 0.7,
    "stop_infraction": 0.8,
    "scenario_timeouts": 0.7,
    "yield_emergency_vehicle_infractions": 0.7,
}
#: Leaderboard 2.1: `score_penalty = 1 / (1 + sum of these weights over the infractions)`.
LB21_WEIGHTS = {
    "collisions_pedestrian": 1.0,
    "collisions_vehicle": 0.7,
    "collisions_layout": 0.6,
    "red_light": 0.4,
    "stop_infraction": 0.25,
    "scenario_timeouts": 0.4,
    "yield_emergency_vehicle_infractions": 0.4,
}
#: Min-speed: LB2.0 `PENALTY_PERC_DICT` value (type 'decreases'); LB2.1 weight, times (1 - pct/100).
LB20_MIN_SPEED = 0.7
LB21_MIN_SPEED = 0.4
FORMULAS = {
    "lb2.0": "Leaderboard 2.0: IS = product of per-infraction factors",
    "lb2.1": "Leaderboard 2.1: IS = 1 / (1 + sum of per-infraction weights)",
}
#: The kinds the infraction coefficient I counts (the paper leaves out min-speed and outside-lanes).
COEFFICIENT_KINDS = tuple(LB20_PENALTIES)
#: Percentages in the messages: "Average agent speed is 45.12% of ...", "... (3.5% of the completed route)".
MIN_SPEED_PERCENT = r"(?i)speed is\s*([-+]?\d+(?:\.\d+)?)"
OUTSIDE_PERCENT = r"\(\s*([-+]?\d+(?:\.\d+)?)\s*% of the completed route\)"
#: A message's percentage is printed with 2 decimals: the factor it gives is off by at most this.
PERCENT_ROUNDING = 0.005 / 100
#: score_penalty is recorded rounded to 6 digits.
RECORDED_ROUNDING = 5e-7


class MetricsError(DatacurError):
    """An input cannot be scored (not a leaderboard checkpoint, no records, a bad parameter)."""


def check_formula(formula: str) -> str:
    if formula not in FORMULAS:
        raise MetricsError(f"unknown formula {formula!r}; use one of: {', '.join(FORMULAS)}")
    return formula


def base_penalties(formula: str = "lb2.0", penalty_scale: float = 1.0) -> dict[str, float]:
    """The per-kind base penalty of `formula`, multiplied by `penalty_scale` (MetricsError if invalid).

    lb2.0: the factor p_k (0.5 for pedestrians, ...); a scale below 1 is harsher (the paper's 0.2
    gives 0.1 for pedestrians, 0.12 for vehicles). The scaled factors must stay in (0, 1].
    lb2.1: the weight v_k (1.0 for pedestrians, ...); a scale above 1 is harsher.
    """
    check_formula(formula)
    if not (isinstance(penalty_scale, int | float) and math.isfinite(penalty_scale) and penalty_scale > 0):
        raise MetricsError(f"penalty scale must be a finite number > 0, got {penalty_scale!r}")
    table = LB20_PENALTIES if formula == "lb2.0" else LB21_WEIGHTS
    scaled = {kind: value * penalty_scale for kind, value in table.items()}
    if formula == "lb2.0" and max(scaled.values()) > 1:
        limit = 1 / max(table.values())
        raise MetricsError(
            f"penalty scale {penalty_scale:g} turns a penalty factor above 1 (a reward); "
            f"use a scale <= {limit:g} with lb2.0"
        )
    return scaled


def infraction_coefficient(
    counts: Mapping[str, int], km: float | None, penalty_scale: float = 1.0, formula: str = "lb2.0"
) -> float | None:
    """The paper's infraction coefficient I of `counts` (infractions by kind) over `km` driven.

    lb2.0: I = prod_k (s * p_k) ** (n_k / km) over the seven kinds of COEFFICIENT_KINDS (other keys
    are ignored). lb2.1: I = 1 / (1 + sum_k s * v_k * n_k / km), the IS of one km at that rate.
    None when `km` is None or not > 0 (I is undefined without distance).
    """
    penalties = base_penalties(formula, penalty_scale)
    if km is None or not km > 0:
        return None
    rates = {kind: counts.get(kind, 0) / km for kind in COEFFICIENT_KINDS}
    if formula == "lb2.0":
        return math.exp(sum(rate * math.log(penalties[kind]) for kind, rate in rates.items()))
    return 1.0 / (1.0 + sum(rate * penalties[kind] for kind, rate in rates.items()))


def early_termination(route_length_km: float, coefficient: float) -> tuple[float, float]:
    """(x_max, DS(x_max)) for a route of `route_length_km` driven at coefficient I (Leaderboard 2.0).

    Driving a share x of the route gives DS(x) = 100 x I ** (x L); it peaks at x_max = -1 / (L ln I),
    capped at 1, where DS = -100 / (L e ln I) (or 100 I ** L when capped). Stopping early pays when
    I < e ** (-1 / L).
    """
    if not (math.isfinite(route_length_km) and route_length_km > 0):
        raise ValueError(f"route length must be a finite number of km > 0, got {route_length_km!r}")
    if not (0 < coefficient <= 1):
        raise ValueError(f"the coefficient must be in (0, 1], got {coefficient!r}")
    log = math.log(coefficient)
    if log == 0 or -1 / (route_length_km * log) >= 1:
        return 1.0, 100.0 * coefficient**route_length_km
    return -1 / (route_length_km * log), -100 / (route_length_km * math.e * log)


def stop_threshold(route_length_km: float) -> float:
    """The coefficient below which stopping early beats finishing a route of this length: e^(-1/L)."""
    return math.exp(-1 / route_length_km)


# --- per route (vectorised) -----------------------------------------------------------------------


def _percentages(column: str, pattern: str) -> pl.Expr:
    return pl.col(column).list.eval(pl.element().str.extract(pattern, 1).cast(pl.Float64))


def _product(factors: pl.Expr) -> pl.Expr:
    """Product of a list column's values: 1 for an empty list, null when any value is null."""
    unknown = factors.list.eval(pl.element().is_null()).list.any()
    product = factors.list.eval(pl.element().log()).list.sum().exp()
    return pl.when(unknown).then(None).otherwise(product)


def _infraction_score(formula: str) -> tuple[pl.Expr, pl.Expr]:
    """(IS recomputed from the infractions, its tolerance against the recorded score_penalty)."""
    min_speed = _percentages("min_speed_messages", MIN_SPEED_PERCENT)
    outside = _product(
        _percentages("outside_lanes_messages", OUTSIDE_PERCENT).list.eval(1 - pl.element() / 100)
    )
    counts_known = pl.all_horizontal(pl.col(f"n_{kind}").is_not_null() for kind in COEFFICIENT_KINDS)
    if formula == "lb2.0":
        fixed = pl.lit(1.0)
        for kind, factor in LB20_PENALTIES.items():
            fixed = fixed * pl.lit(factor).pow(pl.col(f"n_{kind}"))
        speed = _product(min_speed.list.eval(1 - (1 - LB20_MIN_SPEED) * (1 - pl.element() / 100)))
        speed = pl.when(pl.col("min_speed_used")).then(speed).otherwise(1.0)
        score = fixed * speed * outside
    else:
        weights = pl.lit(0.0)
        for kind, weight in LB21_WEIGHTS.items():
            weights = weights + weight * pl.col(f"n_{kind}")
        speed = min_speed.list.eval(LB21_MIN_SPEED * (1 - pl.element() / 100))
        unknown = speed.list.eval(pl.element().is_null()).list.any()
        speed = pl.when(unknown).then(None).otherwise(speed.list.sum())
        score = outside / (1 + weights + speed)
    percent_messages = pl.col("min_speed_messages").list.len().fill_null(0) + pl.col(
        "outside_lanes_messages"
    ).list.len().fill_null(0)
    tolerance = RECORDED_ROUNDING + 2 * PERCENT_ROUNDING * percent_messages
    return pl.when(counts_known).then(score).otherwise(None), tolerance


def score_routes(records: pl.DataFrame, formula: str = "lb2.0", penalty_scale: float = 1.0) -> pl.DataFrame:
    """Per-route metrics of a table of route records (columns of sources.RECORD_SCHEMA).

    Adds: route_length_km, rc, is / is_recorded, ds / ds_recorded, is_mismatch / ds_mismatch,
    km (driven), per_km_<kind> (every infraction kind), coefficient (I), ds_norm (RC x I),
    x_max, ds_max, stop_pays. A value that cannot be computed is null, never a division error.
    """
    penalties = base_penalties(formula, penalty_scale)
    infraction_score, tolerance = _infraction_score(formula)
    length = pl.when(pl.col("route_length") >= 0).then(pl.col("route_length") / 1000.0)
    frame = records.with_columns(
        route_length_km=length,
        rc=pl.col("score_route"),
        is_recorded=pl.col("score_penalty"),
        ds_recorded=pl.col("score_composed"),
        **{"is": infraction_score},
        _tolerance=tolerance,
    )
    km = pl.col("rc") / 100.0 * pl.col("route_length_km")
    frame = frame.with_columns(ds=(pl.col("rc") * pl.col("is")).clip(lower_bound=0.0), km=km)
    driven = pl.col("km") > 0
    frame = frame.with_columns(
        is_mismatch=(pl.col("is") - pl.col("is_recorded")).abs() > pl.col("_tolerance"),
        ds_mismatch=(pl.col("ds") - pl.col("ds_recorded")).abs() > 100 * pl.col("_tolerance") + 1e-6,
        **{
            f"per_km_{kind}": pl.when(driven).then(pl.col(f"n_{kind}") / pl.col("km"))
            for kind in INFRACTION_KINDS
        },
    )
    frame = frame.with_columns(coefficient=coefficient_expr(penalties, formula, "per_km_")).drop("_tolerance")
    frame = frame.with_columns(ds_norm=pl.col("rc") * pl.col("coefficient"))
    return frame.with_columns(**early_termination_exprs(pl.col("route_length_km"), formula))


def coefficient_expr(penalties: Mapping[str, float], formula: str, prefix: str) -> pl.Expr:
    """I from per-km rate columns `<prefix><kind>` (null when any rate is null)."""
    if formula == "lb2.0":
        log = sum(
            (pl.col(f"{prefix}{kind}") * math.log(penalties[kind]) for kind in COEFFICIENT_KINDS), pl.lit(0)
        )
        return log.exp()
    weight = sum((pl.col(f"{prefix}{kind}") * penalties[kind] for kind in COEFFICIENT_KINDS), pl.lit(0))
    return 1.0 / (1.0 + weight)


def early_termination_exprs(length_km: pl.Expr, formula: str) -> dict[str, pl.Expr]:
    """x_max, ds_max and stop_pays from a route length (km) and the `coefficient` column.

    lb2.0: the closed form of `early_termination`. lb2.1: DS(x) = 100 x / (1 + w L x) with
    w = 1/I - 1 rises with x, so x_max = 1, DS = 100 / (1 + w L) and stopping early never pays.
    """
    coefficient = pl.col("coefficient")
    valid = (length_km > 0) & (coefficient > 0) & (coefficient <= 1)
    if formula == "lb2.0":
        log = coefficient.log()
        uncapped = -1.0 / (length_km * log)
        capped = (log == 0) | (uncapped >= 1)
        x_max = pl.when(capped).then(1.0).otherwise(uncapped)
        ds_max = (
            pl.when(capped)
            .then(100.0 * coefficient.pow(length_km))
            .otherwise(-100.0 / (length_km * math.e * log))
        )
        pays = coefficient < (-1.0 / length_km).exp()
    else:
        x_max = pl.lit(1.0)
        ds_max = 100.0 / (1.0 + (1.0 / coefficient - 1.0) * length_km)
        pays = pl.lit(False)
    return {
        "x_max": pl.when(valid).then(x_max),
        "ds_max": pl.when(valid).then(ds_max),
        "stop_pays": pl.when(valid).then(pays),
    }


# --- aggregates -----------------------------------------------------------------------------------


def aggregate(
    routes: pl.DataFrame, by: str | None, formula: str = "lb2.0", penalty_scale: float = 1.0
) -> pl.DataFrame:
    """One row per `by` group (or one row for all routes when `by` is None).

    Means over routes (as the leaderboard averages its records; nulls left out) and pooled values:
    the counts over all km driven, I of the pooled rates, RC pooled as km driven / route length, and
    the early-termination optimum of the mean route length at the pooled I.
    """
    penalties = base_penalties(formula, penalty_scale)
    measured = pl.col("km").is_not_null()
    keys = [by] if by else []
    aggregations = [
        pl.len().alias("routes"),
        *(pl.col(c).mean().alias(f"{c}_mean") for c in ("rc", "is", "is_recorded", "ds", "ds_recorded")),
        pl.col("coefficient").mean().alias("coefficient_mean"),
        pl.col("ds_norm").mean().alias("ds_norm_mean"),
        pl.col("is_mismatch").sum().alias("is_mismatches"),
        pl.col("ds_mismatch").sum().alias("ds_mismatches"),
        (pl.col("is_mismatch") | pl.col("ds_mismatch")).sum().alias("mismatched_routes"),
        measured.sum().alias("routes_measured"),
        pl.col("route_length_km").filter(measured).sum().alias("route_length_km_total"),
        pl.col("route_length_km").filter(measured).mean().alias("route_length_km_mean"),
        pl.col("km").sum().alias("km_total"),
        *(pl.col(f"n_{kind}").sum().alias(f"n_{kind}") for kind in INFRACTION_KINDS),
        *(pl.col(f"n_{kind}").filter(measured).sum().alias(f"_measured_{kind}") for kind in INFRACTION_KINDS),
    ]
    grouped = (
        routes.group_by(keys, maintain_order=True).agg(aggregations) if keys else routes.select(aggregations)
    )
    driven = pl.col("km_total") > 0
    grouped = grouped.with_columns(
        rc_pooled=pl.when(pl.col("route_length_km_total") > 0).then(
            100.0 * pl.col("km_total") / pl.col("route_length_km_total")
        ),
        **{
            f"per_km_{kind}": pl.when(driven).then(pl.col(f"_measured_{kind}") / pl.col("km_total"))
            for kind in INFRACTION_KINDS
        },
    ).drop([f"_measured_{kind}" for kind in INFRACTION_KINDS])
    grouped = grouped.with_columns(coefficient=coefficient_expr(penalties, formula, "per_km_"))
    grouped = grouped.with_columns(ds_norm_pooled=pl.col("rc_pooled") * pl.col("coefficient"))
    grouped = grouped.with_columns(**early_termination_exprs(pl.col("route_length_km_mean"), formula))
    return grouped.rename({"coefficient": "coefficient_pooled"})
